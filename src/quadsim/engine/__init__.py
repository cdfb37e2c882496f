"""The compiled time loops: integrators, the plant assembled from physics and
control, the one time loop and what runs it (a whole flight, a batch, the steppable
core, the environments' period kernel), their named inputs and metric accumulators.
The batch's vector width lives here, since only the engine's vectorised loops use it;
LLVM inlining and the other compiled helpers are quadsim._jit's.
"""
