"""Multiplicative EKF of attitude and gyroscope bias (Markley 2003; Markley and Crassidis 2014).

The attitude is a unit quaternion q (qw, qx, qy, qz; body to Earth, Earth z up) and the
filter estimates a 6-state error: the local attitude error δθ (q_true = q ⊗ Exp(δθ), rad)
and the gyroscope bias error δb_g (rad/s). This is Markley's multiplicative formulation
("Attitude error representations for Kalman filtering", JGCA 26(2), 2003, §IV, with the
rotation-vector error of his eq. (20) to first order) written with Solà's (2017) local
error and discretisation, so that it is exactly the attitude and gyroscope-bias part of
:mod:`quadsim.control.estimation.eskf`:

- predict with the gyroscope: q ← q ⊗ Exp((ω_m - b_g) Δt), P ← Φ P Φᵀ + Q with
  Φ = [[R{(ω_m - b_g) Δt}ᵀ, -I Δt], [0, I]], Q = diag(N_g² Δt I, K_g² Δt I);
- correct with the accelerometer's direction (the specific force at rest or slow motion is
  +g along the Earth's up, seen in the body frame: Rᵀ e_z) and optionally the magnetometer
  (Rᵀ m of a known field m), each with H = [[h]×, 0] (Joseph form,
  :mod:`quadsim.control.estimation.kalman`);
- inject q ← q ⊗ Exp(δθ), b_g ← b_g + δb_g and reset P ← G P Gᵀ (Solà 2017 §6.3; Markley
  leaves G out, a second-order difference).

Arrays, caller-owned and updated in place: ``state`` (7,) = (q, b_g) (offsets
:data:`Q_AT`, :data:`BG_AT`), ``P`` (6, 6), ``work`` (16, 6) from :func:`mekf_arrays`.
"""

from __future__ import annotations

import math

from numba import njit

from quadsim.control.estimation.kalman import (
    CORRECTION,
    filter_arrays,
    kalman_correct,
    reset_attitude,
)
from quadsim.control.estimation.quaternion import (
    normalised,
    quaternion_product,
    rotation_vector_quaternion,
    skew,
    transposed_matrix_vector,
)
from quadsim.physics.dynamics import quaternion_to_rotation

#: Offsets in ``state``: the quaternion and the gyroscope bias.
Q_AT, BG_AT = 0, 4
STATE_SIZE = 7
#: Offsets of the error's blocks in P: attitude error, gyroscope bias error.
DTHETA, DBG = 0, 3
ERROR_SIZE = 6


def mekf_arrays(state0=None, P0=None):
    """Fresh (state, P, work) arrays; by default level, no bias, P = 0."""
    return filter_arrays(STATE_SIZE, ERROR_SIZE, Q_AT, state0, P0)


@njit(cache=True, inline="always")
def _quaternion(state):
    return state[Q_AT], state[Q_AT + 1], state[Q_AT + 2], state[Q_AT + 3]


@njit(cache=True, inline="always")
def _transition_column(src, j, dst, C, dt):
    """Row j of dst = (Φ times column j of src)ᵀ, Φ = [[C, -I Δt], [0, I]]."""
    for r in range(3):
        dst[j, DTHETA + r] = (
            C[r][0] * src[DTHETA, j] + C[r][1] * src[DTHETA + 1, j]
            + C[r][2] * src[DTHETA + 2, j] - dt * src[DBG + r, j]
        )  # fmt: skip
        dst[j, DBG + r] = src[DBG + r, j]


