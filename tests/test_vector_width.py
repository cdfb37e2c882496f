"""The 512-bit vector hint: only the marked function gets it, and results do not change."""

import re

import numpy as np
import pytest
from numba import njit

from cpu_helpers import has_avx512, requires_x86_64
from quadsim._jit.trig import sin_cos
from quadsim.engine.vector_width import prefer_512_bit_vectors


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
    # Wider vectors, the same arithmetic in each lane: the same bits, and the values
    # sin(x) cos(x) + x (quadsim's sine and cosine are within a few ulp of the C library's).
    np.testing.assert_array_equal(marked, plain)
    np.testing.assert_allclose(marked, np.sin(x) * np.cos(x) + x, rtol=0, atol=4e-15)


@requires_x86_64
def test_the_marked_function_realigns_its_stack_and_uses_512_bit_registers():
    x = np.linspace(-10.0, 10.0, 1001)
    out = np.empty_like(x)
    _marked(x, out)
    _loop_compiled(x, out)
    marked_asm = _marked.inspect_asm(_marked.signatures[0])
    # The realigned frame: the prologue rounds the stack pointer down (to the largest
    # alignment its spills need: 64 bytes in the batched loop, less in this small one).
    realign = re.compile(r"andq\t\$-\d+, %rsp")
    assert realign.search(marked_asm)
    assert not realign.search(_loop_compiled.inspect_asm(_loop_compiled.signatures[0]))
    if not has_avx512():
        pytest.skip("no AVX-512 on this host: the 512-bit registers cannot be checked")
    assert "zmm" in marked_asm


def test_without_the_jit_the_hint_does_nothing():
    x = np.array([-3.0, 0.0, 0.5, 2.0])
    out = np.empty_like(x)
    _marked.py_func(x, out)  # interpreted: the hint is a no-op, _loop runs compiled
    np.testing.assert_allclose(out, np.sin(x) * np.cos(x) + x, rtol=0, atol=4e-15)
