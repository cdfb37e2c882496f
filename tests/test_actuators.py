"""Rotors as actuators: frames, allocation priorities, speed limits, lag, gyroscopic torque."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

import quadsim
from quadsim import StepScenario
from quadsim.engine.integrators import rk4_step
from quadsim.engine.plant import PlantContext, finish_step, plant_derivative
from quadsim.physics.actuators import allocate
from quadsim.physics.mixer import frame_mixer, mixer_inverse, rotor_positions
from quadsim.sim.flight_arrays import hover_rotor_speed
from quadsim.sim.options import Actuator, ModelOptions, OpenLoop

SCRIPT = quadsim.preset("script")
B, D, ARM = 3.13e-5, 7.5e-7, 0.23


def rows(matrix):
    return tuple(tuple(float(v) for v in row) for row in matrix)


def test_x_frame_mixer_from_rotor_geometry():
    """Torques r x F of rotors on the diagonals, derived here from the positions."""
    mixer = frame_mixer("x", B, D, ARM)
    half = ARM / math.sqrt(2.0)
    positions = rotor_positions("x", ARM)
    np.testing.assert_allclose(np.abs(positions), half, rtol=1e-15)
    np.testing.assert_allclose(np.hypot(*positions.T), ARM, rtol=1e-15)
    for i, (x, y) in enumerate(positions):
        torque = np.cross([x, y, 0.0], [0.0, 0.0, B])
        np.testing.assert_allclose(mixer[1:3, i], torque[:2], rtol=1e-15, atol=1e-20)
    np.testing.assert_array_equal(mixer[0], [B] * 4)
    np.testing.assert_array_equal(mixer[3], [-D, D, -D, D])
    # Diagonal rotors spin the same way in an "x" frame, so each diagonal shares its yaw sign.
    assert positions[0] @ positions[2] < 0 and mixer[3, 0] == mixer[3, 2]


def test_allocation_meets_feasible_requests_exactly():
    mixer = frame_mixer("+", B, D, ARM)
    inverse = mixer_inverse(mixer)
    u = (6.5, 0.05, -0.03, 0.01)
    w_sq, saturated = allocate(rows(mixer), rows(inverse), u, 0.0, 1000.0)
    assert not saturated
    np.testing.assert_allclose(mixer @ np.array(w_sq), u, rtol=1e-12, atol=1e-14)


def test_allocation_gives_up_yaw_then_roll_and_pitch_but_keeps_thrust():
    mixer = frame_mixer("+", B, D, ARM)
    inverse = mixer_inverse(mixer)
    low, high = 100.0, 400.0
    hover = 0.65 * 9.81
    # A yaw request far beyond what the rotors can do, with a feasible roll/pitch request.
    w_sq, saturated = allocate(rows(mixer), rows(inverse), (hover, 0.05, 0.04, 5.0), low, high)
    achieved = mixer @ np.array(w_sq)
    assert saturated
    assert achieved[0] == pytest.approx(hover, rel=1e-12)
    np.testing.assert_allclose(achieved[1:3], (0.05, 0.04), rtol=1e-10)
    assert 0.0 < achieved[3] < 5.0
    assert np.all(np.array(w_sq) >= low**2 - 1e-6) and np.all(np.array(w_sq) <= high**2 + 1e-6)
    # Roll and pitch beyond reach: scaled together (direction kept), yaw dropped entirely.
    w_sq, saturated = allocate(rows(mixer), rows(inverse), (hover, 3.0, 2.0, 0.1), low, high)
    achieved = mixer @ np.array(w_sq)
    assert saturated
    assert achieved[0] == pytest.approx(hover, rel=1e-12)
    assert achieved[1] / achieved[2] == pytest.approx(1.5, rel=1e-10)
    assert achieved[1] < 3.0
    # Yaw gets what is left, no more than asked, and the allocation is at a rotor limit.
    assert 0.0 <= achieved[3] <= 0.1
    at_limit = np.isclose(w_sq, low**2, rtol=1e-9) | np.isclose(w_sq, high**2, rtol=1e-9)
    assert at_limit.any()
    # Thrust beyond reach is clipped to what all rotors at full speed give.
    w_sq, saturated = allocate(rows(mixer), rows(inverse), (100.0, 0.0, 0.0, 0.0), low, high)
    assert saturated
    np.testing.assert_allclose(w_sq, high**2, rtol=1e-12)


def test_motor_maximum_below_hover_speed_is_refused():
    hover = hover_rotor_speed(SCRIPT, "+")
    assert hover == pytest.approx(math.sqrt(0.65 * 9.81 / (4 * B)), rel=1e-12)
    options = ModelOptions(actuator=Actuator(model="rotors", max_speed=0.9 * hover))
    with pytest.raises(ValueError, match=r"actuator\.max_speed .* below the hover speed"):
        quadsim.simulate(SCRIPT, StepScenario.seed(), options)


def test_saturated_motor_follows_its_lag_and_its_limit():
    tau, w_max = 0.05, 600.0
    table = ((0.0, 300.0, 300.0, 300.0, 300.0), (0.5, 900.0, 900.0, 900.0, 900.0))
    options = ModelOptions(
        integrator="rk4", controller="none",
        open_loop=OpenLoop(kind="rotor_speeds", table=table),
        actuator=Actuator(model="rotors", max_speed=w_max, time_constant=tau),
    )  # fmt: skip
    result = quadsim.simulate(SCRIPT, StepScenario(duration=1.0, step_time=0.0), options)
    assert result.success
    w = result.motor_speeds[:, 0]
    t = result.t
    before = t < 0.5
    np.testing.assert_allclose(w[before], 300.0, rtol=1e-12)
    # The command 900 rad/s is cut to the limit, which the rotor approaches with time constant tau.
    after = t >= 0.5
    expected = w_max + (300.0 - w_max) * np.exp(-(t[after] - 0.5) / tau)
    np.testing.assert_allclose(w[after], expected, rtol=1e-9)
    assert w.max() <= w_max
    saturation = result.saturation
    assert saturation.intervals == 1
    assert saturation.first_time == pytest.approx(0.5)
    assert saturation.duration == pytest.approx(0.5 + 0.001, abs=1e-9)
    assert "saturated" in result.message
    # The thrust the rotors produce is b sum w^2 of their actual speeds.
    np.testing.assert_allclose(result["U1_applied"], 4 * B * w**2, rtol=1e-12)


@pytest.mark.parametrize("frame", ["+", "x"])
def test_yaw_step_is_the_same_through_either_frame(frame):
    """With rotors that can meet the request, the frame changes rotor speeds, not the flight."""
    scenario = StepScenario.single_channel("yaw", amplitude=0.2, step_time=0.1, duration=3.0)
    ideal = quadsim.simulate(SCRIPT, scenario)
    rotors = quadsim.simulate(
        SCRIPT, scenario, ModelOptions(frame=frame, actuator=Actuator(model="rotors"))
    )
    assert rotors.success and not rotors.saturated.any()
    np.testing.assert_allclose(rotors.states, ideal.states, atol=1e-9)
    assert rotors["psi"][-1] == pytest.approx(0.2, abs=2e-3)
    # Hover before the step: all rotors at the hover speed, whatever the frame.
    np.testing.assert_allclose(
        rotors.motor_speeds[:50], hover_rotor_speed(SCRIPT, frame), rtol=1e-12
    )
    # A positive yaw torque speeds up rotors 2 and 4 and slows 1 and 3 (eq. (6)).
    k = np.argmax(rotors.t >= 0.1)
    w = rotors.motor_speeds[k + 1]
    assert w[1] > w[0] and w[3] > w[2]


@njit
def _spin(x, context, h, steps):
    for _ in range(steps):
        x = rk4_step(plant_derivative, x, 0.0, h, context)
        x, _ = finish_step(x, context.phys)
    return x


def test_gyroscopic_torque_conserves_total_angular_momentum():
    """Torque-free body carrying spinning rotors: R (I w + h e_z) is constant, R I w is not."""
    mixer = frame_mixer("+", B, D, ARM)
    par = tuple(float(v) for v in SCRIPT.vehicle.to_array())
    phys = tuple(float(v) for v in ModelOptions(gyroscopic=True).physics_array())
    options = np.zeros(quadsim._jit.layout.N_OPTION, dtype=np.int64)
    options[quadsim._jit.layout.OPT_GYROSCOPIC] = 1
    rotor_speeds = (400.0, 200.0, 400.0, 200.0)  # unequal: net rotor momentum about z
    context = PlantContext(
        command=(0.0,) * 8, wind=(0.0, 0.0, 0.0), par=par, phys=phys,
        options=tuple(int(v) for v in options), mixer=rows(mixer), general=(0,),
    )  # fmt: skip
    q0 = (1.0, 0.0, 0.0, 0.0)
    x = (0.0,) * 6 + q0 + (0.5, -0.3, 0.2) + rotor_speeds
    inertia = np.diag([par[4], par[5], par[6]])
    j_r = phys[quadsim._jit.layout.PHYS_ROTOR_INERTIA]
    h = -j_r * np.dot(mixer[3] / D, rotor_speeds)

    def inertial_momentum(state, rotor_term):
        qw, qx, qy, qz = state[6:10]
        rotation = np.array([
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)],
        ])  # fmt: skip
        return rotation @ (inertia @ np.array(state[10:13]) + [0.0, 0.0, rotor_term])

    start = inertial_momentum(x, h)
    end_state = _spin(x, context, 1e-3, 5000)
    assert abs(h) > 0.1 * np.linalg.norm(inertia @ np.array(x[10:13]))
    np.testing.assert_allclose(
        inertial_momentum(end_state, h), start, rtol=0, atol=1e-9 * np.linalg.norm(start)
    )
    drift = np.linalg.norm(inertial_momentum(end_state, 0.0) - inertial_momentum(x, 0.0))
    assert drift > 1e-4
