"""The steppable core (quadsim.sim.stepper): period by period equals the whole flight bit for bit,
commands from Python do what their equations say, and bad input is refused."""

import math

import numpy as np
import pytest

from quadsim._jit import layout
from quadsim.sim.stepper import COMMAND_MODES, Stepper
from scenario_helpers import run_of, scenario_data


def stepped_states(stepper: Stepper) -> tuple[np.ndarray, np.ndarray]:
    """(times (m,), states (m, N, 12)) from the reset until every vehicle stopped."""
    times, states = [stepper.t.copy()], [stepper.reset()]
    while stepper.running.any():
        states.append(stepper.step())
        times.append(stepper.t.copy())
    return np.array(times), np.array(states)


#: One flight per controller, integrator and body, and the options beyond the seed's model.
CASES = {
    "seed PD, euler": (scenario_data("seed", 2.0), {}),
    "report preset, thrust law of eq. (25)": (scenario_data("report", 2.0), {}),
    "PID, semi-implicit": (scenario_data("pid_mass_error", 2.0),
                           {"simulation.integrator": "semi-implicit"}),
    "LQR, rk4": (scenario_data("lqr_step", 2.0), {"simulation.integrator": "rk4"}),
    "cascade, circle": (scenario_data("cascade_circle", 2.0), {}),
    "geometric, quaternion rk4": (scenario_data("geometric_figure_eight", 2.0), {}),
    "open loop table": (scenario_data("open_loop_table", 2.0), {}),
    "rotors, drag, wind, turbulence, sensors": (
        scenario_data("gusty_pid", 2.0),
        {"sensors.noise": {"z": 0.01, "phi": 0.002}, "sensors.seed": 7},
    ),
    "quaternion, motors, gyroscopic": (
        scenario_data("gyroscopic", 2.0), {"simulation.attitude": "quaternion"}
    ),
    "control at 250 Hz": (scenario_data("control_rate", 2.0), {}),
}  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_stepping_period_by_period_equals_the_whole_flight_bit_for_bit(case):
    data, changes = CASES[case]
    run = run_of(data, **changes)
    whole = run.simulate()
    assert whole.status == "success"
    stepper = Stepper([run])
    times, states = stepped_states(stepper)
    samples = stepper.samples
    # Every period's state is the whole flight's at that sample, to the bit.
    rows = np.arange(0, whole.t.size, samples)
    np.testing.assert_array_equal(states[: rows.size, 0], whole.states[rows])
    np.testing.assert_array_equal(times[: rows.size, 0], whole.t[rows])
    assert times[-1, 0] == whole.t[-1]
    assert list(stepper.status) == ["success"]


def test_vehicles_with_their_own_parameters_and_longer_periods_equal_their_own_flights():
    base = scenario_data("seed", 1.5)
    runs = [run_of(base, **{"vehicle.mass": m, "initial.position": [0.0, 0.0, z]})
            for m, z in ((0.5, 0.0), (0.65, 0.3), (0.8, -0.2))]  # fmt: skip
    stepper = Stepper(runs, period=0.01, threads=1)
    assert stepper.samples == 10
    _, states = stepped_states(stepper)
    for i, run in enumerate(runs):
        whole = run.simulate()
        np.testing.assert_array_equal(states[:, i], whole.states[::10][: states.shape[0]])


def test_a_vehicle_that_fails_stops_alone_where_the_whole_flight_stops():
    base = scenario_data("seed", 3.0)
    runs = [
        run_of(base),
        run_of(base, **{"setpoints.theta": 1.6, "controller.gains.kp_theta": 20.0}),
    ]
    failing = runs[1].simulate()
    assert failing.status == "gimbal_lock"
    stepper = Stepper(runs)
    stepped_states(stepper)
    assert list(stepper.status) == ["success", "gimbal_lock"]
    # It stops at the sample after its last valid one, as the whole flight does.
    assert stepper.t[1] == pytest.approx(failing.t[-1] + failing.t[1], abs=1e-12)
    assert stepper.t[0] == 3.0
    # Restarted, it flies again from sample 0 and stops where it stopped before.
    stopped_at = stepper.t[1]
    stepper.reset([1])
    assert list(stepper.status) == ["success", "success"] and stepper.t[1] == 0.0
    while stepper.running.any():
        stepper.step()
    assert stepper.status[1] == "gimbal_lock" and stepper.t[1] == stopped_at


def test_reset_restarts_only_the_vehicles_asked_for():
    runs = [run_of(scenario_data("seed", 1.0), **{"vehicle.mass": m}) for m in (0.6, 0.7)]
    stepper = Stepper(runs)
    start = stepper.state
    for _ in range(300):
        stepper.step()
    moved = stepper.state
    after = stepper.reset([1])
    np.testing.assert_array_equal(after[0], moved[0])
    np.testing.assert_array_equal(after[1], start[1])
    assert list(stepper.t) == [0.3, 0.0]


# --- Commands from Python ------------------------------------------------------------


def seed_run(duration: float = 1.0, **changes):
    return run_of(scenario_data("seed", duration), **changes)


