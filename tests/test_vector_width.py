"""The 512-bit vector hint: only the marked function gets it, and results do not change."""

import re

import llvmlite.binding as llvm
import numpy as np
from numba import njit

from quadsim.trig import sin_cos
from quadsim.vector_width import prefer_512_bit_vectors


@njit(cache=True, inline="always")
def _loop(x, out):
    for i in range(x.size):
        s, c = sin_cos(x[i])
        out[i] = s * c + x[i]


# Not cached: a function loaded from the cache has no LLVM IR to inspect.
@njit
def _marked(x, out):
    prefer_512_bit_vectors()
    _loop(x, out)


@njit
def _loop_compiled(x, out):
    _loop(x, out)


def _has_avx512() -> bool:
    return "+avx512f" in llvm.get_host_cpu_features().flatten().split(",")


def test_only_the_marked_function_asks_for_512_bit_vectors():
    x = np.linspace(-10.0, 10.0, 1001)
    marked, plain = np.empty_like(x), np.empty_like(x)
    _marked(x, marked)
    _loop_compiled(x, plain)
    marked_ir = _marked.inspect_llvm(_marked.signatures[0])
    plain_ir = _loop_compiled.inspect_llvm(_loop_compiled.signatures[0])
    for attribute in ('"prefer-vector-width"="512"', '"stackrealign"'):
        assert attribute in marked_ir
        assert attribute not in plain_ir
    marked_asm = _marked.inspect_asm(_marked.signatures[0])
    if _has_avx512():
        assert "zmm" in marked_asm
    # The realigned frame: the prologue rounds the stack pointer down (to the largest
    # alignment its spills need: 64 bytes in the batched loop, less in this small one).
    realign = re.compile(r"andq\t\$-\d+, %rsp")
    assert realign.search(marked_asm)
    assert not realign.search(_loop_compiled.inspect_asm(_loop_compiled.signatures[0]))
    # Wider vectors, the same arithmetic in each lane: the same bits.
    np.testing.assert_array_equal(marked, plain)


def test_without_the_jit_the_hint_does_nothing():
    assert prefer_512_bit_vectors() is None
