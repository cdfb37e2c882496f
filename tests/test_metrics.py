"""Tests for quadsim.analysis.metrics against python-control's step_info.

Reference values come from ``control.step_info`` or from signals whose answer
is known by construction, never from the code under test.
"""

import math

import control
import numpy as np
import pytest

from quadsim.analysis.metrics import SeedMetrics, StepMetrics, seed_metrics, step_metrics

# step_info key -> StepMetrics field.
FIELD_OF_KEY = {
    "RiseTime": "rise_time",
    "SettlingTime": "settling_time",
    "SettlingMin": "settling_min",
    "SettlingMax": "settling_max",
    "Overshoot": "overshoot",
    "Undershoot": "undershoot",
    "Peak": "peak",
    "PeakTime": "peak_time",
    "SteadyStateValue": "steady_state",
}

T = np.linspace(0.0, 15.0, 3001)
WN = 3.0


def second_order(zeta, wn=WN):
    return control.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])


def assert_matches_step_info(metrics, info, rtol=1e-12):
    got = metrics.as_dict()
    for key, field in FIELD_OF_KEY.items():
        ref = info[key]
        if math.isnan(ref):
            assert math.isnan(got[field]), (field, got[field])
        else:
            assert got[field] == pytest.approx(ref, rel=rtol, abs=1e-14), (field, got[field], ref)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 1.0, 2.0])
def test_second_order_matches_step_info_for_system(zeta):
    sys = second_order(zeta)
    _, y = control.step_response(sys, T=T)
    dc = float(np.real(sys.dcgain()))
    ref = control.step_info(sys, T=T)
    m = step_metrics(T, y, initial=0.0, final=dc)
    assert_matches_step_info(m, ref)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 1.0, 2.0])
def test_second_order_matches_step_info_for_sampled_data(zeta):
    _, y = control.step_response(second_order(zeta), T=T)
    ref = control.step_info(y, T)
    # Defaults: initial = y[0] (0 for this strictly proper system), final = y[-1].
    assert y[0] == 0.0
    m = step_metrics(T, y)
    assert_matches_step_info(m, ref)


def test_second_order_reference_values_are_sensible():
    # Guards against both implementations agreeing on nonsense: zeta = 0.5
    # overshoots by exp(-pi*zeta/sqrt(1-zeta^2)) = 16.3 % at t = pi/wd.
    zeta = 0.5
    m = step_metrics(T, control.step_response(second_order(zeta), T=T)[1], final=1.0)
    wd = WN * math.sqrt(1 - zeta**2)
    assert m.overshoot == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.01
    )
    assert m.peak_time == pytest.approx(math.pi / wd, abs=T[1])
    assert m.undershoot == 0.0


def test_no_overshoot_reported_as_zero():
    # Analytic monotone responses (the simulated critically damped one
    # overshoots 1 by ~1e-14 of round-off, which is then correctly reported).
    a, b = WN * (2.0 - math.sqrt(3.0)), WN * (2.0 + math.sqrt(3.0))  # zeta = 2 poles
    crit = 1.0 - (1.0 + WN * T) * np.exp(-WN * T)
    over = 1.0 - (b * np.exp(-a * T) - a * np.exp(-b * T)) / (b - a)
    for y in (crit, over):
        assert y.max() <= 1.0
        m = step_metrics(T, y, final=1.0)
        assert m.overshoot == 0.0
        assert m.undershoot == 0.0
        assert m.rise_time > 0.0


def test_non_minimum_phase_matches_step_info():
    sys = control.tf([-1.0, 1.0], [1.0, 2.0, 1.0])
    _, y = control.step_response(sys, T=T)
    ref_sys = control.step_info(sys, T=T)
    ref_data = control.step_info(y, T)
    assert ref_sys["Undershoot"] > 0.0
    assert_matches_step_info(step_metrics(T, y, initial=0.0, final=1.0), ref_sys)
    assert_matches_step_info(step_metrics(T, y), ref_data)
    # Analytic: y = 1 - (1 + 2t) e^{-t}, minimum at t = 0.5 of 1 - 2 e^{-1/2}.
    assert step_metrics(T, y, final=1.0).undershoot == pytest.approx(
        -100 * (1 - 2 * math.exp(-0.5)), rel=1e-6
    )


@pytest.mark.parametrize("gain", [-2.0, -0.5, 3.0])
def test_steps_of_either_sign_match_step_info_in_every_field(gain):
    # step_info's Peak is max |y|, positive for a negative-going step: so is ours.
    _, y = control.step_response(second_order(0.3), T=T)
    y = gain * y
    ref = control.step_info(y, T)
    m = step_metrics(T, y)
    assert_matches_step_info(m, ref)
    assert m.peak == pytest.approx(float(np.abs(y).max()), rel=1e-12)
    assert m.peak > 0.0
    assert m.overshoot > 0.0


