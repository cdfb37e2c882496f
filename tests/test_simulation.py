"""End-to-end tests of quadsim.simulate.

Expected values come from the seed report and script-facts.md (the published
numbers), from closed-form/scipy solutions of the linear closed loops, and from
numpy recomputations; never from the code under test.
"""

import dataclasses
import math
import re

import numpy as np
import pytest
import scipy.linalg

import quadsim
from quadsim import StepScenario
from quadsim._jit import layout
from quadsim.sim.result import SEED_CSV_COLUMNS

SCRIPT = quadsim.preset("script")
REPORT = quadsim.preset("report")
ATTITUDE = slice(layout.PHI, layout.R + 1)  # phi, theta, psi, p, q, r

CSV_HEADER = (
    "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,U1,U2,U3,U4,w1,w2,w3,w4,z_des,phi_des,theta_des,psi_des"
)


@pytest.fixture(scope="module")
def script_run():
    return quadsim.simulate("script")


@pytest.fixture(scope="module")
def report_run():
    return quadsim.simulate("report")


def t98_and_overshoot(result, state_name):
    m = quadsim.seed_metrics(result.t, result[state_name])
    return m.t98, m.overshoot_pct


def replace_gains(config, **gains):
    return dataclasses.replace(config, gains=dataclasses.replace(config.gains, **gains))


def replace_vehicle(config, **values):
    return dataclasses.replace(config, vehicle=dataclasses.replace(config.vehicle, **values))


# --- The published numbers ------------------------------------------------------------
@pytest.mark.parametrize(
    ("state", "t98"),
    [("z", 2.510), ("phi", 1.933), ("theta", 1.166), ("psi", 2.576)],
)
def test_script_preset_reproduces_published_98_percent_times(script_run, state, t98):
    got, _ = t98_and_overshoot(script_run, state)
    assert abs(got - t98) < 1e-9


def test_script_preset_reproduces_published_overshoots(script_run):
    # Report: 2.9683 % altitude, 0.0248 % pitch; script's saved roll/yaw values.
    z_os = t98_and_overshoot(script_run, "z")[1]
    theta_os = t98_and_overshoot(script_run, "theta")[1]
    phi_os = t98_and_overshoot(script_run, "phi")[1]
    psi_os = t98_and_overshoot(script_run, "psi")[1]
    assert f"{z_os:.4g}" == "2.968" and round(z_os, 4) == 2.9683
    assert round(theta_os, 4) == 0.0248
    assert f"{phi_os:.4e}" == "-1.3728e-05"
    assert f"{psi_os:.4e}" == "-9.6514e-05"


def test_report_preset_altitude_is_the_earlier_script(report_run):
    t98, overshoot = t98_and_overshoot(report_run, "z")
    assert abs(t98 - 2.989) < 1e-9
    assert round(overshoot, 4) == 0.0455
    # The eq. (25) thrust law alone (script's Iz) gives the same altitude numbers.
    forced = quadsim.simulate(dataclasses.replace(SCRIPT, thrust_law=quadsim.ThrustLaw.FORCE))
    t98_f, overshoot_f = t98_and_overshoot(forced, "z")
    assert abs(t98_f - 2.989) < 1e-9
    assert round(overshoot_f, 4) == 0.0455


def test_report_attitude_differs_from_script_only_through_Iz(script_run, report_run):
    assert REPORT.vehicle.Iz == 7.5e-3
    assert SCRIPT.vehicle.Iz == 1.3e-2
    # Report preset with the script's Iz: attitude bit-identical to the script,
    # so the published attitude numbers come back.
    report_iz13 = quadsim.simulate(replace_vehicle(REPORT, Iz=1.3e-2))
    assert np.array_equal(report_iz13.states[:, ATTITUDE], script_run.states[:, ATTITUDE])
    for state, t98 in (("phi", 1.933), ("theta", 1.166), ("psi", 2.576)):
        assert abs(t98_and_overshoot(report_iz13, state)[0] - t98) < 1e-9
    # Script preset with the report's Iz: attitude bit-identical to the report.
    script_iz75 = quadsim.simulate(replace_vehicle(SCRIPT, Iz=7.5e-3))
    assert np.array_equal(script_iz75.states[:, ATTITUDE], report_run.states[:, ATTITUDE])
    # And Iz does matter: the yaw response of the two presets differs.
    assert abs(t98_and_overshoot(report_run, "psi")[0] - 2.576) > 1e-3


