"""Error-state EKF of position, velocity, attitude and IMU biases (Solà 2017, ch. 5-7).

The filter of Solà, "Quaternion kinematics for the error-state Kalman filter" (2017,
arXiv:1711.02508), with its default choices: the attitude error is local (right,
body-frame), q_true = q ⊗ Exp(δθ); the IMU drives the prediction; position (GPS or motion
capture), velocity (GPS), altitude (barometer), the magnetic field and the attitude (motion
capture) correct it, each at its own rate. Gravity is known and not estimated (Solà's
vector g of the state is left out: 15 error states, not 18).

State, in caller-owned float64 arrays that every function updates in place (one set per
vehicle; nothing allocates):

- ``nominal`` (16,): position p (m, Earth), velocity v (m/s, Earth), attitude q (qw, qx,
  qy, qz; body to Earth), accelerometer bias b_a (m/s², body), gyroscope bias b_g (rad/s,
  body); offsets :data:`P_AT`, :data:`V_AT`, :data:`Q_AT`, :data:`BA_AT`, :data:`BG_AT`;
- ``P`` (15, 15): covariance of the error state (δp, δv, δθ, δb_a, δb_g), offsets
  :data:`DP`, :data:`DV`, :data:`DTHETA`, :data:`DBA`, :data:`DBG`;
- ``work`` (25, 15): scratch, :func:`quadsim.control.estimation.kalman.workspace` (15).

The Earth frame has z up; gravity is (0, 0, -g). The accelerometer measures the specific
force R^T (a - g_vec) + b_a + noise, the gyroscope ω + b_g + noise, both in the body frame.
docs/estimation.md gives the equations.
"""

from __future__ import annotations

from numba import njit

from quadsim.control.estimation.kalman import (
    CORRECTION,
    filter_arrays,
    kalman_correct,
    reset_attitude,
)
from quadsim.control.estimation.quaternion import (
    local_error,
    matrix_vector,
    normalised,
    quaternion_product,
    rotation_vector_quaternion,
    skew,
    transposed_matrix_vector,
)
from quadsim.physics.dynamics import quaternion_to_rotation

#: Offsets in ``nominal``: position, velocity, quaternion, accelerometer and gyroscope bias.
P_AT, V_AT, Q_AT, BA_AT, BG_AT = 0, 3, 6, 10, 13
NOMINAL_SIZE = 16
#: Offsets of the error state's blocks in P's rows and columns.
DP, DV, DTHETA, DBA, DBG = 0, 3, 6, 9, 12
ERROR_SIZE = 15


def eskf_arrays(nominal0=None, P0=None):
    """Fresh (nominal, P, work) arrays for one vehicle.

    Parameters
    ----------
    nominal0 : array_like, shape (16,), optional
        The initial nominal state; by default at rest at the origin, level, no biases.
    P0 : array_like, shape (15, 15), optional
        The initial covariance; by default zeros.
    """
    return filter_arrays(NOMINAL_SIZE, ERROR_SIZE, Q_AT, nominal0, P0)


@njit(cache=True, inline="always")
def _nominal_quaternion(nominal):
    return nominal[Q_AT], nominal[Q_AT + 1], nominal[Q_AT + 2], nominal[Q_AT + 3]


@njit(cache=True, inline="always")
def _transition_column(src, j, dst, A, B, C, dt):
    """Row j of dst = (F_x times column j of src)ᵀ, F_x of Solà 2017 eq. (269), sparse.

    F_x = [[I, I Δt, 0, 0, 0], [0, I, A, B, 0], [0, 0, C, 0, -I Δt], [0, 0, 0, I, 0],
    [0, 0, 0, 0, I]] with A = -R [a_m - b_a]× Δt, B = -R Δt, C = R{(ω_m - b_g) Δt}ᵀ.
    """
    for r in range(3):
        dst[j, DP + r] = src[DP + r, j] + dt * src[DV + r, j]
        dst[j, DV + r] = (
            src[DV + r, j]
            + A[r][0] * src[DTHETA, j] + A[r][1] * src[DTHETA + 1, j]
            + A[r][2] * src[DTHETA + 2, j]
            + B[r][0] * src[DBA, j] + B[r][1] * src[DBA + 1, j] + B[r][2] * src[DBA + 2, j]
        )  # fmt: skip
        dst[j, DTHETA + r] = (
            C[r][0] * src[DTHETA, j] + C[r][1] * src[DTHETA + 1, j]
            + C[r][2] * src[DTHETA + 2, j] - dt * src[DBG + r, j]
        )  # fmt: skip
        dst[j, DBA + r] = src[DBA + r, j]
        dst[j, DBG + r] = src[DBG + r, j]


