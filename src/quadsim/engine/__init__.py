"""The compiled time loops: integrators, the plant assembled from physics and
control, the single-flight and batched loops and their metric accumulators.
Vector width and LLVM inlining live here, since only the engine uses them.
"""
