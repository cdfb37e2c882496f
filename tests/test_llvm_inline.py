"""Functions inlined by LLVM: compiled once, inlined at each call, the caller's loop vectorised."""

import re

import numpy as np
from numba import njit

from cpu_helpers import requires_x86_avx
from quadsim._jit.llvm_inline import inline_in_llvm
from quadsim._jit.trig import sin_cos


def _rotate(x, y):
    s, c = sin_cos(x)
    return s * y + c


# Not cached: a function loaded from the cache has no LLVM IR to inspect.
_rotate_ir = njit(inline="always")(_rotate)


@njit(error_model="numpy")
def _rotate_marked(x, y):
    inline_in_llvm()
    return _rotate_ir(x, y)


@njit
def _loop_marked(x, y, out):
    for i in range(x.size):
        out[i] = _rotate_marked(x[i], y[i])


@njit
def _loop_ir(x, y, out):
    for i in range(x.size):
        out[i] = _rotate_ir(x[i], y[i])


def test_a_marked_function_is_inlined_by_llvm_and_the_loop_still_vectorises():
    x = np.linspace(-10.0, 10.0, 1001)
    y = np.cos(3.0 * x)
    marked, inlined = np.empty_like(x), np.empty_like(x)
    _loop_marked(x, y, marked)
    _loop_ir(x, y, inlined)
    # The same arithmetic, inlined in LLVM or in numba's IR: the same bits.
    np.testing.assert_array_equal(marked, inlined)

    callee_ir = _rotate_marked.inspect_llvm(_rotate_marked.signatures[0])
    assert re.search(r"attributes #\d+ = \{[^}]*alwaysinline", callee_ir)
    caller_ir = _loop_marked.inspect_llvm(_loop_marked.signatures[0])
    assert "_rotate_marked" in caller_ir  # linked in ...
    assert not re.search(r"call [^\n]*_rotate_marked", caller_ir)  # ... and called nowhere


@requires_x86_avx
def test_the_loop_around_a_function_inlined_by_llvm_is_vectorised():
    x = np.linspace(-10.0, 10.0, 1001)
    out = np.empty_like(x)
    _loop_marked(x, np.cos(3.0 * x), out)
    assembly = _loop_marked.inspect_asm(_loop_marked.signatures[0])
    assert "pd\t%ymm" in assembly or "pd\t%zmm" in assembly


def test_without_the_jit_the_mark_does_nothing():
    # Interpreted, the marked function is plain Python: sin(x) y + cos(x), with the
    # C library's sine and cosine (quadsim's agree with them within a few ulp).
    x = np.array([-2.5, 0.0, 0.3, 1.0, 7.0])
    y = np.array([1.5, -2.0, 0.25, 3.0, -0.5])
    out = np.array([_rotate_marked.py_func(a, b) for a, b in zip(x, y, strict=True)])
    np.testing.assert_allclose(out, np.sin(x) * y + np.cos(x), rtol=0, atol=4e-15)
