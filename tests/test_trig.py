"""The vectorisable trigonometric functions against the C library (numpy)."""

import math

import numpy as np
import pytest
from numba import njit

from cpu_helpers import requires_x86_avx
from quadsim._jit import trig

#: A few units in the last place of results of order 1 (the C library is
#: itself correctly rounded to within 1 ulp).
TOLERANCE = 5e-16


@njit(cache=True)
def _sin_cos_all(x):
    out = np.empty((2, x.size))
    for i in range(x.size):
        out[0, i], out[1, i] = trig.sin_cos(x[i])
    return out


@njit(cache=True)
def _atan2_all(y, x):
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = trig.atan2(y[i], x[i])
    return out


@njit(cache=True)
def _asin_all(s):
    out = np.empty(s.size)
    for i in range(s.size):
        out[i] = trig.asin(s[i])
    return out


@pytest.mark.parametrize("bound", [1.0, 10.0, 1e3, 1e5, 1e12])
def test_sin_cos_match_the_c_library(bound):
    x = np.random.default_rng(1).uniform(-bound, bound, 200_000)
    out = _sin_cos_all(x)
    assert np.max(np.abs(out[0] - np.sin(x))) <= TOLERANCE
    assert np.max(np.abs(out[1] - np.cos(x))) <= TOLERANCE


def test_sin_cos_at_quadrant_boundaries_and_special_values():
    x = np.array([0.0, -0.0, math.pi / 4, math.pi / 2, math.pi, 1.5 * math.pi, -math.pi / 2])
    out = _sin_cos_all(x)
    assert np.max(np.abs(out[0] - np.sin(x))) <= TOLERANCE
    assert np.max(np.abs(out[1] - np.cos(x))) <= TOLERANCE
    assert np.all(np.isnan(_sin_cos_all(np.array([math.nan, math.inf, -math.inf]))))


def test_atan2_matches_the_c_library_in_every_quadrant_and_scale():
    rng = np.random.default_rng(2)
    scale = rng.choice([1e-6, 1.0, 1e6], size=(2, 200_000))
    y, x = rng.normal(size=(2, 200_000)) * scale
    expected = np.arctan2(y, x)
    assert np.max(np.abs(_atan2_all(y, x) - expected)) <= 2 * TOLERANCE


def test_atan2_special_values():
    y = np.array([0.0, 0.0, -0.0, 1.0, -1.0, 1.0, math.nan, 1.0])
    x = np.array([0.0, -1.0, -1.0, 0.0, 0.0, 1.0, 1.0, math.nan])
    out = _atan2_all(y, x)
    np.testing.assert_array_equal(out[:6], np.arctan2(y[:6], x[:6]))
    assert np.all(np.isnan(out[6:]))


def test_asin_matches_the_c_library_up_to_the_ends():
    s = np.concatenate([np.random.default_rng(3).uniform(-1, 1, 200_000), [-1.0, 0.0, 1.0]])
    assert np.max(np.abs(_asin_all(s) - np.arcsin(s))) <= 2 * TOLERANCE


@requires_x86_avx
def test_a_loop_of_sin_cos_is_vectorised():
    """The reason the module exists: LLVM emits packed (vector) arithmetic for it."""
    # A fresh dispatcher: one loaded from the cache has no assembly to show.
    fresh = njit(_sin_cos_all.py_func)
    fresh(np.linspace(-1.0, 1.0, 8))
    assembly = "\n".join(fresh.inspect_asm().values())
    assert "pd\t%ymm" in assembly or "pd\t%zmm" in assembly