@njit(cache=True)
def mekf_predict(state, P, work, gyro, dt, noise):
    """Propagate attitude and covariance over one gyroscope period, in place.

    Parameters
    ----------
    state : ndarray, shape (7,)
        (q, b_g); overwritten.
    P : ndarray, shape (6, 6)
        Error covariance; overwritten.
    work : ndarray, shape (16, 6)
        Scratch.
    gyro : ndarray, shape (3,)
        Gyroscope sample ω_m (rad/s, body), held over the period.
    dt : float
        The period Δt (s).
    noise : MekfNoise
        Gyroscope noise density N_g and bias random walk K_g (SI).
    """
    turn = rotation_vector_quaternion(
        (gyro[0] - state[BG_AT]) * dt,
        (gyro[1] - state[BG_AT + 1]) * dt,
        (gyro[2] - state[BG_AT + 2]) * dt,
    )
    q = normalised(quaternion_product(_quaternion(state), turn))
    for r in range(4):
        state[Q_AT + r] = q[r]
    Rt = quaternion_to_rotation(turn[0], turn[1], turn[2], turn[3])
    C = (
        (Rt[0][0], Rt[1][0], Rt[2][0]),
        (Rt[0][1], Rt[1][1], Rt[2][1]),
        (Rt[0][2], Rt[1][2], Rt[2][2]),
    )
    for j in range(ERROR_SIZE):
        _transition_column(P, j, work, C, dt)
    for j in range(ERROR_SIZE):
        _transition_column(work, j, P, C, dt)
    for i in range(ERROR_SIZE):
        for j in range(i + 1, ERROR_SIZE):
            s = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = s
            P[j, i] = s
    white = noise.gyro_density * noise.gyro_density * dt
    walk = noise.gyro_bias_walk * noise.gyro_bias_walk * dt
    for r in range(3):
        P[DTHETA + r, DTHETA + r] += white
        P[DBG + r, DBG + r] += walk


@njit(cache=True)
def _inject_and_reset(state, P, work):
    """q ← q ⊗ Exp(δθ), b_g ← b_g + δb_g, then P ← G P Gᵀ."""
    dx = work[ERROR_SIZE + CORRECTION]
    dtheta = (dx[DTHETA], dx[DTHETA + 1], dx[DTHETA + 2])
    q = normalised(
        quaternion_product(
            _quaternion(state), rotation_vector_quaternion(dtheta[0], dtheta[1], dtheta[2])
        )
    )
    for r in range(4):
        state[Q_AT + r] = q[r]
    for r in range(3):
        state[BG_AT + r] += dx[DBG + r]
    reset_attitude(P, DTHETA, dtheta)


@njit(cache=True)
def _correct_direction(state, P, work, measured, reference, variance):
    """Correct with a body-frame measurement of the Earth-frame vector ``reference``."""
    qw, qx, qy, qz = _quaternion(state)
    R = quaternion_to_rotation(qw, qx, qy, qz)
    hx, hy, hz = transposed_matrix_vector(R, reference[0], reference[1], reference[2])
    y = (measured[0] - hx, measured[1] - hy, measured[2] - hz)
    kalman_correct(P, work, DTHETA, skew(hx, hy, hz), y, variance)
    _inject_and_reset(state, P, work)


@njit(cache=True)
def mekf_correct_gravity(state, P, work, accel, std):
    """Correct with the accelerometer's direction: measured a/|a| against h = R̂ᵀ e_z.

    Valid where the specific force is mostly gravity's reaction (hover, slow flight); a
    sample of zero norm is skipped.

    Parameters
    ----------
    state, P, work
        The filter's arrays; overwritten.
    accel : ndarray, shape (3,)
        Accelerometer sample, specific force in the body frame (m/s²).
    std : float
        Standard deviation of each component of the unit direction (dimensionless: about
        the accelerometer's noise over g, plus what the motion adds).
    """
    norm = math.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
    if norm == 0.0:
        return
    unit = (accel[0] / norm, accel[1] / norm, accel[2] / norm)
    _correct_direction(state, P, work, unit, (0.0, 0.0, 1.0), std * std)


@njit(cache=True)
def mekf_correct_magnetometer(state, P, work, field, reference, std):
    """Correct with a magnetometer sample of the known Earth field ``reference``.

    Parameters
    ----------
    state, P, work
        The filter's arrays; overwritten.
    field : ndarray, shape (3,)
        Measured field, body frame (the unit of ``reference``, e.g. µT).
    reference : ndarray, shape (3,)
        The Earth's field at the location, Earth frame (z up).
    std : float
        Standard deviation of each component (the field's unit).
    """
    _correct_direction(
        state, P, work, (field[0], field[1], field[2]),
        (reference[0], reference[1], reference[2]), std * std,
    )  # fmt: skip
