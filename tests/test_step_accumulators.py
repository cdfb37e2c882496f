"""Metrics accumulated sample by sample against step_metrics on the whole record."""

import math

import numpy as np
import pytest
from numba import njit

from quadsim._jit import layout
from quadsim.analysis.metrics import step_metrics
from quadsim.engine.accumulators import (
    THRESHOLDS,
    accumulate_channel,
    accumulate_samples,
    metrics_of,
    running_at_step,
    start_channel,
)

_CONSTANTS = layout.ACC_CONSTANTS
_N_RUNNING = layout.ACC_RUNNING


@njit(cache=True)
def _accumulate_z(y, n_valid, k0, setpoint, thresholds):
    """The accumulators of one channel (stored as z) fed the samples y, valid below n_valid."""
    acc = np.full((layout.N_ACCUMULATOR, 1), math.nan)
    running = running_at_step(math.nan)
    constants = start_channel(0.0, 0.0, thresholds)  # read only from the step on
    for k in range(y.size):
        if k == k0:
            constants = start_channel(y[k], setpoint, thresholds)
            running = running_at_step(running[-1])
        running = accumulate_channel(constants, running, k, y[k], k < n_valid)
    for i in range(_CONSTANTS):
        acc[i, 0] = constants[i]
    for i in range(_N_RUNNING):
        acc[_CONSTANTS + i, 0] = running[i]
    return acc


def _response(rng, n: int, k0: int, setpoint: float) -> np.ndarray:
    """A damped, noisy step response from y0 toward the setpoint after sample k0."""
    t = np.arange(n) * 1e-3
    y0 = float(rng.uniform(-0.5, 0.5))
    zeta, omega = rng.uniform(0.2, 1.2), rng.uniform(2.0, 8.0)
    s = np.clip(t - t[k0], 0.0, None)
    wd = omega * math.sqrt(abs(1.0 - zeta**2)) + 1e-9
    shape = 1.0 - np.exp(-zeta * omega * s) * np.cos(wd * s)
    y = y0 + (setpoint - y0) * shape + rng.normal(0.0, 1e-4, n)
    y[:k0] = y0 + rng.normal(0.0, 1e-3, k0)
    return y


@pytest.mark.parametrize("seed", range(12))
def test_accumulated_metrics_equal_step_metrics_of_the_valid_record(seed):
    rng = np.random.default_rng(seed)
    n, k0 = 3000, int(rng.integers(0, 500))
    setpoint = float(rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 2.0))
    y = _response(rng, n, k0, setpoint)
    # Half the flights stop early; what follows their last valid sample is garbage.
    n_valid = n if seed % 2 == 0 else int(rng.integers(k0 + 2, n))
    y[n_valid:] = rng.uniform(-1e3, 1e3, n - n_valid)
    h = 1e-3
    setpoints = np.array([[setpoint, 0.0, 0.0, 0.0]])
    acc = _accumulate_z(y, n_valid, k0, setpoint, THRESHOLDS)
    got = metrics_of(acc, np.array([n_valid]), k0, setpoints, h, False)

    valid = y[:n_valid]
    t = np.arange(n_valid) * h
    m = step_metrics(t, valid, step_time=t[k0], initial=valid[k0], final=setpoint)
    D = setpoint - valid[k0]
    reached = np.flatnonzero(np.sign(D) * (valid[k0:] - valid[k0] - 0.98 * D) >= 0)
    t98 = t[k0 + reached[0]] - t[k0] if reached.size else math.nan
    for name, expected in (("t98", t98), ("rise_time", m.rise_time),
                           ("settling_time", m.settling_time)):  # fmt: skip
        np.testing.assert_allclose(got[f"altitude_{name}"][0], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["altitude_overshoot"][0], m.overshoot, rtol=1e-12, atol=1e-12)
    assert got["altitude_final_error"][0] == valid[-1] - setpoint
    assert got["t_end"][0] == (n_valid - 1) * h


def test_a_level_never_reached_and_a_flight_too_short_give_nan():
    n, k0, setpoint = 400, 100, 1.0
    y = np.concatenate((np.zeros(k0), np.linspace(0.0, 0.5, n - k0)))  # stops at half way
    acc = _accumulate_z(y, n, k0, setpoint, THRESHOLDS)
    got = metrics_of(acc, np.array([n]), k0, np.array([[setpoint, 0, 0, 0]]), 1e-3, False)
    assert math.isnan(got["altitude_t98"][0]) and math.isnan(got["altitude_rise_time"][0])
    assert math.isnan(got["altitude_settling_time"][0])
    assert got["altitude_overshoot"][0] == 0.0
    # One valid sample after the step is too few to measure anything but the final value.
    short = metrics_of(acc, np.array([k0 + 1]), k0, np.array([[setpoint, 0, 0, 0]]), 1e-3, False)
    for name in ("t98", "overshoot", "rise_time"):
        assert math.isnan(short[f"altitude_{name}"][0])


@njit(cache=True)
def _accumulate_four(constants, running, k, values, valid):
    return accumulate_samples(constants, running, k, values, valid)


def test_accumulate_samples_is_accumulate_channel_sample_by_sample():
    constants = start_channel(0.1, 1.0, THRESHOLDS)
    running = running_at_step(math.nan)
    values = (0.05, 0.2, 0.95, 1.03)
    valid = (1.0, 1.0, 1.0, 0.0)  # the last sample is past the flight's stop
    expected = running
    for i in range(4):
        expected = accumulate_channel(constants, expected, 7 + i, values[i], valid[i] != 0.0)
    got = _accumulate_four(constants, running, 7, values, valid)
    assert got == expected
    assert accumulate_samples(constants, running, 7, values, valid) == expected
    # Only the first sample is below the 10 % level (0.09 from y0): 0.2 - 0.1 reaches it.
    assert got[0] == 1.0
    # The invalid last sample changes neither the peak nor the last value.
    assert got[4] == pytest.approx(0.85)
    assert got[5] == 0.95
