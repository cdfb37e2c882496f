"""Tests for quadsim.physics.dynamics and quadsim.engine.integrators against numpy and closed forms.

The reference matrices are built here from the seed report's elementary
rotations (eqs. (9)-(11)) and Euler's rotation equations (eq. (20)) with
numpy; analytic solutions are used for hover and free fall.
"""

import math

import numpy as np
import pytest

import quadsim
from quadsim._jit import layout
from quadsim.engine.integrators import explicit_euler_step
from quadsim.physics.dynamics import (
    body_angular_acceleration,
    body_rate_matrix,
    euler_body_derivative,
    euler_rate_matrix,
    rotation_earth_to_body,
    translational_acceleration,
)
from quadsim.sim.scenario import StepScenario

SCRIPT = quadsim.preset("script").vehicle
PAR = tuple(float(v) for v in SCRIPT.to_array())
MASS, G = SCRIPT.mass, SCRIPT.g
INERTIA = np.diag([SCRIPT.Ix, SCRIPT.Iy, SCRIPT.Iz])


# --- Elementary rotations of the seed report -----------------------------------
def R_yaw(psi):
    """Eq. (9): R_e^{e1}(psi)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def R_pitch(theta):
    """Eq. (10): R_{e1}^{e2}(theta)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def R_roll(phi):
    """Eq. (11): R_{e2}^b(phi)."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def R_earth_to_body(phi, theta, psi):
    """Eq. (12): R_e^b = R_{e2}^b(phi) R_{e1}^{e2}(theta) R_e^{e1}(psi)."""
    return R_roll(phi) @ R_pitch(theta) @ R_yaw(psi)


def random_angles(n, seed, theta_max=math.pi):
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-math.pi, math.pi, n)
    theta = rng.uniform(-theta_max, theta_max, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    return list(zip(phi.tolist(), theta.tolist(), psi.tolist(), strict=True))


def sincos(phi, theta, psi):
    return (
        math.sin(phi),
        math.cos(phi),
        math.sin(theta),
        math.cos(theta),
        math.sin(psi),
        math.cos(psi),
    )


# --- Rotation matrix, eqs. (12)-(13) -----------------------------------------------
def test_rotation_is_orthonormal_and_matches_eq12_product():
    for phi, theta, psi in random_angles(100, seed=1):
        R = np.array(rotation_earth_to_body(phi, theta, psi))
        assert R.shape == (3, 3)
        assert np.max(np.abs(R @ R.T - np.eye(3))) < 1e-12
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R, R_earth_to_body(phi, theta, psi), rtol=0, atol=1e-12)


# --- Angular kinematics, eqs. (17)-(19) ----------------------------------------------
def test_body_rate_and_euler_rate_matrices_are_inverses():
    for phi, theta, _ in random_angles(100, seed=2, theta_max=1.4):
        T = np.array(body_rate_matrix(phi, theta))
        W = np.array(
            euler_rate_matrix(math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta))
        )
        assert np.max(np.abs(T @ W - np.eye(3))) < 1e-12
        assert np.max(np.abs(W @ T - np.eye(3))) < 1e-12


def eq17_matrix(phi, theta, middle):
    """Matrix of eq. (17) (columns: phi', theta', psi') with ``middle`` as the theta' rotation."""
    e1, e2, e3 = np.eye(3)
    return np.column_stack((e1, middle @ e2, R_roll(phi) @ R_pitch(theta) @ e3))


def test_eq18_is_the_correct_expansion_of_eq17_and_printed_eq17_is_not():
    for phi, theta, _ in random_angles(50, seed=3, theta_max=1.4):
        T = np.array(body_rate_matrix(phi, theta))
        correct = eq17_matrix(phi, theta, R_roll(phi))
        np.testing.assert_allclose(T, correct, rtol=0, atol=1e-12)
        # Eq. (17) as printed uses R_e^{e1}(phi), the yaw-type matrix at phi.
        as_printed = eq17_matrix(phi, theta, R_yaw(phi))
        if abs(math.sin(phi)) > 1e-3:
            assert np.max(np.abs(as_printed - T)) > 1e-4
    # A concrete angle: printed (17) puts sin(phi) in row 1 of the theta' column.
    phi, theta = 0.5, 0.2
    printed = eq17_matrix(phi, theta, R_yaw(phi))
    assert printed[0, 1] == pytest.approx(math.sin(phi), rel=1e-15)
    assert np.array(body_rate_matrix(phi, theta))[0, 1] == 0.0


# --- Translational and rotational dynamics -------------------------------------------
def test_translational_acceleration_is_transpose_of_eq15():
    rng = np.random.default_rng(4)
    for phi, theta, psi in random_angles(100, seed=5):
        U1 = float(rng.uniform(0.0, 20.0))
        got = np.array(translational_acceleration(*sincos(phi, theta, psi), U1, 1.0 / MASS, G))
        R = R_earth_to_body(phi, theta, psi)
        expected = R.T @ np.array([0.0, 0.0, U1]) / MASS - np.array([0.0, 0.0, G])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        # Eq. (15) as printed (R_e^b, not its transpose) differs when tilted.
        printed = R @ np.array([0.0, 0.0, U1]) / MASS - np.array([0.0, 0.0, G])
        if U1 > 1.0 and abs(math.sin(psi)) > 0.1 and abs(math.sin(phi)) > 0.1:
            assert np.max(np.abs(printed - expected)) > 1e-6


def euler_rigid_body_numpy(omega, torque, inertia):
    """Eq. (20) solved for the angular acceleration: I^-1 (M - w x I w)."""
    return np.linalg.solve(inertia, torque - np.cross(omega, inertia @ omega))


@pytest.mark.parametrize("inertia_diag", [(7.5e-3, 7.5e-3, 1.3e-2), (2e-3, 5e-3, 9e-3)])
def test_body_angular_acceleration_is_eulers_equation(inertia_diag):
    inertia = np.diag(inertia_diag)
    rng = np.random.default_rng(6)
    for _ in range(100):
        omega = rng.uniform(-10.0, 10.0, 3)
        torque = rng.uniform(-0.5, 0.5, 3)
        inverse = tuple(1.0 / i for i in inertia_diag)
        got = np.array(body_angular_acceleration(*omega, *torque, inertia_diag, inverse))
        expected = euler_rigid_body_numpy(omega, torque, inertia)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))


def test_euler_body_derivative_assembles_the_pieces():
    rng = np.random.default_rng(8)
    for _ in range(20):
        position = rng.uniform(-5.0, 5.0, 3)
        velocity = rng.uniform(-3.0, 3.0, 3)
        phi, psi = rng.uniform(-math.pi, math.pi, 2)
        theta = rng.uniform(-1.3, 1.3)
        omega = rng.uniform(-4.0, 4.0, 3)
        U = np.array([rng.uniform(0.0, 15.0), *rng.uniform(-0.3, 0.3, 3)])
        state = (*position, *velocity, phi, theta, psi, *omega)
        got = np.array(euler_body_derivative(tuple(map(float, state)), tuple(map(float, U)), PAR))

        R = R_earth_to_body(phi, theta, psi)
        acc = R.T @ np.array([0.0, 0.0, U[0]]) / MASS - np.array([0.0, 0.0, G])
        euler_rates = np.linalg.solve(eq17_matrix(phi, theta, R_roll(phi)), omega)
        omega_dot = euler_rigid_body_numpy(omega, U[1:], INERTIA)
        expected = np.concatenate((velocity, acc, euler_rates, omega_dot))

        assert got.shape == (layout.N_STATE,)
        np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-11)


# --- Hover and free fall with explicit Euler ------------------------------------------
def euler_flight(state, u, h, steps):
    trajectory = [state]
    for _ in range(steps):
        state = explicit_euler_step(state, euler_body_derivative(state, u, PAR), h)
        trajectory.append(state)
    return np.array(trajectory)


def test_open_loop_hover_stays_put():
    h, steps = 1e-3, 10_000
    state0 = (0.0,) * layout.N_STATE
    u = (MASS * G, 0.0, 0.0, 0.0)
    trajectory = euler_flight(state0, u, h, steps)
    assert trajectory.shape == (steps + 1, layout.N_STATE)
    assert np.max(np.abs(trajectory)) < 1e-12


def test_closed_loop_hover_stays_at_zero():
    scenario = StepScenario(amplitudes=(0.0, 0.0, 0.0, 0.0))
    for name in quadsim.PRESET_NAMES:
        result = quadsim.simulate(name, scenario)
        assert result.status == "success"
        assert result.states.shape == (10_001, layout.N_STATE)
        assert np.max(np.abs(result.states)) < 1e-12
        # The thrust holds the weight and the torques are zero.
        vehicle = quadsim.preset(name).vehicle
        np.testing.assert_allclose(result.inputs[:, 0], vehicle.mass * vehicle.g, rtol=1e-12)
        assert np.max(np.abs(result.inputs[:, 1:])) < 1e-12


def test_free_fall_matches_discrete_and_analytic_solutions():
    h, steps = 1e-3, 2000
    trajectory = euler_flight((0.0,) * layout.N_STATE, (0.0, 0.0, 0.0, 0.0), h, steps)
    k = np.arange(steps + 1)
    t = k * h
    z = trajectory[:, layout.Z]
    vz = trajectory[:, layout.VZ]
    # Explicit Euler: v_k = -g h k, z_k = h * sum_{j<k} v_j = -g h^2 k (k - 1) / 2.
    z_discrete = -G * h**2 * k * (k - 1) / 2.0
    np.testing.assert_allclose(vz, -G * h * k, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(z, z_discrete, rtol=1e-12, atol=0.0)
    # Against the analytic -g t^2 / 2 the scheme lags by exactly g h t / 2.
    z_exact = -G * t**2 / 2.0
    assert np.all(np.abs(z - z_exact) <= G * h * t / 2.0 * (1.0 + 1e-9) + 1e-300)
    assert abs(z[-1] - z_exact[-1]) == pytest.approx(G * h * t[-1] / 2.0, rel=1e-9)
    # Nothing else moves.
    others = np.delete(trajectory, [layout.Z, layout.VZ], axis=1)
    assert np.all(others == 0.0)
