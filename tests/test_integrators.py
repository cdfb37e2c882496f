"""Integrators against an adaptive reference, analytic solutions and conservation laws."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import quadsim
from quadsim import StepScenario, VehicleParams
from quadsim.sim.options import ModelOptions, OpenLoop

SCRIPT = quadsim.preset("script")
#: A smooth closed-loop manoeuvre: all four loops stepped, 50 Hz control.
CONTROL_RATE = 50.0
MANOEUVRE = dict(amplitudes=(1.0, 0.3, -0.2, 0.5), step_time=0.1, duration=2.0)
STEPS = (0.01, 0.005, 0.0025, 0.00125)


@pytest.fixture(scope="module")
def reference():
    options = ModelOptions(integrator="reference", control_rate=CONTROL_RATE)
    result = quadsim.simulate(SCRIPT, StepScenario(**MANOEUVRE, dt=0.01), options)
    assert result.success
    return result


def observed_order(integrator: str, reference) -> float:
    errors = []
    for dt in STEPS:
        options = ModelOptions(integrator=integrator, control_rate=CONTROL_RATE)
        result = quadsim.simulate(SCRIPT, StepScenario(**MANOEUVRE, dt=dt), options)
        # Compare at the control samples, which every step size shares (0.02 s apart).
        stride = round(1.0 / (CONTROL_RATE * dt))
        errors.append(np.abs(result.states[::stride] - reference.states[::2]).max())
    slope, _ = np.polyfit(np.log(STEPS), np.log(errors), 1)
    return slope


@pytest.mark.parametrize(("integrator", "order"), [("euler", 1), ("semi-implicit", 1), ("rk4", 4)])
def test_order_of_convergence_against_dop853(reference, integrator, order):
    assert observed_order(integrator, reference) == pytest.approx(order, abs=0.3)


def test_reference_refuses_stochastic_options():
    from quadsim.physics.wind import DrydenTurbulence, Wind

    with pytest.raises(ValueError, match="deterministic"):
        ModelOptions(
            integrator="reference",
            aerodynamics=quadsim.sim.options.Aerodynamics(linear_drag=(0.1, 0.1, 0.1)),
            wind=Wind(turbulence=DrydenTurbulence((1.0, 1.0, 1.0), (50.0, 50.0, 50.0), 10.0)),
        )
    with pytest.raises(ValueError, match="deterministic"):
        ModelOptions(
            integrator="reference", sensors=quadsim.sim.options.Sensors(seed=1, bias=(0.1,) * 12)
        )


def free_fall(integrator: str, dt: float = 0.01, duration: float = 2.0):
    options = ModelOptions(
        integrator=integrator,
        controller="none",
        open_loop=OpenLoop.constant("inputs", (0, 0, 0, 0)),
    )
    return quadsim.simulate(SCRIPT, StepScenario(duration=duration, dt=dt), options)


def test_free_fall_is_exact_for_each_integrator():
    g, h = 9.81, 0.01
    k = np.arange(201)
    expected = {
        # Explicit Euler: z_k = -g h^2 k (k - 1) / 2 (position lags velocity by a step).
        "euler": -g * h * h * k * (k - 1) / 2,
        # Semi-implicit Euler: velocity first, so z_k = -g h^2 k (k + 1) / 2.
        "semi-implicit": -g * h * h * k * (k + 1) / 2,
        # RK4 integrates the quadratic exactly: z = -g t^2 / 2.
        "rk4": -g * (k * h) ** 2 / 2,
    }
    for integrator, z in expected.items():
        result = free_fall(integrator)
        np.testing.assert_allclose(result["z"], z, rtol=1e-12, atol=1e-12, err_msg=integrator)
        # ... and every method is within its known error g h t / 2 of the analytic fall.
        analytic = -g * result.t**2 / 2
        assert np.all(np.abs(result["z"] - analytic) <= g * h * result.t / 2 + 1e-12)


def test_torque_free_asymmetric_body_conserves_energy_and_momentum():
    """Near the intermediate axis the body tumbles; RK4 at 1 kHz keeps both invariants."""
    body = VehicleParams(
        mass=1.0, arm_length=0.2, thrust_factor=1e-5, torque_factor=1e-7,
        Ix=0.01, Iy=0.02, Iz=0.03, g=9.81,
    )  # fmt: skip
    chosen = dataclasses.replace(SCRIPT, vehicle=body)
    rates = (0.01, 2.0, 0.01)
    scenario = StepScenario(
        duration=10.0, dt=0.001, amplitudes=(0.0,) * 4, step_time=0.0,
        initial_state=(0.0,) * 9 + rates,
    )  # fmt: skip
    options = ModelOptions(
        attitude="quaternion", integrator="rk4", controller="none",
        open_loop=OpenLoop.constant("inputs", (0.0, 0.0, 0.0, 0.0)),
    )  # fmt: skip
    result = quadsim.simulate(chosen, scenario, options)
    assert result.success
    omega = result.states[:, 9:12]
    inertia = np.array([body.Ix, body.Iy, body.Iz])
    energy = 0.5 * (inertia * omega**2).sum(axis=1)
    momentum = np.linalg.norm(inertia * omega, axis=1)
    assert np.abs(energy / energy[0] - 1).max() < 1e-8
    assert np.abs(momentum / momentum[0] - 1).max() < 1e-8
    # The intermediate axis is unstable: the body really does tumble (q changes sign).
    assert omega[:, 1].min() < -1.0
    assert np.abs(np.linalg.norm(result.quaternion, axis=1) - 1).max() < 1e-12


def test_euler_and_quaternion_bodies_agree_away_from_gimbal_lock():
    runs = {
        attitude: quadsim.simulate(
            SCRIPT, StepScenario.seed(), ModelOptions(attitude=attitude, integrator="rk4")
        )
        for attitude in ("euler", "quaternion")
    }
    assert all(r.success for r in runs.values())
    assert np.abs(runs["euler"].states).max() > 0.5  # a real manoeuvre (1 rad steps)
    np.testing.assert_allclose(runs["euler"].states, runs["quaternion"].states, atol=1e-8, rtol=0)


def pitch_loop(attitude: str):
    """Hover thrust, no torque, pitch rate 3 rad/s: a pure rotation about body y."""
    scenario = StepScenario(
        duration=1.0, dt=0.001, amplitudes=(0.0,) * 4, step_time=0.0,
        initial_state=(0.0,) * 10 + (3.0, 0.0),
    )  # fmt: skip
    hover = SCRIPT.vehicle.mass * SCRIPT.vehicle.g
    options = ModelOptions(
        attitude=attitude, integrator="rk4", controller="none",
        open_loop=OpenLoop.constant("inputs", (hover, 0.0, 0.0, 0.0)),
    )  # fmt: skip
    return quadsim.simulate(SCRIPT, scenario, options)


def test_quaternion_body_loops_through_90_degrees():
    result = pitch_loop("quaternion")
    assert result.success
    angle = 3.0 * result.t  # > pi / 2 after 0.52 s
    expected = np.column_stack(
        [np.cos(angle / 2), np.zeros_like(angle), np.sin(angle / 2), np.zeros_like(angle)]
    )
    np.testing.assert_allclose(result.quaternion, expected, atol=1e-9)


def test_euler_body_refuses_the_loop_clearly():
    result = pitch_loop("euler")
    assert result.status == "gimbal_lock"
    crossing = math.radians(89.0) / 3.0  # the default limit of 89 deg, reached at 3 rad/s
    assert result.t[-1] == pytest.approx(crossing, abs=2e-3)
    assert "gimbal lock" in result.message and "quaternion" in result.message
    assert f"t = {result.t[-1] + 0.001:.6g} s" in result.message
    assert np.all(np.isfinite(result.log))