# --- Single channels against the analytic closed loop -----------------------------------
def analytic_second_order(a, b, target, taus):
    """x(tau) of x'' = a (target - x) - b x' from rest at x = 0, via expm."""
    A = np.array([[0.0, 1.0, 0.0], [-a, -b, a * target], [0.0, 0.0, 0.0]])
    return np.array([(scipy.linalg.expm(A * tau) @ np.array([0.0, 0.0, 1.0]))[0] for tau in taus])


CHANNEL_CASES = {
    # channel: (state index, a, b, amplitude); I x'' = Kp (r - x) - Kd x'.
    "roll": (layout.PHI, 0.4 / 7.5e-3, 0.2 / 7.5e-3, 0.01),
    "pitch": (layout.THETA, 0.6 / 7.5e-3, 0.2 / 7.5e-3, 0.01),
    "yaw": (layout.PSI, 0.3 / 1.3e-2, 0.2 / 1.3e-2, 0.01),
    # Script thrust law: z'' = Kp e - Kd z'.
    "altitude": (layout.Z, 1.8, 2.0, 0.01),
}
TAUS = np.array([0.1, 0.3, 1.0, 3.0])


@pytest.mark.parametrize("channel", list(CHANNEL_CASES))
def test_single_channel_follows_analytic_response_to_first_order(channel):
    index, a, b, amplitude = CHANNEL_CASES[channel]
    expected = analytic_second_order(a, b, amplitude, TAUS)
    errors = []
    for h in (1e-3, 5e-4):
        scenario = StepScenario.single_channel(
            channel, amplitude, step_time=0.5, duration=3.6, dt=h
        )
        result = quadsim.simulate("script", scenario)
        assert result.status == "success"
        k = scenario.step_index + np.rint(TAUS / h).astype(int)
        assert np.allclose(result.t[k] - 0.5, TAUS, atol=1e-12)
        errors.append(result.states[k, index] - expected)
    coarse, fine = errors
    assert np.all(np.abs(coarse) < 0.02 * amplitude)
    ratio = coarse / fine
    assert np.all((ratio > 1.6) & (ratio < 2.4)), ratio


def test_roll_alone_differs_from_combined_manoeuvre(script_run):
    alone = quadsim.simulate("script", StepScenario.single_channel("roll"))
    t98_alone = t98_and_overshoot(alone, "phi")[0]
    t98_combined = t98_and_overshoot(script_run, "phi")[0]
    assert abs(t98_combined - 1.933) < 1e-9
    assert abs(t98_alone - t98_combined) > 0.01
    # Alone, pitch and yaw never move.
    assert np.all(alone["theta"] == 0.0)
    assert np.all(alone["psi"] == 0.0)


# --- Non-finite stop ------------------------------------------------------------------
def assert_all_returned_arrays_finite(result):
    for name in ("t", "states", "inputs", "motor_speed_sq", "setpoints"):
        array = getattr(result, name)
        assert np.all(np.isfinite(array)), name
    assert np.all(np.isfinite(result.motor_speeds))
    assert np.all(np.isfinite(result.table()))


def message_time(message):
    match = re.search(r"at t = ([0-9.eE+-]+) s", message)
    assert match, message
    return float(match.group(1))


NONFINITE_CASES = {
    # U2 = 1e200 at the step, p ~ 1e199, phi ~ 1e196 at t = 1.001, then U2 overflows.
    "huge_kp_phi": (replace_gains(SCRIPT, kp_phi=1e200), StepScenario(), "input U2", 1.001),
    # q r = 1e400 overflows in eq. (24) on the first step: p is first to go.
    "huge_rates": (
        SCRIPT,
        StepScenario(initial_state=(0.0,) * 9 + (1e200, 1e200, 1e200)),
        "state p",
        0.001,
    ),
}


@pytest.mark.parametrize("case", list(NONFINITE_CASES))
def test_nonfinite_flight_stops_cleanly(case):
    config, scenario, what, t_fail = NONFINITE_CASES[case]
    result = quadsim.simulate(config, scenario)
    assert result.status == "nonfinite"
    assert not result.success
    assert what in result.message
    assert message_time(result.message) == pytest.approx(t_fail, abs=1e-12)
    # The arrays end at the last valid sample, just before the failure time.
    assert len(result.t) == round(t_fail / scenario.dt)
    assert result.states.shape[0] == result.inputs.shape[0] == len(result.t)
    assert_all_returned_arrays_finite(result)


