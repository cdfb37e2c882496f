"""The exponential, in arithmetic the compiler can inline and vectorise.

A call to the C library's ``exp`` is opaque to LLVM, and under the x86-64 calling
convention it clobbers every vector register, so the caller keeps its live values in
memory across it: in the environments' observation (the reward, ``exp(-cost)``, once per
vehicle and step) the call took 0.04 ms of a 0.45 ms step at 4096 vehicles
(``benchmarks/ab_env_kernel.py --observe``, the reward without its exponential as the
candidate). :func:`exp` is plain arithmetic (fused multiply-adds, one division and integer
operations on the bits of a float, selects instead of branches), which LLVM inlines and
vectorises with the loop around it.

Method (S. L. Moshier, *Methods and Programs for Mathematical Functions*, 1989, the Cephes
library's ``exp.c``): x = n ln 2 + r with n the nearest integer to x / ln 2 and ln 2 in two
parts (Cody–Waite), so |r| <= ln 2 / 2; then e^r = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)),
Moshier's rational minimax approximation, and e^x = e^r 2^n, the power of two built from its
bits. Below 2^-1022 (subnormal results) the power is taken in two factors. The tests compare
with the C library over 10^6 arguments: within 2 units in the last place
(``tests/test_exponential.py``). exp(NaN) is NaN, exp(x) is +inf above ln(DBL_MAX) and 0 below
the log of the smallest subnormal.
"""

from __future__ import annotations

from quadsim._jit.float_bits import bits_float, float_bits
from quadsim._jit.fused import fma
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm

_LOG2E = 1.4426950408889634073599
# ln 2 as C1 + C2, C1 with few bits so that n C1 is exact for the n of every finite result.
_C1 = 6.93145751953125e-1
_C2 = 1.42860682030941723212e-6
# e^r = 1 + 2 r P(r^2) / (Q(r^2) - r P(r^2)) on |r| <= ln 2 / 2 (Cephes exp.c).
_P0, _P1, _P2 = 1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1
_Q0, _Q1 = 3.00198505138664455042e-6, 2.52448340349684104192e-3
_Q2, _Q3 = 2.27265548208155028766e-1, 2.00000000000000000009e0
#: Beyond these, e^x is +inf (above ln of the largest double) or 0 (below ln of the smallest
#: subnormal, 2^-1074, less half its unit).
MAX_ARGUMENT = 7.09782712893383996843e2
MIN_ARGUMENT = -7.451332191019412076235e2
# Adding it to a float of magnitude below 2^51 rounds it to an integer held in its low bits.
_ROUNDING_SHIFT = 1.5 * 2.0**52
_SHIFT_BITS = float_bits(_ROUNDING_SHIFT)
_EXPONENT_BIAS = 1023
_MANTISSA_BITS = 52
# The power of two of a subnormal result in two factors: 2^(n + 54) 2^-54.
_SUBNORMAL_SHIFT = 54
_SUBNORMAL_SCALE = 2.0**-54


@compiled_once(python=True)
def exp(x):
    """e^x of a float64 ``x``, within 2 units in the last place (module docstring)."""
    inline_in_llvm()  # compiled once; LLVM inlines it, so loops still vectorise
    shifted = fma(x, _LOG2E, _ROUNDING_SHIFT)
    q = shifted - _ROUNDING_SHIFT  # n, the nearest integer to x / ln 2
    r = fma(-q, _C2, fma(-q, _C1, x))
    rr = r * r
    p = r * fma(fma(_P0, rr, _P1), rr, _P2)
    e = fma(2.0, p / (fma(fma(fma(_Q0, rr, _Q1), rr, _Q2), rr, _Q3) - p), 1.0)
    # n from the shifted float's bits (integer arithmetic, where AVX2 converts no float64 to
    # a 64-bit integer); 2^n from the bits of its exponent field.
    n = float_bits(shifted) - _SHIFT_BITS
    low = n < 1 - _EXPONENT_BIAS + 1  # 2^n would be subnormal
    high = n > _EXPONENT_BIAS  # 2^1024 is not a double; e^r < 1 there
    k = n + _SUBNORMAL_SHIFT if low else (n - 1 if high else n)
    scale = _SUBNORMAL_SCALE if low else (2.0 if high else 1.0)
    value = e * bits_float((k + _EXPONENT_BIAS) << _MANTISSA_BITS) * scale
    value = 0.0 if x < MIN_ARGUMENT else value
    return float("inf") if x > MAX_ARGUMENT else value
