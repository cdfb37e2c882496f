"""Compiled helpers every layer may use: trig, fused multiply-add, tuples, random
streams, float bits, the memory layout of the compiled arrays, and where compiled
code is cached. Private; imports nothing else of quadsim.
"""