@pytest.mark.parametrize("threshold, limits", [(0.05, (0.05, 0.95)), (0.01, (0.0, 1.0))])
def test_custom_threshold_and_limits_match_step_info(threshold, limits):
    _, y = control.step_response(second_order(0.4), T=T)
    ref = control.step_info(y, T, SettlingTimeThreshold=threshold, RiseTimeLimits=limits)
    m = step_metrics(T, y, settling_threshold=threshold, rise_limits=limits)
    assert_matches_step_info(m, ref)


def test_step_time_and_initial_shift():
    delay, offset = 1.5, 2.0
    _, y = control.step_response(second_order(0.3), T=T)
    dt = T[1] - T[0]
    t_pre = np.arange(0.0, delay - dt / 2, dt)
    # Pre-step samples are wild on purpose: they must be ignored entirely.
    y_pre = offset + 10.0 * np.sin(7.0 * t_pre)
    t_all = np.concatenate([t_pre, T + delay])
    y_all = np.concatenate([y_pre, y + offset])

    ref = control.step_info(y, T)
    m = step_metrics(t_all, y_all, step_time=delay, final=y[-1] + offset)
    assert m.rise_time == pytest.approx(ref["RiseTime"], abs=1e-9)
    assert m.settling_time == pytest.approx(ref["SettlingTime"], abs=1e-9)
    assert m.peak_time == pytest.approx(ref["PeakTime"], abs=1e-9)
    assert m.overshoot == pytest.approx(ref["Overshoot"], rel=1e-9)
    assert m.undershoot == pytest.approx(ref["Undershoot"], abs=1e-9)
    assert m.peak == pytest.approx(ref["Peak"] + offset, rel=1e-12)
    assert m.steady_state == pytest.approx(ref["SteadyStateValue"] + offset, rel=1e-12)
    assert m.settling_min == pytest.approx(ref["SettlingMin"] + offset, rel=1e-12)
    assert m.settling_max == pytest.approx(ref["SettlingMax"] + offset, rel=1e-12)


def test_step_time_tolerates_rounding():
    # A sample meant to be at the step instant but one ulp early (as k*dt
    # grids produce) must still be used: it carries the pre-step level.
    h = 1e-3
    t = np.arange(3001) * h
    t[999] = np.nextafter(0.999, 0.0)
    y = np.where(np.arange(t.size) >= 1000, 1.0, 0.0)  # ideal sampled step
    m = step_metrics(t, y, step_time=0.999)
    # Had t[999] been dropped, initial would be 1 == final and all would be NaN.
    assert m.rise_time == 0.0
    assert m.peak == 1.0
    assert m.peak_time == pytest.approx(h, abs=1e-12)
    assert m.settling_time == pytest.approx(h, abs=1e-12)


def test_sustained_oscillation_never_settles():
    # Undamped oscillator step response: 1 - cos(3t) about the final value 1.
    y = 1.0 - np.cos(3.0 * T)
    ref = control.step_info(y, T, yfinal=1.0)
    m = step_metrics(T, y, final=1.0)
    assert math.isnan(ref["SettlingTime"])
    assert math.isnan(m.settling_time)
    assert m.overshoot == pytest.approx(100.0, rel=1e-6)
    assert_matches_step_info(m, ref)


def test_ramp_never_settles_against_its_target():
    y = 0.1 * T  # reaches 1.5 at the end, target 2
    m = step_metrics(T, y, final=2.0)
    assert math.isnan(m.settling_time)
    assert math.isnan(m.rise_time)  # never reaches 0.9 * 2 = 1.8


def test_never_rises_gives_nan_rise_fields():
    y = 0.5 * (1.0 - np.exp(-T))
    m = step_metrics(T, y, final=1.0)
    assert math.isnan(m.rise_time)
    assert math.isnan(m.settling_min)
    assert math.isnan(m.settling_max)
    assert math.isnan(m.settling_time)
    assert m.overshoot == 0.0
    # By hand: y rises monotonically from 0 and stays below 0.5, never reaching 0.9 of the
    # step; it never goes below its start (no undershoot); the final value is the one given.
    assert m.undershoot == 0.0
    assert m.steady_state == 1.0
    # python-control's step_info is no reference here: its versions up to at least 0.10
    # index an empty array for a response that never rises (an upstream bug), so the
    # fields above are checked against the hand derivation only, whatever version is installed.


def test_zero_step_gives_nan_except_steady_state():
    y = np.full_like(T, 3.0)
    m = step_metrics(T, y)
    d = m.as_dict()
    assert d.pop("steady_state") == 3.0
    assert all(math.isnan(v) for v in d.values())


@pytest.mark.parametrize("final", [math.inf, math.nan])
def test_non_finite_final_gives_nan(final):
    _, y = control.step_response(second_order(0.5), T=T)
    d = step_metrics(T, y, final=final).as_dict()
    d.pop("steady_state")
    assert all(math.isnan(v) for v in d.values())


