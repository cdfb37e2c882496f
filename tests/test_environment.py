"""Drag, wind, turbulence, sensors and control rate, each against physics or a known value."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadsim
from quadsim import StepScenario
from quadsim.physics.wind import DrydenTurbulence, Wind, WindGust, WindStep, dryden_series
from quadsim.sim.options import Aerodynamics, ModelOptions, OpenLoop, Sensors

SCRIPT = quadsim.preset("script")
MASS, G = 0.65, 9.81


def test_terminal_velocity_in_an_updraft():
    """Falling with no thrust in a 2 m/s updraft: m g = k1 v + k2 v^2 for the air-relative speed."""
    k1, k2, updraft = 0.2, 0.05, 2.0
    options = ModelOptions(
        integrator="rk4", controller="none",
        open_loop=OpenLoop.constant("inputs", (0.0, 0.0, 0.0, 0.0)),
        aerodynamics=Aerodynamics(linear_drag=(k1,) * 3, quadratic_drag=(k2,) * 3),
        wind=Wind(constant=(0.0, 0.0, updraft)),
    )  # fmt: skip
    result = quadsim.simulate(SCRIPT, StepScenario(duration=30.0, dt=0.01, step_time=0.0), options)
    relative_speed = (-k1 + math.sqrt(k1 * k1 + 4 * k2 * MASS * G)) / (2 * k2)
    assert result["vz"][-1] == pytest.approx(updraft - relative_speed, rel=1e-9)
    np.testing.assert_allclose(result.wind[-1], (0.0, 0.0, updraft))


def test_hovering_vehicle_drifts_with_a_steady_wind():
    """Level hover thrust and linear drag: v_x -> wind with time constant m / k."""
    k, wind_speed = 0.3, 5.0
    options = ModelOptions(
        integrator="rk4", controller="none",
        open_loop=OpenLoop.constant("inputs", (MASS * G, 0.0, 0.0, 0.0)),
        aerodynamics=Aerodynamics(linear_drag=(k, k, k)),
        wind=Wind(constant=(wind_speed, 0.0, 0.0)),
    )  # fmt: skip
    result = quadsim.simulate(SCRIPT, StepScenario(duration=5.0, dt=0.01, step_time=0.0), options)
    expected = wind_speed * (1.0 - np.exp(-k * result.t / MASS))
    np.testing.assert_allclose(result["vx"], expected, rtol=1e-8, atol=1e-10)


def test_wind_steps_and_gusts_are_logged_as_defined():
    wind = Wind(
        constant=(1.0, 0.0, 0.0),
        steps=(WindStep(time=1.0, velocity=(0.0, 2.0, 0.0)),),
        gusts=(WindGust(start=2.0, duration=1.0, amplitude=(0.0, 0.0, 3.0)),),
    )
    options = ModelOptions(aerodynamics=Aerodynamics(linear_drag=(0.1, 0.1, 0.1)), wind=wind)
    result = quadsim.simulate(SCRIPT, StepScenario(duration=4.0), options)
    t = result.t
    np.testing.assert_allclose(result["wind_x"], 1.0)
    np.testing.assert_allclose(result["wind_y"], np.where(t >= 1.0, 2.0, 0.0))
    gust = np.where((t >= 2.0) & (t <= 3.0), 1.5 * (1 - np.cos(2 * np.pi * (t - 2.0))), 0.0)
    np.testing.assert_allclose(result["wind_z"], gust, atol=1e-12)
    # The wind pushes the hovering vehicle off its spot: the PD loops hold no position.
    assert abs(result["x"][-1]) > 0.1


def turbulent_flight(seed: int):
    turbulence = DrydenTurbulence(sigma=(1.0, 0.8, 0.5), length_scale=(20.0, 20.0, 10.0),
                                  airspeed=10.0, seed=seed)  # fmt: skip
    options = ModelOptions(
        integrator="rk4",
        aerodynamics=Aerodynamics(linear_drag=(0.2, 0.2, 0.2)),
        wind=Wind(turbulence=turbulence),
    )
    return quadsim.simulate(SCRIPT, StepScenario(duration=3.0), options), turbulence


def test_turbulent_flights_repeat_bit_for_bit_with_the_same_seed():
    first, turbulence = turbulent_flight(seed=7)
    again, _ = turbulent_flight(seed=7)
    other, _ = turbulent_flight(seed=8)
    np.testing.assert_array_equal(first.log, again.log)
    assert not np.array_equal(first.log, other.log)
    # The wind the flight logs is the turbulence series of the same seed, sample for sample.
    np.testing.assert_array_equal(first.wind, dryden_series(turbulence, 0.001, first.t.size))
    assert first.wind.std(axis=0).min() > 0.1


def test_altitude_settles_at_setpoint_minus_sensor_bias():
    """The controller sees z + bias and drives that to the setpoint: the true z ends low by it."""
    bias = 0.1
    sensors = Sensors(bias=(0.0, 0.0, bias) + (0.0,) * 9)
    scenario = StepScenario.single_channel("altitude", step_time=0.5, duration=15.0)
    result = quadsim.simulate(SCRIPT, scenario, ModelOptions(sensors=sensors))
    assert result["z"][-1] == pytest.approx(1.0 - bias, abs=1e-4)
    assert result["z_des"][-1] == 1.0


def test_sensor_noise_is_seeded_and_leaves_the_logged_state_true():
    def noisy(seed):
        sensors = Sensors(
            noise=(0.0, 0.0, 0.01) + (0.0,) * 3 + (0.002,) * 3 + (0.0,) * 3, seed=seed
        )
        return quadsim.simulate(SCRIPT, StepScenario.seed(), ModelOptions(sensors=sensors))

    first, again, other = noisy(3), noisy(3), noisy(4)
    np.testing.assert_array_equal(first.log, again.log)
    assert not np.array_equal(first.log, other.log)
    clean = quadsim.simulate(SCRIPT, StepScenario.seed())
    # The noise reaches the vehicle only through the controller: before the step the
    # true state moves a little, not by the noise amplitude itself.
    wobble = np.abs(first["z"][:999] - clean["z"][:999]).max()
    assert 0.0 < wobble < 0.01


def test_control_rate_holds_the_inputs_between_control_samples():
    options = ModelOptions(control_rate=250.0)
    result = quadsim.simulate(SCRIPT, StepScenario.seed(), options)
    assert result.success
    inputs = result.inputs
    blocks = inputs[: 4 * (inputs.shape[0] // 4)].reshape(-1, 4, 4)
    np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1, :], 4, axis=1))
    assert not np.array_equal(inputs[::4][1:], inputs[::4][:-1])
    fast = quadsim.simulate(SCRIPT, StepScenario.seed())
    assert not np.array_equal(fast.states, result.states)
    # Still the seed's behaviour, a little slower: the altitude reaches its 98 % later
    # (2.534 s against 2.510 s when measured), the price of sampling 4 times less often.
    slow_t98 = quadsim.seed_metrics(result.t, result["z"]).t98
    fast_t98 = quadsim.seed_metrics(fast.t, fast["z"]).t98
    assert 0.0 < slow_t98 - fast_t98 < 0.05


def test_control_rate_must_divide_the_plant_rate():
    with pytest.raises(ValueError, match="control_rate 300 Hz must divide the plant rate"):
        quadsim.simulate(SCRIPT, StepScenario.seed(), ModelOptions(control_rate=300.0))


def test_wind_without_drag_is_refused():
    with pytest.raises(ValueError, match="wind acts on the vehicle only through drag"):
        quadsim.simulate(
            SCRIPT, StepScenario.seed(), ModelOptions(wind=Wind(constant=(1.0, 0.0, 0.0)))
        )


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: Sensors(noise=(0.0,) * 11), r"sensors\.noise must have 12 entries"),
        (lambda: Sensors(noise=(0.0, 0.0, -0.1) + (0.0,) * 9),
         r"sensors\.noise\.z must be non-negative"),
        (lambda: Sensors(bias=(math.nan,) + (0.0,) * 11), r"sensors\.bias\.x must not be NaN"),
        (lambda: Sensors(seed=-1), r"sensors\.seed must be non-negative"),
        (lambda: Sensors(seed=2**63), r"sensors\.seed must be below"),
        (lambda: Sensors(seed=1.0), r"sensors\.seed must be an integer"),
    ],
)  # fmt: skip
def test_sensor_values_out_of_their_declarations_are_refused_by_name(build, message):
    with pytest.raises(ValueError, match=message):
        build()
    # The declared bias takes any sign: a negative offset is a sensor's.
    assert Sensors(bias=(-0.2,) * 12).bias == (-0.2,) * 12
