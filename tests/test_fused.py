"""The fused multiply-add: one rounding, the same compiled and interpreted."""

import math
from fractions import Fraction

import numpy as np
from numba import njit

from quadsim._jit.fused import _exact_fma, fma


@njit(cache=True)
def _fma_all(a, b, c):
    out = np.empty(a.size)
    for i in range(a.size):
        out[i] = fma(a[i], b[i], c[i])
    return out


def _operands(seed: int, size: int):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-2.0, 2.0, (2, size))
    # c near -a*b: the cancellation where one rounding and two differ most.
    c = -(a * b) * (1.0 + rng.uniform(-1e-8, 1e-8, size))
    return a, b, c


def test_compiled_fma_is_the_correctly_rounded_value():
    a, b, c = _operands(3, 2000)
    compiled = _fma_all(a, b, c)
    exact = np.array(
        [float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in zip(a, b, c, strict=True)]
    )
    np.testing.assert_array_equal(compiled, exact)
    # And it is not the twice-rounded a * b + c, which the operands are chosen to expose.
    assert np.count_nonzero(compiled != a * b + c) > 1000


def test_interpreted_fma_equals_the_compiled_one():
    a, b, c = _operands(4, 500)
    interpreted = np.array([fma(x, y, z) for x, y, z in zip(a, b, c, strict=True)])
    np.testing.assert_array_equal(interpreted, _fma_all(a, b, c))
    # Both against the exact value rounded once, computed here with rationals (before
    # Python 3.13 the interpreted fma is quadsim's own rational one, so this is the check
    # that is independent of it).
    exact = np.array(
        [float(Fraction(x) * Fraction(y) + Fraction(z)) for x, y, z in zip(a, b, c, strict=True)]
    )
    np.testing.assert_array_equal(interpreted, exact)


def test_special_values_follow_ieee():
    assert _exact_fma(1e308, 10.0, 0.0) == math.inf
    assert _exact_fma(-1e308, 10.0, 0.0) == -math.inf
    assert math.isnan(_exact_fma(math.inf, 0.0, 1.0))
    assert _exact_fma(math.inf, 2.0, 1.0) == math.inf
    assert math.isnan(_fma_all(np.array([math.nan]), np.array([1.0]), np.array([1.0]))[0])
