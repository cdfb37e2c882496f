"""Sine, cosine, arc tangent and arc sine that the compiler can vectorise.

A call to the C library's ``sin`` is opaque to LLVM: a loop over vehicles that
makes one runs one vehicle at a time. These functions are plain arithmetic
(fused multiply-adds, one division, ``sqrt`` and integer tests of a float's bits) with
selects instead of branches, so LLVM turns a loop of them into AVX/AVX-512
code that works on 4 or 8 vehicles at once. Every path of quadsim (single
flight, batch, reference, tests) uses them for the attitude equations, so a
batched flight and a single one compute bit-identical numbers.

Method (S. L. Moshier, *Methods and Programs for Mathematical Functions*, 1989,
the Cephes library): sine and cosine reduce x by the nearest multiple of pi/2
in two parts (Cody–Waite with fused multiply-adds; the tests reach |x| = 1e12), then evaluate
minimax polynomials on [-pi/4, pi/4]; the arc tangent reduces to |t| <= 0.66
and evaluates a degree 4/5 rational minimax approximation, and pi/2, pi/4 are
kept as two-part constants. The tests compare with the C library over
10^6 arguments: errors stay within about 1e-16 relative (a few units in the
last place); see ``tests/test_trig.py``. Sine and cosine of a non-finite
argument, and the arc tangent of a NaN, are NaN.

Each has a float32 twin (Cephes' float32 polynomials, every constant a float32), which
compiled code picks for float32 arguments, so that the float32 loops
(:mod:`quadsim._jit.precision`) compute in float32 throughout: within 3 units of float32's
spacing at 1 of the exact values (``tests/test_precision.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from quadsim._jit.float_bits import float_bits
from quadsim._jit.fused import fma
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.precision import real

_TWO_OVER_PI = 2.0 / math.pi
#: Adding it to a float of magnitude below 2^51 rounds it to an integer (ulp 1 above 2^52).
_ROUNDING_SHIFT = 1.5 * 2.0**52

# Minimax coefficients on [-pi/4, pi/4] (Cephes sin.c): sin r = r + r^3 S(r^2),
# cos r = 1 - r^2 / 2 + r^4 C(r^2).
_S0, _S1, _S2 = 1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6
_S3, _S4, _S5 = -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1
_C0, _C1, _C2 = -1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7
_C3, _C4, _C5 = 2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2

# atan t = t + t^3 P(t^2) / Q(t^2) on |t| <= 0.66 (Cephes atan.c); Q is monic.
_P0, _P1, _P2 = -8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1
_P3, _P4 = -1.228866684490136173410e2, -6.485021904942025371773e1
_Q0, _Q1, _Q2 = 2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2
_Q3, _Q4 = 4.853903996359136964868e2, 1.945506571482613964425e2
# pi/4 and pi/2 as a double plus the rest; below this bound atan needs no reduction.
_PIO4 = 7.85398163397448309616e-1
_PIO2 = 1.57079632679489661923
_PIO4_LO = 0.5 * 6.123233995736765886130e-17
_PIO2_LO = 6.123233995736765886130e-17
_PI_HI = 2.0 * _PIO2
_PI_LO = 2.0 * _PIO2_LO
_ATAN_SMALL = 0.66


def sin_cos(x):
    """sin x and cos x together (x in rad), as the pair (sin, cos).

    In compiled code a float32 ``x`` gives float32 values, computed in float32
    (:func:`_sin_cos_single`); any other number, float64 ones.
    """
    return _sin_cos_double(x)


@overload(sin_cos, inline="always")
def _sin_cos_compiled(x):
    if x == types.float32:
        return lambda x: _sin_cos_single(x)
    if isinstance(x, types.Number):
        return lambda x: _sin_cos_double(x)
    return None


@compiled_once(python=True)
def _sin_cos_double(x):
    """:func:`sin_cos` in float64."""
    inline_in_llvm()  # compiled once; LLVM inlines it, so loops still vectorise
    # x 2/pi rounded to the nearest integer n, plus 1.5 2^52: for |n| < 2^51 the sum's
    # unit in the last place is 1, so it holds n exactly, with n mod 4 in its low bits.
    shifted = fma(x, _TWO_OVER_PI, _ROUNDING_SHIFT)
    q = shifted - _ROUNDING_SHIFT
    # Cody-Waite in two parts: inside an fma the product q _PIO2 is exact.
    r = fma(-q, _PIO2_LO, fma(-q, _PIO2, x))
    rr = r * r
    # Horner's rule in fused multiply-adds: half the instructions, one rounding per link.
    s = fma(fma(fma(fma(fma(_S0, rr, _S1), rr, _S2), rr, _S3), rr, _S4), rr, _S5)
    c = fma(fma(fma(fma(fma(_C0, rr, _C1), rr, _C2), rr, _C3), rr, _C4), rr, _C5)
    s = fma(r * rr, s, r)
    c = fma(rr * rr, c, fma(-0.5, rr, 1.0))
    # Rotate (s, c) by n quarter turns: swap for odd n, negate the sine for n mod 4 in
    # {2, 3} and the cosine for n mod 4 in {1, 2}. (2^51 + n mod 4 is n mod 4.)
    n = float_bits(shifted)
    odd = (n & 1) != 0
    sine = c if odd else s
    cosine = s if odd else c
    sine = -sine if (n & 2) != 0 else sine
    cosine = -cosine if ((n + 1) & 2) != 0 else cosine
    return sine, cosine


# The float32 twin (Cephes sinf.c, cosf.c): the same reduction with a float32 shift
# (1.5 2^23) and pi/2 in two float32 parts; minimax polynomials of float32 accuracy on
# [-pi/4, pi/4]. Every constant a float32, so nothing promotes to float64.
_TWO_OVER_PI_F = np.float32(2.0 / math.pi)
_ROUNDING_SHIFT_F = np.float32(1.5 * 2.0**23)
_PIO2_HI_F = np.float32(math.pi / 2.0)
_PIO2_LO_F = np.float32(math.pi / 2.0 - float(np.float32(math.pi / 2.0)))
_S0_F, _S1_F, _S2_F = (np.float32(c) for c in (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1))
_C0_F, _C1_F, _C2_F = (
    np.float32(c) for c in (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)
)
_HALF_F, _ONE_F = np.float32(0.5), np.float32(1.0)
_BIT0, _BIT1 = np.int32(1), np.int32(2)


@compiled_once(python=True)
def _sin_cos_single(x):
    """:func:`sin_cos` in float32 (|x| below 2^21 rad; tests/test_precision.py)."""
    inline_in_llvm()
    shifted = fma(x, _TWO_OVER_PI_F, _ROUNDING_SHIFT_F)
    q = shifted - _ROUNDING_SHIFT_F
    r = fma(-q, _PIO2_LO_F, fma(-q, _PIO2_HI_F, x))
    rr = r * r
    s = fma(fma(_S0_F, rr, _S1_F), rr, _S2_F)
    c = fma(fma(_C0_F, rr, _C1_F), rr, _C2_F)
    s = fma(r * rr, s, r)
    c = fma(rr * rr, c, fma(-_HALF_F, rr, _ONE_F))
    n = float_bits(shifted)
    odd = (n & _BIT0) != 0
    sine = c if odd else s
    cosine = s if odd else c
    sine = -sine if (n & _BIT1) != 0 else sine
    cosine = -cosine if ((n + _BIT0) & _BIT1) != 0 else cosine
    return sine, cosine


@njit(cache=True, inline="always")
def sin(x):
    """sin x (x in rad)."""
    return sin_cos(x)[0]


@njit(cache=True, inline="always")
def cos(x):
    """cos x (x in rad)."""
    return sin_cos(x)[1]


@njit(cache=True, inline="always")
def _atan_ratio(small, big):
    """atan(small / big) (rad) for 0 <= small <= big, one reduction step, then the rational
    approximation. One division: past the reduction bound, atan t = pi/4 + atan u with
    u = (t - 1) / (t + 1) = (small - big) / (small + big), taken in one step."""
    large = small > _ATAN_SMALL * big
    numerator = small - big if large else small
    denominator = small + big if large else big
    # atan(0 / 0) is 0 here: the angle of the origin.
    u = numerator / denominator if big > 0.0 else 0.0
    uu = u * u
    p = fma(fma(fma(fma(_P0, uu, _P1), uu, _P2), uu, _P3), uu, _P4)
    q = fma(fma(fma(fma(uu + _Q0, uu, _Q1), uu, _Q2), uu, _Q3), uu, _Q4)
    v = fma(u, uu * p / q, u)
    return (_PIO4 + (v + _PIO4_LO)) if large else v


def atan2(y, x):
    """The angle (rad) of the point (x, y), in [-pi, pi]; atan2(0, 0) = 0.

    In compiled code float32 ``y`` and ``x`` give a float32 angle, computed in float32
    (:func:`_atan2_single`); any other numbers, a float64 one.
    """
    return _atan2_double(y, x)


@overload(atan2, inline="always")
def _atan2_compiled(y, x):
    if y == types.float32 and x == types.float32:
        return lambda y, x: _atan2_single(y, x)
    if isinstance(y, types.Number) and isinstance(x, types.Number):
        return lambda y, x: _atan2_double(y, x)
    return None


@compiled_once(python=True)
def _atan2_double(y, x):
    """:func:`atan2` in float64."""
    inline_in_llvm()  # compiled once; LLVM inlines it, so loops still vectorise
    ax, ay = abs(x), abs(y)
    big = ax if ax > ay else ay
    small = ay if ax > ay else ax
    angle = _atan_ratio(small, big)
    angle = ((_PIO2 - angle) + _PIO2_LO) if ay > ax else angle
    angle = ((_PI_HI - angle) + _PI_LO) if x < 0.0 else angle
    angle = math.copysign(angle, y)
    # The comparisons above would turn a NaN argument into a number.
    return angle if (x == x and y == y) else math.nan


@compiled_once(python=True)
def asin(s):
    """arcsin s (rad) for -1 <= s <= 1 (float32 for a float32 ``s``, as :func:`atan2`)."""
    inline_in_llvm()  # compiled once; LLVM inlines it, so loops still vectorise
    one = real(1.0, s)
    return atan2(s, math.sqrt((one - s) * (one + s)))


# The float32 arc tangent (Cephes atanf.c): reduced to |u| <= tan(pi/8) (one step past it,
# as in _atan_ratio), then its float32 minimax polynomial; pi/4 and pi/2 in two float32 parts.
_P0_F, _P1_F, _P2_F, _P3_F = (
    np.float32(c)
    for c in (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)
)
_TAN_PI_8_F = np.float32(math.tan(math.pi / 8.0))
_PIO4_F = np.float32(math.pi / 4.0)
_PIO4_LO_F = np.float32(math.pi / 4.0 - float(_PIO4_F))
_PI_HI_F = np.float32(math.pi)
_PI_LO_F = np.float32(math.pi - float(_PI_HI_F))
_ZERO_F = np.float32(0.0)
_NAN_F = np.float32(math.nan)


@njit(cache=True, inline="always")
def _atan_ratio_single(small, big):
    """:func:`_atan_ratio` in float32."""
    large = small > _TAN_PI_8_F * big
    numerator = small - big if large else small
    denominator = small + big if large else big
    u = numerator / denominator if big > _ZERO_F else _ZERO_F
    uu = u * u
    p = fma(fma(fma(_P0_F, uu, _P1_F), uu, _P2_F), uu, _P3_F)
    v = fma(u * uu, p, u)
    return (_PIO4_F + (v + _PIO4_LO_F)) if large else v


@compiled_once(python=True)
def _atan2_single(y, x):
    """:func:`atan2` in float32."""
    inline_in_llvm()
    ax, ay = abs(x), abs(y)
    big = ax if ax > ay else ay
    small = ay if ax > ay else ax
    angle = _atan_ratio_single(small, big)
    angle = ((_PIO2_HI_F - angle) + _PIO2_LO_F) if ay > ax else angle
    angle = ((_PI_HI_F - angle) + _PI_LO_F) if x < _ZERO_F else angle
    angle = math.copysign(angle, y)
    return angle if (x == x and y == y) else _NAN_F
