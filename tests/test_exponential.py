"""quadsim._jit.exponential.exp against the C library's exp, and its loop vectorised."""

from __future__ import annotations

import math
import re

import numpy as np
from numba import njit

from quadsim._jit.exponential import MAX_ARGUMENT, MIN_ARGUMENT, exp
from quadsim.engine.env_observe import rewards

_SMALLEST_NORMAL = 2.2250738585072014e-308
_SMALLEST_SUBNORMAL = 5e-324


@njit(cache=True, error_model="numpy")
def _exp_all(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = exp(x[i])
    return out


def _arguments() -> np.ndarray:
    rng = np.random.default_rng(11)
    return np.concatenate([
        rng.uniform(MIN_ARGUMENT, MAX_ARGUMENT, 600_000),
        rng.uniform(-1.0, 1.0, 200_000),
        rng.uniform(-40.0, 0.0, 200_000),  # the rewards' exp(-cost)
        # Around the multiples of ln 2 / 2, where the reduction changes its integer.
        (np.arange(-1074, 1023) + 0.5) * math.log(2.0) + rng.uniform(-1e-12, 1e-12, 2097),
    ])  # fmt: skip


def test_within_two_units_in_the_last_place_of_the_c_library():
    x = _arguments()
    got, expected = _exp_all(x), np.array([math.exp(v) for v in x])
    normal = expected >= _SMALLEST_NORMAL
    ulps = np.abs(got[normal] - expected[normal]) / np.spacing(expected[normal])
    assert ulps.max() <= 2.0
    assert ulps.mean() < 0.3  # most are correctly rounded
    # Subnormal results (below 2^-1022): within one of their unit, 2^-1074.
    tiny = ~normal
    assert tiny.sum() > 10_000
    np.testing.assert_array_less(np.abs(got[tiny] - expected[tiny]), 1.5 * _SMALLEST_SUBNORMAL)


def test_the_ends_of_the_range_and_the_special_values():
    x = np.array([0.0, -0.0, 1.0, MAX_ARGUMENT, 709.79, math.inf, -708.4, -745.13,
                  MIN_ARGUMENT - 1e-3, -1e300, -math.inf, math.nan])  # fmt: skip
    got = _exp_all(x)
    assert got[0] == got[1] == 1.0
    assert got[2] == math.e or abs(got[2] - math.e) == np.spacing(math.e)
    assert math.isfinite(got[3]) and got[3] == math.exp(MAX_ARGUMENT) > 1.79e308
    assert got[4] == got[5] == math.inf
    assert 0.0 < got[6] < _SMALLEST_NORMAL and got[7] == _SMALLEST_SUBNORMAL
    assert got[8] == got[9] == got[10] == 0.0
    assert math.isnan(got[11])


def test_the_interpreter_computes_the_compiled_bits():
    x = _arguments()[::997]
    np.testing.assert_array_equal([exp.py_func(float(v)) for v in x], _exp_all(x))


@njit(cache=True, error_model="numpy")
def _rewards_of(reward, terminated):
    rewards(0, reward.size, reward, terminated)


def test_the_rewards_loop_takes_four_exponentials_per_instruction():
    # The reason for quadsim's exp: the C library's call keeps the loop one vehicle at a time.
    cost = np.array([0.5, math.inf, 2.0, math.nan, 0.0])
    terminated = np.array([False, True, False, True, False])
    reward = cost.copy()
    _rewards_of(reward, terminated)
    np.testing.assert_array_equal(reward, [exp(-0.5), 0.0, exp(-2.0), 0.0, 1.0])
    code = _rewards_of.inspect_asm(_rewards_of.signatures[0])
    assert re.search(r"vdivpd\s+[^\n]*%ymm", code), "the rewards' loop is not vectorised"