@njit(cache=True, inline="always")
def _transition_upper(src, j, P, A, B, C, dt):
    """P[j, c] = P[c, j] = (F_x times column j of src)_c for the blocks from j's on.

    The second product F_x (F_x P)ᵀ is symmetric: only the blocks on and right of the
    diagonal are computed (60 % of the rows' work), each written to both triangles.
    """
    block = j // 3
    for r in range(3):
        if block == 0:
            value = src[DP + r, j] + dt * src[DV + r, j]
            P[j, DP + r] = value
            P[DP + r, j] = value
        if block <= 1:
            value = (
                src[DV + r, j]
                + A[r][0] * src[DTHETA, j] + A[r][1] * src[DTHETA + 1, j]
                + A[r][2] * src[DTHETA + 2, j]
                + B[r][0] * src[DBA, j] + B[r][1] * src[DBA + 1, j] + B[r][2] * src[DBA + 2, j]
            )  # fmt: skip
            P[j, DV + r] = value
            P[DV + r, j] = value
        if block <= 2:
            value = (
                C[r][0] * src[DTHETA, j] + C[r][1] * src[DTHETA + 1, j]
                + C[r][2] * src[DTHETA + 2, j] - dt * src[DBG + r, j]
            )  # fmt: skip
            P[j, DTHETA + r] = value
            P[DTHETA + r, j] = value
        if block <= 3:
            P[j, DBA + r] = src[DBA + r, j]
            P[DBA + r, j] = src[DBA + r, j]
        P[j, DBG + r] = src[DBG + r, j]
        P[DBG + r, j] = src[DBG + r, j]