def test_nonfinite_flight_with_unstable_altitude_loop_returns_finite_arrays():
    # Kd_z h = 10 >> 2: the backward-difference altitude loop is unstable.
    result = quadsim.simulate(replace_gains(SCRIPT, kd_z=1e4))
    assert result.status == "nonfinite"
    # Finite but huge U1 overflows the squared rotor speeds first (1/(4b) ~ 8e3).
    assert "squared speed of rotor" in result.message
    assert "t = " in result.message
    assert np.all(np.isfinite(result.states))
    assert np.all(np.isfinite(result.inputs))
    assert_all_returned_arrays_finite(result)


# --- The result object ------------------------------------------------------------------
def test_result_channels_and_csv_round_trip(script_run, tmp_path):
    r = script_run
    assert np.array_equal(r["z"], r.states[:, 2])
    assert np.array_equal(r["psi"], r.states[:, 8])
    assert np.array_equal(r["U3"], r.inputs[:, 2])
    assert np.array_equal(r["theta_des"], r.setpoints[:, 2])
    assert np.array_equal(r.t, np.arange(10_001) * 1e-3)
    with pytest.raises(KeyError):
        r["nope"]

    path = tmp_path / "x.csv"
    r.to_csv(path, columns=SEED_CSV_COLUMNS)
    lines = path.read_text().splitlines()
    assert lines[0] == CSV_HEADER
    assert len(lines) == 1 + 10_001
    loaded = np.loadtxt(path, delimiter=",", skiprows=1)
    assert loaded.shape == (10_001, 25)
    assert np.array_equal(loaded[:, 0], r.t)
    assert np.array_equal(loaded[:, 1:13], r.states)
    assert np.array_equal(loaded[:, 13:17], r.inputs)
    assert np.array_equal(loaded[:, 17:21], r.motor_speeds)
    assert np.array_equal(loaded[:, 21:25], r.setpoints)

    # By default every channel is written: the seed's columns first, then the model's.
    r.to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:25] == CSV_HEADER.split(",")
    assert header[25:29] == ["qw", "qx", "qy", "qz"]
    extended = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(extended[:, :25], loaded)
    # The logged quaternion is that of the Euler angles (eqs. (9)-(12)).
    k = 5000
    phi, theta, psi = r.states[k, 6:9]
    half = np.array([phi, theta, psi]) / 2
    c, s = np.cos(half), np.sin(half)
    expected = [
        c[0] * c[1] * c[2] + s[0] * s[1] * s[2],
        s[0] * c[1] * c[2] - c[0] * s[1] * s[2],
        c[0] * s[1] * c[2] + s[0] * c[1] * s[2],
        c[0] * c[1] * s[2] - s[0] * s[1] * c[2],
    ]
    np.testing.assert_allclose(extended[k, 25:29], expected, atol=1e-15)


def test_motor_infeasibility_is_reported(script_run):
    r = script_run
    b, d, arm = 3.13e-5, 7.5e-7, 0.23
    M = np.array(
        [[b, b, b, b], [0, -arm * b, 0, arm * b], [arm * b, 0, -arm * b, 0], [-d, d, -d, d]]
    )
    w_sq = np.linalg.solve(M, r.inputs.T).T
    np.testing.assert_allclose(r.motor_speed_sq, w_sq, rtol=1e-10, atol=1e-9)
    negative = w_sq < 0.0
    assert negative.any()
    reported = {m.motor: m for m in r.motor_infeasibility}
    assert set(reported) == {i + 1 for i in range(4) if negative[:, i].any()}
    for motor, info in reported.items():
        rows = np.flatnonzero(negative[:, motor - 1])
        assert info.samples == rows.size
        assert info.first_time == pytest.approx(r.t[rows[0]], abs=1e-12)
        assert f"motor {motor}" in r.message
    # Signed speeds: negative requests show as -sqrt(|w^2|).
    i, k = next(iter(reported)) - 1, np.flatnonzero(negative.any(axis=1))[0]
    assert r.motor_speeds[k, i] == pytest.approx(-math.sqrt(-w_sq[k, i]), rel=1e-10)


