"""Mahony's explicit complementary filter with gyroscope-bias estimation (Mahony et al. 2008).

R. Mahony, T. Hamel and J.-M. Pflimlin, "Nonlinear complementary filters on the special
orthogonal group", IEEE TAC 53(5), 2008: the explicit complementary filter with bias
correction, eq. (32), in its quaternion form, eq. (48). With the measured directions v_i
(unit, body frame) of known Earth-frame directions v_0i and the estimated ones
v̂_i = R̂ᵀ v_0i,

- ω_mes = Σ_i k_i v_i × v̂_i (eq. (32c), k_i = 1: the accelerometer's up and, optionally, the
  magnetometer's field),
- b̂ ← b̂ - k_I ω_mes Δt (eq. (32b)),
- q ← q ⊗ Exp((ω_m - b̂ + k_P ω_mes) Δt) (eq. (32a), integrated exactly over a period in
  which the corrected rate is held, then normalised).

Conventions are the plant's: q = (qw, qx, qy, qz) body to Earth, Earth z up; the
accelerometer reads the specific force, +g along the Earth's up at rest, so its reference
direction is e_z.
"""

from __future__ import annotations

import math

from numba import njit

from quadsim.control.estimation.quaternion import (
    normalised,
    quaternion_product,
    rotation_vector_quaternion,
    transposed_matrix_vector,
)
from quadsim.physics.dynamics import quaternion_to_rotation


@njit(cache=True, inline="always")
def _direction_error(R, measured, reference):
    """v × v̂ for the unit measured direction v and the estimate v̂ = Rᵀ v_0 of ``reference``.

    Zero when either vector is zero (free fall, a missing sample): no correction.
    """
    mx, my, mz = measured[0], measured[1], measured[2]
    m_norm = math.sqrt(mx * mx + my * my + mz * mz)
    rx, ry, rz = reference[0], reference[1], reference[2]
    r_norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    if m_norm == 0.0 or r_norm == 0.0:
        return 0.0, 0.0, 0.0
    hx, hy, hz = transposed_matrix_vector(R, rx / r_norm, ry / r_norm, rz / r_norm)
    mx, my, mz = mx / m_norm, my / m_norm, mz / m_norm
    return my * hz - mz * hy, mz * hx - mx * hz, mx * hy - my * hx


@njit(cache=True)
def mahony_update_field(q, bias, gyro, accel, field, field_reference, dt, gains):
    """One Mahony step with the accelerometer and a magnetometer, in place.

    Parameters
    ----------
    q : ndarray, shape (4,)
        Attitude estimate (qw, qx, qy, qz), body to Earth; overwritten.
    bias : ndarray, shape (3,)
        Gyroscope bias estimate b̂ (rad/s, body); overwritten.
    gyro : ndarray, shape (3,)
        Gyroscope sample ω_m (rad/s, body).
    accel : ndarray, shape (3,)
        Accelerometer sample, specific force (m/s², body); only its direction is used.
    field : array_like, shape (3,)
        Magnetometer sample (body frame, any unit); zeros leave the magnetometer out.
    field_reference : array_like, shape (3,)
        The Earth's field at the location (Earth frame, z up, any unit).
    dt : float
        The sample period Δt (s).
    gains : MahonyGains
        k_P (1/s) and k_I (1/s²).
    """
    R = quaternion_to_rotation(q[0], q[1], q[2], q[3])
    ax, ay, az = _direction_error(R, accel, (0.0, 0.0, 1.0))
    mx, my, mz = _direction_error(R, field, field_reference)
    ex, ey, ez = ax + mx, ay + my, az + mz
    bias[0] -= gains.ki * ex * dt
    bias[1] -= gains.ki * ey * dt
    bias[2] -= gains.ki * ez * dt
    turn = rotation_vector_quaternion(
        (gyro[0] - bias[0] + gains.kp * ex) * dt,
        (gyro[1] - bias[1] + gains.kp * ey) * dt,
        (gyro[2] - bias[2] + gains.kp * ez) * dt,
    )
    qn = normalised(quaternion_product((q[0], q[1], q[2], q[3]), turn))
    for r in range(4):
        q[r] = qn[r]


@njit(cache=True)
def mahony_update(q, bias, gyro, accel, dt, gains):
    """One Mahony step with the accelerometer only (roll and pitch observed), in place.

    Parameters as for :func:`mahony_update_field`; the yaw is the gyroscope's integral.
    """
    mahony_update_field(q, bias, gyro, accel, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), dt, gains)
