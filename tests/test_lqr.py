"""The LQR about hover: its gain against python-control, hover, the seed's step, a position
step, batches bit for bit, and the scenario file's checks of its weights."""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest

from quadsim._jit import layout
from quadsim.analysis.linearisation import linearize
from quadsim.analysis.metrics import step_metrics
from quadsim.control.lqr import CHANNEL_STATES, DEFAULT_Q, DEFAULT_R, LQRController
from quadsim.io.scenario_file import ScenarioFileError, run_spec_from_dict
from quadsim.physics.params import preset
from quadsim.sim.batch import fly_batch
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sim.scenario import CHANNELS
from scenario_helpers import run_of, scenario_data

#: Weights that also regulate the position (those of scenarios/lqr_position.toml).
POSITION_Q = (4.0, 4.0, 100.0, 1.0, 1.0, 4.0, 100.0, 100.0, 100.0, 1.0, 1.0, 1.0)


def packed_gain(run) -> np.ndarray:
    """The gain K (4, 12) as the compiled loop receives it."""
    arrays = flight_arrays(run.preset, run.scenario, run.options)
    block = arrays.ctrl[layout.CTRL_BLOCK : layout.CTRL_BLOCK + layout.N_INPUT * layout.N_STATE]
    return block.reshape(layout.N_INPUT, layout.N_STATE)


# --- The gain --------------------------------------------------------------------------
def test_gain_equals_python_control_lqr_on_the_seed_channels():
    """Default weights leave x, y, vx, vy out: K is control.lqr on the other eight states."""
    run = run_of(scenario_data("lqr_step"))
    lin = linearize("script")
    s = list(CHANNEL_STATES)
    expected, _, poles = control.lqr(
        lin.A[np.ix_(s, s)], lin.B[s, :], np.diag(np.array(DEFAULT_Q)[s]), np.diag(DEFAULT_R)
    )
    K = packed_gain(run)
    np.testing.assert_allclose(K[:, s], expected, rtol=1e-9, atol=1e-12)
    lateral = [layout.X, layout.Y, layout.VX, layout.VY]
    assert np.all(K[:, lateral] == 0.0)
    assert np.all(poles.real < 0.0)
    # Hand check of the decoupled altitude loop: with Q = diag(qz, qvz), R = r and
    # z'' = U1 / m, the 2 x 2 Riccati equation solved by hand gives kz = sqrt(qz / r) and
    # kvz = sqrt(qvz / r + 2 m kz).
    m, qz, qvz, r = 0.65, DEFAULT_Q[layout.Z], DEFAULT_Q[layout.VZ], DEFAULT_R[0]
    kz = math.sqrt(qz / r)
    assert K[0, layout.Z] == pytest.approx(kz, rel=1e-9)
    assert K[0, layout.VZ] == pytest.approx(math.sqrt(qvz / r + 2.0 * m * kz), rel=1e-9)


def test_gain_with_position_weights_equals_python_control_lqr_on_all_twelve_states():
    run = run_of(scenario_data("lqr_position"))
    lin = linearize("script")
    expected, _, _ = control.lqr(lin.A, lin.B, np.diag(POSITION_Q), np.diag(DEFAULT_R))
    np.testing.assert_allclose(packed_gain(run), expected, rtol=1e-9, atol=1e-12)


def test_gain_uses_the_mass_the_controller_assumes():
    run = run_of(scenario_data("lqr_step"), **{"controller.assumed_mass": 0.8})
    vehicle = dataclasses.replace(preset("script").vehicle, mass=0.8)
    chosen = dataclasses.replace(preset("script"), vehicle=vehicle)
    lin = linearize(chosen)
    s = list(CHANNEL_STATES)
    expected, _, _ = control.lqr(
        lin.A[np.ix_(s, s)], lin.B[s, :], np.diag(np.array(DEFAULT_Q)[s]), np.diag(DEFAULT_R)
    )
    np.testing.assert_allclose(packed_gain(run)[:, s], expected, rtol=1e-9, atol=1e-12)


# --- Flying ----------------------------------------------------------------------------
def test_holds_hover_for_ten_seconds():
    data = scenario_data("lqr_step")
    data["setpoints"] = {"z": 0.0, "phi": 0.0, "theta": 0.0, "psi": 0.0}
    result = run_of(data).simulate()
    assert result.status == "success"
    assert result.t[-1] == pytest.approx(10.0)
    assert np.max(np.abs(result.states)) < 1e-9
    # The thrust is the weight the controller assumes, m g, all along.
    np.testing.assert_allclose(result.inputs[:, 0], 0.65 * 9.81, rtol=1e-9)


def test_small_disturbance_follows_the_linear_closed_loop():
    """From a small offset the flight is the linear design's x' = (A - B K) x, computed by
    python-control: sampling at 1 ms and the nonlinearity cost well under 2 %."""
    offset = 0.01
    run = run_of(
        scenario_data("lqr_position"),
        **{"setpoints.z": 0.0, "initial.position": [offset, 0.0, -offset]},
    )
    result = run.simulate()
    lin = linearize("script")
    K = packed_gain(run)
    closed = control.ss(lin.A - lin.B @ K, np.zeros((12, 1)), np.eye(12), np.zeros((12, 1)))
    x0 = np.zeros(12)
    x0[layout.X], x0[layout.Z] = offset, -offset
    linear = control.initial_response(closed, T=result.t, X0=x0).outputs
    for index in (layout.X, layout.Z, layout.VX, layout.THETA):
        np.testing.assert_allclose(
            result.states[:, index], linear[index], atol=0.02 * np.max(np.abs(linear[index]))
        )


