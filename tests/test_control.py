"""Controllers beyond the seed: PID with anti-windup, cascaded position control, SE(3)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import quadsim
from quadsim import StepScenario
from quadsim.analysis.tracking import tracking_errors
from quadsim.control.controllers import pid_channel
from quadsim.control.trajectories import FigureEight, Hover, MinimumSnap, Waypoints
from quadsim.physics.wind import Wind
from quadsim.sim.options import (
    Actuator,
    Aerodynamics,
    CascadeController,
    ModelOptions,
    PIDChannel,
    PIDController,
)

G, NOMINAL_MASS = 9.81, 0.65
HEAVY = 1.2 * NOMINAL_MASS
KP_Z = 1.8


def heavier(preset_name: str):
    chosen = quadsim.preset(preset_name)
    return dataclasses.replace(chosen, vehicle=dataclasses.replace(chosen.vehicle, mass=HEAVY))


ALTITUDE_STEP = StepScenario.single_channel("altitude", duration=30.0)


@pytest.mark.parametrize(
    ("preset_name", "expected_error"),
    [
        # Script law: m_c (g + Kp e) = m g at rest, so e = (m / m_c - 1) g / Kp.
        ("script", (HEAVY / NOMINAL_MASS - 1.0) * G / KP_Z),
        # Eq. (25): Kp e + m_c g = m g, so e = (m - m_c) g / Kp.
        ("report", (HEAVY - NOMINAL_MASS) * G / KP_Z),
    ],
)
def test_seed_pd_settles_short_by_the_derived_error_when_the_mass_is_wrong(
    preset_name, expected_error
):
    result = quadsim.simulate(
        heavier(preset_name), ALTITUDE_STEP, ModelOptions(controller_mass=NOMINAL_MASS)
    )
    assert 1.0 - result["z"][-1] == pytest.approx(expected_error, rel=1e-6)
    # With the mass known the same loop has no error: the mismatch is the cause.
    known = quadsim.simulate(heavier(preset_name), ALTITUDE_STEP)
    assert abs(1.0 - known["z"][-1]) < 1e-3


def test_pid_integral_replaces_m_g_and_removes_the_error():
    result = quadsim.simulate(
        heavier("report"),
        ALTITUDE_STEP,
        ModelOptions(controller="pid", controller_mass=NOMINAL_MASS),
    )
    after_20s = result.t >= 20.999
    assert np.abs(result["z"][after_20s] - 1.0).max() < 1e-4
    # The integral ends at the true weight: hover thrust m g.
    assert result["U1"][-1] == pytest.approx(HEAVY * G, rel=1e-4)


def climb(anti_windup: str):
    """A 5 m climb with the rotors limited to 260 rad/s: the thrust saturates."""
    limit = 4 * 3.13e-5 * 260.0**2
    gains = PIDController().altitude
    pid = PIDController(
        altitude=dataclasses.replace(
            gains, output_min=0.0, output_max=limit, anti_windup=anti_windup
        )
    )
    options = ModelOptions(
        controller="pid", pid=pid, actuator=Actuator(model="rotors", max_speed=260.0)
    )
    scenario = StepScenario(amplitudes=(5.0, 0.0, 0.0, 0.0), step_time=0.5, duration=30.0)
    result = quadsim.simulate("report", scenario, options)
    return result, quadsim.step_metrics(result.t, result["z"], step_time=0.5, final=5.0)


def test_anti_windup_keeps_the_overshoot_down_when_the_motors_saturate():
    plain, plain_metrics = climb("none")
    assert plain.saturation.samples > 0
    # Measured: 41 % without anti-windup, 13 % with clamping, 10 % with back-calculation.
    assert plain_metrics.overshoot > 35.0
    for scheme in ("clamping", "back-calculation"):
        result, metrics = climb(scheme)
        assert result.saturation.samples > 0
        assert metrics.overshoot < 20.0, scheme
        assert result["U1"].max() <= 4 * 3.13e-5 * 260.0**2 + 1e-9


def test_pid_channel_filter_limits_and_anti_windup_by_hand():
    ctrl = np.zeros(quadsim._jit.layout.N_CTRL)
    block = quadsim._jit.layout.CTRL_BLOCK
    ctrl[block : block + quadsim.control.config.PID_CHANNEL.size] = PIDChannel(
        kp=2.0, ki=1.0, kd=0.5, derivative_filter=0.1, output_min=-1.0, output_max=1.0,
        anti_windup="clamping",
    ).block()  # fmt: skip
    ctrl = tuple(float(v) for v in ctrl)
    h, integral, filtered = 0.01, 0.0, 0.0
    # The filtered rate approaches a constant rate as 1 - (T / (T + h))^n.
    for n in range(1, 51):
        u, integral, filtered = pid_channel(0.0, 2.0, integral, filtered, ctrl, block, h)
        assert filtered == pytest.approx(2.0 * (1 - (0.1 / 0.11) ** n), rel=1e-12)
        # No error, no integral: u = -kd times the filtered rate (it opposes the motion).
        assert integral == 0.0 and u == pytest.approx(-0.5 * filtered, rel=1e-12)
    # A large error saturates the output; clamping stops the integral from growing.
    integral = 0.5
    u, integral_after, _ = pid_channel(10.0, 0.0, integral, 0.0, ctrl, block, h)
    assert u == 1.0 and integral_after == integral
    # ... but an error that pulls the output back in is integrated.
    u, integral_after, _ = pid_channel(-0.1, 0.0, 2.0, 0.0, ctrl, block, h)
    assert u == pytest.approx(1.0) and integral_after == pytest.approx(2.0 - 0.1 * h)


HOVER_1M = StepScenario(duration=10.0, step_time=0.0, initial_state=(0.0, 0.0, 1.0) + (0.0,) * 9)


def test_cascade_settles_a_one_metre_step_in_x():
    step = Waypoints(times=(0.0, 1.0), points=((0.0, 0.0, 1.0), (1.0, 0.0, 1.0)))
    result = quadsim.simulate(
        "script", HOVER_1M, ModelOptions(controller="cascade", trajectory=step)
    )
    metrics = quadsim.step_metrics(result.t, result["x"], step_time=1.0, final=1.0)
    assert metrics.settling_time < 6.0
    assert metrics.overshoot < 10.0
    assert np.abs(result["z"] - 1.0).max() < 0.02
    # The tilt limit holds (30 deg by default): a 10 m step asks for more.
    far = Waypoints(times=(0.0, 1.0), points=((0.0, 0.0, 1.0), (10.0, 0.0, 1.0)))
    wide = quadsim.simulate("script", HOVER_1M, ModelOptions(controller="cascade", trajectory=far))
    tilt = np.degrees(np.arccos(np.cos(wide["phi"]) * np.cos(wide["theta"])))
    assert 20.0 < tilt.max() < 31.0


def test_cascade_holds_position_in_a_steady_wind():
    options = ModelOptions(
        controller="cascade",
        trajectory=Hover(position=(0.0, 0.0, 1.0)),
        aerodynamics=Aerodynamics(linear_drag=(0.1, 0.1, 0.1), quadratic_drag=(0.02,) * 3),
        wind=Wind(constant=(2.0, 0.0, 0.0)),
    )
    scenario = dataclasses.replace(HOVER_1M, duration=20.0)
    result = quadsim.simulate("script", scenario, options)
    last = result.t >= 15.0
    error = np.linalg.norm(result.states[last, :3] - (0.0, 0.0, 1.0), axis=1)
    assert error.max() < 0.01
    # It holds by leaning into the wind: the drag is balanced by a steady pitch.
    assert result["theta"][-1] < -0.01
    # Without the velocity integral the wind pushes it off the spot.
    loose = dataclasses.replace(options, cascade=CascadeController(ki_xy=0.0, ki_z=0.0))
    drift = quadsim.simulate("script", scenario, loose)
    assert drift["x"][-1] > 0.05


TRACKED = StepScenario(duration=20.0, step_time=0.0, initial_state=(0.0, 0.0, 1.0) + (0.0,) * 9)
GEOMETRIC = dict(controller="geometric", attitude="quaternion", integrator="rk4")


def test_geometric_controller_tracks_a_figure_eight():
    eight = FigureEight(size=2.0, period=8.0, center=(0.0, 0.0, 1.0), ramp_time=2.0)
    result = quadsim.simulate("script", TRACKED, ModelOptions(trajectory=eight, **GEOMETRIC))
    metrics = tracking_errors(result.t, result.states[:, :3], eight.reference_table(result.t))
    assert metrics.rms < 0.1
    assert metrics.max < 0.2
    # It really flew the eight: the path spans the figure's 2 m by 1 m.
    assert np.ptp(result["x"]) > 3.5 and np.ptp(result["y"]) > 1.5


def test_geometric_controller_recovers_from_upside_down():
    scenario = StepScenario(
        duration=6.0, step_time=0.0, initial_state=(0.0, 0.0, 1.0) + (0.0,) * 9,
        initial_quaternion=(0.0, 1.0, 0.0, 0.0),
    )  # fmt: skip
    result = quadsim.simulate("script", scenario, ModelOptions(trajectory=Hover(), **GEOMETRIC))
    assert result.success
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (result["qx"] ** 2 + result["qy"] ** 2), -1, 1)))
    assert tilt[0] == pytest.approx(180.0)
    assert tilt[-1] < 1.0
    np.testing.assert_allclose(result.states[-1, :3], (0.0, 0.0, 1.0), atol=0.01)


def test_geometric_controller_follows_minimum_snap_through_waypoints():
    points = ((0.0, 0.0, 1.0), (1.0, 0.5, 1.5), (2.0, 0.0, 1.0), (1.0, -1.0, 1.2))
    path = MinimumSnap(times=(0.0, 2.0, 4.0, 6.0), points=points)
    scenario = dataclasses.replace(TRACKED, duration=8.0)
    result = quadsim.simulate("script", scenario, ModelOptions(trajectory=path, **GEOMETRIC))
    metrics = tracking_errors(result.t, result.states[:, :3], path.reference_table(result.t))
    assert metrics.max < 0.1
    for time, point in zip((2.0, 4.0, 6.0), points[1:], strict=True):
        k = round(time / scenario.dt)
        assert np.linalg.norm(result.states[k, :3] - point) < 0.1


def test_tracking_controllers_need_a_trajectory():
    with pytest.raises(ValueError, match="needs a trajectory"):
        ModelOptions(controller="cascade")
    with pytest.raises(ValueError, match=r"pid\.output_min"):
        PIDChannel(kp=1.0, output_min=2.0, output_max=1.0)
    assert math.isinf(PIDChannel(kp=1.0).output_max)