@njit(cache=True)
def eskf_predict(nominal, P, work, accel, gyro, dt, noise, g):
    """Propagate the nominal state and the covariance over one IMU period, in place.

    Nominal state (Solà 2017 eq. (260), biases held): with a = a_m - b_a, ω = ω_m - b_g
    and R = R(q) at the start of the period,
    p ← p + v Δt + ½ (R a + g_vec) Δt², v ← v + (R a + g_vec) Δt, q ← q ⊗ Exp(ω Δt).
    Covariance: P ← F_x P F_xᵀ + Q_i, F_x of eq. (269) applied block by block (its
    sparsity, and only the second product's upper triangle: about 1 500 flops, not
    2 x 15³), Q_i diagonal with blocks
    V_i = N_a² Δt I, Θ_i = N_g² Δt I, A_i = K_a² Δt I, Ω_i = K_g² Δt I: Solà's σ² Δt² for
    the white noises with his discrete standard deviation σ = N / √Δt, and σ² Δt for the
    bias random walks with σ = K (docs/estimation.md, "Noise parameters").

    Parameters
    ----------
    nominal : ndarray, shape (16,)
        Nominal state (module docstring); overwritten.
    P : ndarray, shape (15, 15)
        Error-state covariance; overwritten.
    work : ndarray, shape (25, 15)
        Scratch.
    accel : ndarray, shape (3,)
        Accelerometer sample a_m, specific force in the body frame (m/s²).
    gyro : ndarray, shape (3,)
        Gyroscope sample ω_m, body rates (rad/s).
    dt : float
        The IMU period Δt (s), over which the sample is held.
    noise : EskfNoise
        The IMU's noise densities and bias random walks (SI).
    g : float
        Gravitational acceleration (m/s²), along -z of the Earth frame.
    """
    q = _nominal_quaternion(nominal)
    R = quaternion_to_rotation(q[0], q[1], q[2], q[3])
    ax = accel[0] - nominal[BA_AT]
    ay = accel[1] - nominal[BA_AT + 1]
    az = accel[2] - nominal[BA_AT + 2]
    wx = (gyro[0] - nominal[BG_AT]) * dt
    wy = (gyro[1] - nominal[BG_AT + 1]) * dt
    wz = (gyro[2] - nominal[BG_AT + 2]) * dt
    ex, ey, ez = matrix_vector(R, ax, ay, az)
    ez -= g
    for r, e in enumerate((ex, ey, ez)):
        nominal[P_AT + r] += (nominal[V_AT + r] + 0.5 * e * dt) * dt
        nominal[V_AT + r] += e * dt
    turn = rotation_vector_quaternion(wx, wy, wz)
    qn = normalised(quaternion_product(q, turn))
    for r in range(4):
        nominal[Q_AT + r] = qn[r]
    # The blocks of F_x: A = -R [a]× Δt, B = -R Δt, C = R{ω Δt}ᵀ.
    S = skew(ax, ay, az)
    A = (
        (-(R[0][1] * S[1][0] + R[0][2] * S[2][0]) * dt,
         -(R[0][0] * S[0][1] + R[0][2] * S[2][1]) * dt,
         -(R[0][0] * S[0][2] + R[0][1] * S[1][2]) * dt),
        (-(R[1][1] * S[1][0] + R[1][2] * S[2][0]) * dt,
         -(R[1][0] * S[0][1] + R[1][2] * S[2][1]) * dt,
         -(R[1][0] * S[0][2] + R[1][1] * S[1][2]) * dt),
        (-(R[2][1] * S[1][0] + R[2][2] * S[2][0]) * dt,
         -(R[2][0] * S[0][1] + R[2][2] * S[2][1]) * dt,
         -(R[2][0] * S[0][2] + R[2][1] * S[1][2]) * dt),
    )  # fmt: skip
    B = (
        (-R[0][0] * dt, -R[0][1] * dt, -R[0][2] * dt),
        (-R[1][0] * dt, -R[1][1] * dt, -R[1][2] * dt),
        (-R[2][0] * dt, -R[2][1] * dt, -R[2][2] * dt),
    )
    Rt = quaternion_to_rotation(turn[0], turn[1], turn[2], turn[3])
    C = (
        (Rt[0][0], Rt[1][0], Rt[2][0]),
        (Rt[0][1], Rt[1][1], Rt[2][1]),
        (Rt[0][2], Rt[1][2], Rt[2][2]),
    )
    # (F P)ᵀ into the work rows, then F (F P)ᵀ = F P Fᵀ (P is symmetric), its upper
    # triangle mirrored so that P stays exactly symmetric.
    for j in range(ERROR_SIZE):
        _transition_column(P, j, work, A, B, C, dt)
    for j in range(ERROR_SIZE):
        _transition_upper(work, j, P, A, B, C, dt)
    white_v = noise.accel_density * noise.accel_density * dt
    white_theta = noise.gyro_density * noise.gyro_density * dt
    walk_a = noise.accel_bias_walk * noise.accel_bias_walk * dt
    walk_g = noise.gyro_bias_walk * noise.gyro_bias_walk * dt
    for r in range(3):
        P[DV + r, DV + r] += white_v
        P[DTHETA + r, DTHETA + r] += white_theta
        P[DBA + r, DBA + r] += walk_a
        P[DBG + r, DBG + r] += walk_g


@njit(cache=True)
def _inject_and_reset(nominal, P, work):
    """Add the correction δx of ``work`` to the nominal state and reset the error (§6.2-6.3).

    p, v, b_a, b_g add; q ← q ⊗ Exp(δθ) (local error); then P ← G P Gᵀ.
    """
    dx = work[ERROR_SIZE + CORRECTION]
    for r in range(3):
        nominal[P_AT + r] += dx[DP + r]
        nominal[V_AT + r] += dx[DV + r]
        nominal[BA_AT + r] += dx[DBA + r]
        nominal[BG_AT + r] += dx[DBG + r]
    dtheta = (dx[DTHETA], dx[DTHETA + 1], dx[DTHETA + 2])
    q = normalised(
        quaternion_product(
            _nominal_quaternion(nominal),
            rotation_vector_quaternion(dtheta[0], dtheta[1], dtheta[2]),
        )
    )
    for r in range(4):
        nominal[Q_AT + r] = q[r]
    reset_attitude(P, DTHETA, dtheta)


IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@njit(cache=True)
def eskf_correct_position(nominal, P, work, position, std):
    """Correct with a measured position (GPS or motion capture), H = [I 0 0 0 0].

    Parameters
    ----------
    nominal, P, work
        The filter's arrays (:func:`eskf_predict`); overwritten.
    position : ndarray, shape (3,)
        Measured position, Earth frame (m).
    std : float
        Standard deviation of each component (m).
    """
    y = (
        position[0] - nominal[P_AT],
        position[1] - nominal[P_AT + 1],
        position[2] - nominal[P_AT + 2],
    )
    kalman_correct(P, work, DP, IDENTITY, y, std * std)
    _inject_and_reset(nominal, P, work)


@njit(cache=True)
def eskf_correct_position_axis(nominal, P, work, axis, value, std):
    """Correct with one measured coordinate of the position (m), H = e_axisᵀ on δp.

    Three of these in turn are the correction by a position whose errors differ by axis
    (a diagonal R: GPS, worse vertically), a sequential update.
    """
    kalman_correct(P, work, DP, (IDENTITY[axis],), (value - nominal[P_AT + axis],), std * std)
    _inject_and_reset(nominal, P, work)


@njit(cache=True)
def eskf_correct_velocity(nominal, P, work, velocity, std):
    """Correct with a measured velocity (GPS), H = [0 I 0 0 0]; ``std`` in m/s."""
    y = (
        velocity[0] - nominal[V_AT],
        velocity[1] - nominal[V_AT + 1],
        velocity[2] - nominal[V_AT + 2],
    )
    kalman_correct(P, work, DV, IDENTITY, y, std * std)
    _inject_and_reset(nominal, P, work)


@njit(cache=True)
def eskf_correct_altitude(nominal, P, work, altitude, std):
    """Correct with a measured altitude z (barometer, m), H = e_zᵀ on δp; ``std`` in m."""
    kalman_correct(P, work, DP, ((0.0, 0.0, 1.0),), (altitude - nominal[P_AT + 2],), std * std)
    _inject_and_reset(nominal, P, work)


@njit(cache=True, inline="always")
def body_field(nominal, reference):
    """h = Rᵀ m: the body-frame components of a known Earth-frame vector ``reference``."""
    q = _nominal_quaternion(nominal)
    R = quaternion_to_rotation(q[0], q[1], q[2], q[3])
    return transposed_matrix_vector(R, reference[0], reference[1], reference[2])


@njit(cache=True)
def eskf_correct_magnetometer(nominal, P, work, field, reference, std):
    """Correct with a magnetometer sample of a known Earth field, H = [0 0 [h]× 0 0].

    With h = R̂ᵀ m and the local error, Rᵀ m = Exp(-δθ) h ≈ h + [h]× δθ, so the block of H
    on δθ is [h]× (Solà 2017 §6.1.1 for the chain rule).

    Parameters
    ----------
    nominal, P, work
        The filter's arrays; overwritten.
    field : ndarray, shape (3,)
        Measured field, body frame (any unit, that of ``reference``, e.g. µT).
    reference : ndarray, shape (3,)
        The Earth's field m at the location, Earth frame (z up), same unit.
    std : float
        Standard deviation of each component (the field's unit).
    """
    hx, hy, hz = body_field(nominal, reference)
    y = (field[0] - hx, field[1] - hy, field[2] - hz)
    kalman_correct(P, work, DTHETA, skew(hx, hy, hz), y, std * std)
    _inject_and_reset(nominal, P, work)


@njit(cache=True)
def eskf_correct_attitude(nominal, P, work, attitude, std):
    """Correct with a measured attitude quaternion (motion capture), H = [0 0 I 0 0].

    The innovation is the local rotation vector y = Log(q̂* ⊗ q_m) (rad).

    Parameters
    ----------
    nominal, P, work
        The filter's arrays; overwritten.
    attitude : ndarray, shape (4,)
        Measured unit quaternion (qw, qx, qy, qz), body to Earth.
    std : float
        Standard deviation of each component of the rotation-vector error (rad).
    """
    y = local_error(_nominal_quaternion(nominal), attitude)
    kalman_correct(P, work, DTHETA, IDENTITY, y, std * std)
    _inject_and_reset(nominal, P, work)