def test_inputs_taken_from_the_whole_flight_fly_it_again_bit_for_bit():
    run = seed_run()
    whole = run.simulate()
    stepper = Stepper([run], commands="inputs")
    states = [stepper.state]
    for k in range(whole.t.size - 1):
        states.append(stepper.step(whole.inputs[k][None]))
    np.testing.assert_array_equal(np.array(states)[:, 0], whole.states)


def test_the_hover_rotor_speed_holds_the_vehicle_still():
    run = seed_run(2.0)
    vehicle = run.preset.vehicle
    # m g = 4 b w^2 for the "+" frame's four equal rotors (eq. (7)).
    hover = math.sqrt(vehicle.mass * vehicle.g / (4.0 * vehicle.thrust_factor))
    stepper = Stepper([run], commands="rotor_speeds")
    for _ in range(2000):
        state = stepper.step(np.full((1, 4), hover))
    assert np.max(np.abs(state)) < 1e-9


def test_a_body_rate_command_is_followed_as_a_first_order_lag():
    """With q = r = 0, p' = K_D,phi (p_d - p) / I_x: explicit Euler gives
    p_n = p_d (1 - (1 - h K_D,phi / I_x)^n) exactly."""
    run = seed_run()
    vehicle, gains = run.preset.vehicle, run.preset.gains
    p_d, h = 0.5, run.scenario.dt
    stepper = Stepper([run], commands="thrust_rates")
    command = np.array([[vehicle.mass * vehicle.g, p_d, 0.0, 0.0]])
    rates = np.array([stepper.step(command)[0, layout.P : layout.R + 1] for _ in range(200)])
    n = np.arange(1, 201)
    expected = p_d * (1.0 - (1.0 - h * gains.kd_phi / vehicle.Ix) ** n)
    np.testing.assert_allclose(rates[:, 0], expected, rtol=1e-12, atol=1e-15)
    assert np.all(rates[:, 1:] == 0.0)


def test_thrust_and_attitude_with_the_seed_altitude_law_computed_here_fly_the_seed_flight():
    """The seed's altitude PD (the script's law, eq. (25) scaled by m) evaluated in Python,
    its attitude PD in the core: the seed's flight to rounding."""
    run = seed_run(2.0)
    whole = run.simulate()
    vehicle, gains, scenario = run.preset.vehicle, run.preset.gains, run.scenario
    h, k0 = scenario.dt, scenario.step_index
    stepper = Stepper([run], commands="attitude_thrust")
    state = previous = stepper.state[0]
    states = [state]
    for k in range(whole.t.size - 1):
        setpoint = scenario.amplitudes if k >= k0 else (0.0, 0.0, 0.0, 0.0)
        dz = 0.0 if k == 0 else (state[layout.Z] - previous[layout.Z]) / h
        tilt = math.cos(state[layout.PHI]) * math.cos(state[layout.THETA])
        thrust = vehicle.mass * (vehicle.g + gains.kp_z * (setpoint[0] - state[layout.Z])
                                 - gains.kd_z * dz) / tilt  # fmt: skip
        previous = state
        state = stepper.step(np.array([[thrust, *setpoint[1:]]]))[0]
        states.append(state)
    np.testing.assert_allclose(np.array(states), whole.states, rtol=0, atol=1e-10)


# --- Bad input -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"commands": "torques"}, "commands must be one of"),
        ({"period": 0.0015}, "period must be a positive multiple of the control interval"),
        ({"period": -0.01}, "period must be a positive multiple"),
        ({"threads": 0}, "threads must be"),
    ],
)
def test_bad_arguments_are_refused(arguments, message):
    with pytest.raises(ValueError, match=message):
        Stepper([seed_run()], **arguments)


def test_flights_of_different_models_are_refused():
    with pytest.raises(ValueError, match="must share their model"):
        Stepper([seed_run(), seed_run(**{"simulation.integrator": "rk4"})])
    with pytest.raises(ValueError, match="at least one flight"):
        Stepper([])
    with pytest.raises(ValueError, match="reference"):
        Stepper([seed_run(**{"simulation.integrator": "reference"})])


def test_commands_of_the_wrong_shape_or_where_none_are_taken_are_refused():
    stepper = Stepper([seed_run()] * 2, commands="rotor_speeds")
    with pytest.raises(ValueError, match=r"expected shape \(2, 4\), got shape \(4,\)"):
        stepper.step(np.zeros(4))
    with pytest.raises(ValueError, match="got none"):
        stepper.step()
    with pytest.raises(ValueError, match="fly their own controller"):
        Stepper([seed_run()]).step(np.zeros((1, 4)))


def test_non_finite_commands_stop_the_vehicle_with_a_status_not_a_crash():
    stepper = Stepper([seed_run()] * 2, commands="inputs")
    stepper.step(np.array([[np.nan, 0.0, 0.0, 0.0], [6.0, 0.0, 0.0, 0.0]]))
    assert list(stepper.status) == ["nonfinite", "success"]
    assert list(stepper.running) == [False, True]


def test_every_command_mode_is_an_open_loop_kind_or_the_controller():
    assert COMMAND_MODES == ("controller", "inputs", "rotor_speeds", "thrust_rates",
                             "attitude_thrust")  # fmt: skip