# --- Validation -----------------------------------------------------------------------
TABLE1 = {
    "mass": 0.65,
    "arm_length": 0.23,
    "thrust_factor": 3.13e-5,
    "torque_factor": 7.5e-7,
    "Ix": 7.5e-3,
    "Iy": 7.5e-3,
    "Iz": 7.5e-3,
    "g": 9.81,
}


@pytest.mark.parametrize(
    ("field", "value"),
    [("mass", -0.65), ("Iz", float("nan")), ("arm_length", True), ("g", 0.0), ("Ix", math.inf)],
)
def test_vehicle_params_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        quadsim.VehicleParams(**{**TABLE1, field: value})


def test_vehicle_params_accepts_table1():
    assert quadsim.VehicleParams(**TABLE1).to_array()[layout.PAR_MASS] == 0.65


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"duration": 5e-4}, "duration"),
        ({"amplitudes": (1.0, 1.0, 1.0)}, "amplitudes"),
        ({"step_time": 11.0}, "step_time"),
        ({"step_time": -0.1}, "step_time"),
        ({"initial_state": (0.0,) * 11}, "initial_state"),
    ],
)
def test_step_scenario_rejects_bad_values_naming_the_key(kwargs, key):
    with pytest.raises(ValueError, match=key):
        StepScenario(**kwargs)


def test_unknown_preset_is_rejected():
    with pytest.raises(ValueError, match="nope"):
        quadsim.preset("nope")
    with pytest.raises(ValueError):
        quadsim.simulate("nope")


# --- Derivative on measurement ----------------------------------------------------------
def test_first_sample_has_no_derivative_term():
    # Start tilted and rotating, step at t = 0: a derivative taken from the
    # rates, or from an assumed zero previous sample, would show up in U.
    x0 = [0.0] * layout.N_STATE
    x0[layout.Z], x0[layout.PHI], x0[layout.THETA], x0[layout.PSI] = 0.05, 0.1, 0.2, 0.3
    x0[layout.P], x0[layout.Q], x0[layout.R] = 0.5, -0.4, 0.3
    x0[layout.VZ] = 0.7
    scenario = StepScenario(step_time=0.0, duration=0.01, initial_state=tuple(x0))
    r = quadsim.simulate("script", scenario)
    g = SCRIPT.gains
    m, grav = SCRIPT.vehicle.mass, SCRIPT.vehicle.g
    assert r.inputs[0, 1] == (1.0 - 0.1) * g.kp_phi
    assert r.inputs[0, 2] == (1.0 - 0.2) * g.kp_theta
    assert r.inputs[0, 3] == (1.0 - 0.3) * g.kp_psi
    tilt = math.cos(0.1) * math.cos(0.2)
    assert r.inputs[0, 0] == pytest.approx(m * (grav + g.kp_z * (1.0 - 0.05)) / tilt, rel=1e-14)
    # From the second sample on the derivative is the backward difference of
    # the measured angle, eq. (31).
    h = scenario.dt
    phi0, phi1 = r.states[0, layout.PHI], r.states[1, layout.PHI]
    expected_u2 = g.kp_phi * (1.0 - phi1) - g.kd_phi * (phi1 - phi0) / h
    assert r.inputs[1, 1] == pytest.approx(expected_u2, rel=1e-12)
    assert abs(g.kd_phi * (phi1 - phi0) / h) > 0.05  # the derivative term is not negligible


def test_no_derivative_kick_at_the_step(script_run):
    r = script_run
    k = StepScenario.seed().step_index
    assert r.t[k] == pytest.approx(0.999, abs=1e-12)
    g = SCRIPT.gains
    # Before the step everything rests at zero; at the step only Kp * 1 acts.
    assert np.all(r.inputs[:k, 1:] == 0.0)
    assert r.inputs[k, 1] == g.kp_phi * 1.0
    assert r.inputs[k, 2] == g.kp_theta * 1.0
    assert r.inputs[k, 3] == g.kp_psi * 1.0
    m, grav = SCRIPT.vehicle.mass, SCRIPT.vehicle.g
    assert r.inputs[k, 0] == pytest.approx(m * (grav + g.kp_z * 1.0), rel=1e-14)
