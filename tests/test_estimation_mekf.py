"""The MEKF (quadsim.control.estimation.mekf) against a NumPy reference written here.

The reference is Markley's multiplicative EKF in plain dense algebra on SciPy's rotations:
Φ = [[R{ω Δt}ᵀ, -I Δt], [0, I]], Q = diag(N_g² Δt I, K_g² Δt I), H = [[h]×, 0] for a
body-frame direction h = R̂ᵀ v_0, K = P Hᵀ (H P Hᵀ + R)⁻¹, the Joseph form, q ← q ⊗ Exp(δθ)
and the reset G. Step for step to 1e-9; and on a known flight the filter recovers a gyro bias.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimation_flight as flight_data
from quadsim.control.estimation import (
    MekfNoise,
    mekf_arrays,
    mekf_correct_gravity,
    mekf_correct_magnetometer,
    mekf_predict,
)

NOISE = MekfNoise(gyro_density=0.003, gyro_bias_walk=5e-4)
FIELD = np.array([0.0, 21.0, -43.0])


def rotation(q) -> Rotation:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def scalar_first(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def reference_predict(x, P, gyro, dt):
    w = gyro - x[4:7]
    out = x.copy()
    out[0:4] = scalar_first(rotation(x[0:4]) * Rotation.from_rotvec(w * dt))
    Phi = np.eye(6)
    Phi[0:3, 0:3] = Rotation.from_rotvec(w * dt).as_matrix().T
    Phi[0:3, 3:6] = -np.eye(3) * dt
    Q = np.diag(np.repeat([NOISE.gyro_density**2 * dt, NOISE.gyro_bias_walk**2 * dt], 3))
    return out, Phi @ P @ Phi.T + Q


def reference_correct(x, P, measured, reference, variance):
    h = rotation(x[0:4]).inv().apply(reference)
    H = np.zeros((3, 6))
    H[:, 0:3] = skew(h)
    Rm = variance * np.eye(3)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + Rm)
    dx = K @ (measured - h)
    IKH = np.eye(6) - K @ H
    P = IKH @ P @ IKH.T + K @ Rm @ K.T
    out = x.copy()
    out[0:4] = scalar_first(rotation(x[0:4]) * Rotation.from_rotvec(dx[0:3]))
    out[4:7] += dx[3:6]
    Gm = np.eye(6)
    Gm[0:3, 0:3] = np.eye(3) - skew(0.5 * dx[0:3])
    return out, Gm @ P @ Gm.T


def test_mekf_matches_the_numpy_reference_step_for_step():
    rng = np.random.default_rng(3)
    x = np.concatenate([scalar_first(Rotation.from_rotvec(rng.standard_normal(3))),
                        0.01 * rng.standard_normal(3)])  # fmt: skip
    A = rng.standard_normal((6, 6))
    P_ref = 0.01 * (A @ A.T / 6.0 + np.eye(6))
    state, P, work = mekf_arrays(x, P_ref)
    dt = 0.002
    for step in range(300):
        gyro = 0.5 * rng.standard_normal(3)
        x, P_ref = reference_predict(x, P_ref, gyro, dt)
        mekf_predict(state, P, work, gyro, dt, NOISE)
        if step % 2 == 0:
            up = rotation(x[0:4]).inv().apply([0.0, 0.0, 1.0])
            accel = 9.81 * (up + 0.02 * rng.standard_normal(3))
            unit = accel / np.linalg.norm(accel)
            x, P_ref = reference_correct(x, P_ref, unit, np.array([0.0, 0.0, 1.0]), 0.02**2)
            mekf_correct_gravity(state, P, work, accel, 0.02)
        if step % 5 == 0:
            field = rotation(x[0:4]).inv().apply(FIELD) + rng.standard_normal(3)
            x, P_ref = reference_correct(x, P_ref, field, FIELD, 0.8**2)
            mekf_correct_magnetometer(state, P, work, field, FIELD, 0.8)
        if np.dot(state[0:4], x[0:4]) < 0.0:
            x[0:4] = -x[0:4]
        assert np.max(np.abs(state - x)) < 1e-9, step
        assert np.max(np.abs(P - P_ref)) < 1e-9 * max(1.0, np.abs(P_ref).max()), step


def test_mekf_recovers_the_attitude_and_a_gyro_bias_on_a_known_flight():
    """The analytic flight's gyro with a constant bias, gravity's and the field's directions.

    The accelerometer here reads gravity's reaction only, g Rᵀ e_z plus white noise (the
    MEKF's model: its flight's accelerations would be a coloured error the filter does not
    model). After 5 s the bias (0.01 rad/s per axis, prior std 0.02) and the attitude must
    lie within three of the filter's own standard deviations, and those must have shrunk
    below 1.5 mrad/s and 5 mrad.
    """
    truth = flight_data.truth()
    rng = np.random.default_rng(11)
    bias = np.array([0.01, -0.01, 0.01])
    state, P, work = mekf_arrays(P0=np.diag([0.1**2] * 3 + [0.02**2] * 3))
    state[0:4] = truth.q[0]
    dt = 1.0 / flight_data.IMU_RATE
    for k in range(truth.t.size - 1):
        gyro = truth.gyro[k] + bias + 2e-4 / np.sqrt(dt) * rng.standard_normal(3)
        mekf_predict(state, P, work, gyro, dt, MekfNoise(2e-4, 1e-5))
        if k % 5 == 0:
            up = truth.rotation[k + 1].inv().apply([0.0, 0.0, 1.0])
            mekf_correct_gravity(state, P, work, 9.81 * up + 0.1 * rng.standard_normal(3), 0.01)
            field = truth.rotation[k + 1].inv().apply(FIELD) + 0.5 * rng.standard_normal(3)
            mekf_correct_magnetometer(state, P, work, field, FIELD, 0.5)
    error = np.concatenate([(rotation(state[0:4]).inv() * truth.rotation[-1]).as_rotvec(),
                            bias - state[4:7]])  # fmt: skip
    std = np.sqrt(np.diag(P))
    assert np.all(np.abs(error) < 3.0 * std)
    assert np.all(std[0:3] < 5e-3)
    assert np.all(std[3:6] < 1.5e-3)


@pytest.mark.parametrize("field", MekfNoise._fields)
def test_a_negative_noise_value_is_one_error_naming_it(field):
    values = dict.fromkeys(MekfNoise._fields, 1e-3)
    values[field] = -1e-3
    with pytest.raises(ValueError, match=rf"^MekfNoise\.{field} must be non-negative"):
        MekfNoise(**values)
