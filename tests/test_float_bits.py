"""The bit pattern of a float, compiled and interpreted, against numpy's view."""

import math

import numpy as np
from numba import njit

from quadsim._jit.float_bits import float_bits


@njit(cache=True)
def _bits_all(x):
    out = np.empty(x.size, dtype=np.int64)
    for i in range(x.size):
        out[i] = float_bits(x[i])
    return out


def test_bits_are_numpys_reinterpretation():
    x = np.concatenate(
        [np.random.default_rng(5).normal(size=1000) * 1e10,
         [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.5 * 2.0**52]]
    )  # fmt: skip
    expected = x.view(np.int64)
    np.testing.assert_array_equal(_bits_all(x), expected)
    np.testing.assert_array_equal([float_bits(float(v)) for v in x], expected)


def test_shifted_integer_sits_in_the_low_bits():
    # What trig.sin_cos relies on: n + 1.5 2^52 holds n mod 4 in its two lowest bits.
    for n in range(-9, 10):
        assert float_bits(n + 1.5 * 2.0**52) & 3 == n % 4