def test_settles_the_seeds_step():
    """The seed's combined step (z 1 m, phi, theta, psi 1 rad at t = 0.999 s) settles: the law's
    equilibrium is x = x_ref exactly (U1 = m g / (cos phi cos theta) holds the altitude)."""
    result = run_of(scenario_data("lqr_step")).simulate()
    assert result.status == "success"
    late = result.t >= 7.0
    for index, target in zip(layout.CHANNEL_STATE_INDEX, (1.0, 1.0, 1.0, 1.0), strict=True):
        assert np.max(np.abs(result.states[late, index] - target)) < 0.02 * target
    # The altitude is the linear design's: a 2 % settling time (python-control's
    # definition, quadsim.step_metrics) under a second; the coupled angles within 6 s.
    k0 = run_of(scenario_data("lqr_step")).scenario.step_index
    settling = {
        channel: step_metrics(
            result.t, result.states[:, index], step_time=result.t[k0], initial=0.0, final=1.0
        ).settling_time
        for channel, index in zip(CHANNELS, layout.CHANNEL_STATE_INDEX, strict=True)
    }
    assert settling["altitude"] < 1.0
    assert all(value < 6.0 for value in settling.values()), settling


def test_flies_a_position_step():
    result = run_of(scenario_data("lqr_position")).simulate()
    assert result.status == "success"
    late = result.t >= 6.0
    for index, target in ((layout.X, 0.0), (layout.Y, 0.0), (layout.Z, 1.0)):
        assert np.max(np.abs(result.states[late, index] - target)) < 0.02
    # It went the whole way from (1, -1, 0) m.
    assert result.states[0, layout.X] == 1.0 and result.states[0, layout.Y] == -1.0


def test_batched_flights_equal_single_flights_bit_for_bit():
    base = scenario_data("lqr_position")
    runs = [
        run_of(base, **{"vehicle.mass": 0.6, "simulation.duration": 2.0}),
        run_of(
            base,
            **{"vehicle.Ix": 8e-3, "initial.position": [0.5, 0.2, 0.3], "simulation.duration": 2.0},
        ),
        run_of(
            scenario_data("lqr_step"),
            **{"controller.assumed_mass": 0.7, "simulation.duration": 2.0},
        ),
    ]
    batch = fly_batch(runs, record_every=1)
    assert list(batch.status) == ["success"] * len(runs)
    for i, run in enumerate(runs):
        result = run.simulate()
        np.testing.assert_array_equal(batch.trajectories[i], result.states, err_msg=str(i))
        final = result.states[-1, layout.Z] - run.scenario.amplitudes[0]
        assert batch.metrics["altitude_final_error"][i] == final


# --- The scenario file's checks ---------------------------------------------------------
@pytest.mark.parametrize(
    ("lqr", "key", "reason"),
    [
        ({"q": [1.0] * 11}, "controller.lqr.q", "must have 12 entries"),
        ({"r": [1.0, 1.0, 1.0, 1.0, 1.0]}, "controller.lqr.r", "must have 4 entries"),
        ({"q": [0.0, 0.0, -1.0] + [1.0] * 9}, "controller.lqr.q[2]", "non-negative"),
        ({"q": [0.0, 0.0, math.nan] + [1.0] * 9}, "controller.lqr.q[2]", "finite"),
        ({"r": [1.0, 0.0, 1.0, 1.0]}, "controller.lqr.r[1]", "positive"),
        ({"r": [1.0, 1.0, math.inf, 1.0]}, "controller.lqr.r[2]", "finite"),
        ({"q": "large"}, "controller.lqr.q", "must be an array of 12 numbers"),
        ({"q": [0.0, 0.0, 1.0, 1.0] + [1.0] * 8}, "controller.lqr.q", "weight x and y"),
        ({"q": [0.0] * 6 + [1.0] * 6}, "controller.lqr", "no stabilising gain"),
        ({"Q": [1.0] * 12}, "controller.lqr.Q", "unknown key in [controller.lqr]; keys here: q, r"),
    ],
    ids=[
        "short-q",
        "long-r",
        "negative",
        "nan",
        "zero-r",
        "inf",
        "string",
        "velocity-only",
        "altitude-unweighted",
        "misspelt",
    ],
)
def test_bad_weights_are_one_line_scenario_file_errors(lqr, key, reason):
    data = scenario_data("lqr_step")
    data["controller"]["lqr"] = lqr
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict(data, source="bad.toml", name="bad")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"bad.toml: {key}: "), message
    assert reason in message


def test_lqr_table_with_another_controller_is_refused():
    data = scenario_data("seed")
    data["controller"]["lqr"] = {"q": list(DEFAULT_Q)}
    with pytest.raises(ScenarioFileError, match=r"controller\.lqr: only used with .*'lqr'"):
        run_spec_from_dict(data, source="bad.toml", name="bad")


def test_library_checks_the_weights_too():
    with pytest.raises(ValueError, match=r"lqr\.r\.U4 must be positive"):
        LQRController(r=(1.0, 1.0, 1.0, -1.0))
    with pytest.raises(ValueError, match=r"lqr\.q must have 12 entries"):
        LQRController(q=(1.0,) * 4)