def test_as_dict_is_plain_floats_and_frozen():
    m = step_metrics(T, 1.0 - np.exp(-T))
    d = m.as_dict()
    assert list(d) == list(FIELD_OF_KEY.values())
    assert all(type(v) is float for v in d.values())
    with pytest.raises(AttributeError):
        m.peak = 0.0  # type: ignore[misc]
    assert isinstance(m, StepMetrics)


# --- seed_metrics ---------------------------------------------------------


def test_seed_t98_first_order():
    h = 1e-3
    t = np.arange(10001) * h
    y = 1.0 - np.exp(-t)
    s = seed_metrics(t, y, time_offset=1.0)
    expected = math.ceil(-math.log(0.02) / h) * h - 1.0
    assert isinstance(s, SeedMetrics)
    assert s.t98 == pytest.approx(expected, abs=h)
    # Never reaches 1: overshoot is negative, as the script prints it.
    assert s.overshoot_pct == pytest.approx((y.max() - 1.0) * 100.0, rel=1e-12)
    assert s.overshoot_pct < 0.0


def test_seed_t98_with_amplitude_and_zero_offset():
    h = 1e-3
    t = np.arange(10001) * h
    y = 2.5 * (1.0 - np.exp(-2.0 * t))
    s = seed_metrics(t, y, amplitude=2.5, time_offset=0.0)
    assert s.t98 == pytest.approx(-math.log(0.02) / 2.0, abs=h)


def test_seed_overshoot_constructed_maximum():
    t = np.linspace(0.0, 5.0, 501)
    y = np.clip(t, 0.0, 1.0)
    y[300] = 1.137  # the constructed maximum
    s = seed_metrics(t, y, amplitude=1.0, time_offset=0.0)
    assert s.overshoot_pct == pytest.approx(13.7, rel=1e-12)
    assert s.t98 == pytest.approx(0.98, abs=1e-12)


def test_seed_never_reached_is_nan():
    t = np.linspace(0.0, 5.0, 501)
    s = seed_metrics(t, 0.5 * np.ones_like(t))
    assert math.isnan(s.t98)
    assert s.overshoot_pct == pytest.approx(-50.0)


def test_seed_negative_amplitude_mirrors():
    t = np.linspace(0.0, 5.0, 501)
    y = -np.clip(t, 0.0, 1.2)
    s = seed_metrics(t, y, amplitude=-1.0, time_offset=0.0)
    assert s.t98 == pytest.approx(0.98, abs=1e-12)
    assert s.overshoot_pct == pytest.approx(20.0, rel=1e-12)


# --- input validation -----------------------------------------------------

_t = np.linspace(0.0, 1.0, 11)
_y = np.linspace(0.0, 1.0, 11)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"t": _t[:-1]}, "^t and y must have equal length"),
        ({"t": _t[::-1]}, "^t must be strictly increasing"),
        ({"t": np.r_[_t[:5], _t[4], _t[6:]]}, "^t must be strictly increasing"),
        ({"y": np.r_[_y[:3], np.nan, _y[4:]]}, r"^y must be finite.*y\[3\]"),
        ({"t": np.r_[_t[:3], np.inf, _t[4:]]}, "^t must be finite"),
        ({"t": _t.reshape(1, -1), "y": _y.reshape(1, -1)}, "^t must be 1-D"),
        ({"t": _t[:1], "y": _y[:1]}, "at least 2 samples"),
        ({"settling_threshold": 0.0}, "^settling_threshold"),
        ({"settling_threshold": 1.0}, "^settling_threshold"),
        ({"settling_threshold": math.nan}, "^settling_threshold"),
        ({"rise_limits": (0.9, 0.1)}, "^rise_limits"),
        ({"rise_limits": (-0.1, 0.9)}, "^rise_limits"),
        ({"rise_limits": (0.1, 1.1)}, "^rise_limits"),
        ({"rise_limits": (0.1,)}, "^rise_limits"),
        ({"step_time": -0.5}, "^step_time"),
        ({"step_time": 1.0}, "^step_time"),
        ({"step_time": 2.0}, "^step_time"),
        ({"step_time": 0.95}, "^step_time.*fewer than 2"),
        ({"initial": math.nan}, "^initial"),
    ],
)
def test_step_metrics_rejects_bad_input(kwargs, match):
    args = {"t": _t, "y": _y, **kwargs}
    t, y = args.pop("t"), args.pop("y")
    with pytest.raises(ValueError, match=match):
        step_metrics(t, y, **args)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"amplitude": 0.0}, "^amplitude must be non-zero"),
        ({"amplitude": math.inf}, "^amplitude must be finite"),
        ({"time_offset": math.nan}, "^time_offset"),
        ({"y": _y[:-1]}, "equal length"),
        ({"y": np.r_[_y[:-1], np.nan]}, "^y must be finite"),
    ],
)
def test_seed_metrics_rejects_bad_input(kwargs, match):
    args = {"t": _t, "y": _y, **kwargs}
    t, y = args.pop("t"), args.pop("y")
    with pytest.raises(ValueError, match=match):
        seed_metrics(t, y, **args)
