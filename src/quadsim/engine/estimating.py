"""The estimator inside the flight loop: what the controllers fly on when it is not the truth.

At each IMU sample k, before the controller runs, :func:`estimate` advances the flight's
estimator to t_k and gives the controllers its state:

- the error-state EKF (:mod:`quadsim.control.estimation.eskf`) predicts from the last IMU
  sample with that sample held, then corrects with each aiding sensor that sampled at k (GPS
  position axis by axis and velocity, motion-capture position and attitude, barometric
  altitude, the magnetometer's field), in that order; the controllers fly on its position,
  velocity and Euler angles and on the gyroscope's latest sample less its bias estimate;
- the attitude filters estimate the attitude and the gyroscope's bias alone, and the
  controllers fly on those and on the true position and velocity. Mahony's filter
  (:mod:`quadsim.control.estimation.mahony`) steps from the last IMU sample with its
  accelerometer and gyroscope samples, and the magnetometer's sample at k if one is due; the
  MEKF (:mod:`quadsim.control.estimation.mekf`) corrects with the last accelerometer
  sample's direction at the time it was taken, predicts with the gyroscope to t_k, then
  corrects with the magnetometer's sample at k if one is due.

The accelerometer samples after the controller (it reads the specific force of the inputs
just set), and :func:`hold_imu` keeps that sample for the next step.

The filter's arrays are the flight's (:class:`EstimatorArrays`, in the
:class:`~quadsim.engine.inputs.FlightLog`). A single flight logs the estimate, its error
against the truth and its covariance at each IMU sample (:data:`ESTIMATE_COLUMNS`, NaN for
what the estimator does not estimate); every flight also sums its errors' squares and NEES
over its samples (:data:`SCORE_NAMES`), which is what a batch, which logs nothing, reports.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import normal_pair
from quadsim.control.estimation import mekf
from quadsim.control.estimation.config import ESTIMATOR_ESKF, ESTIMATOR_MAHONY, E
from quadsim.control.estimation.eskf import (
    BA_AT,
    BG_AT,
    DBA,
    ERROR_SIZE,
    NOMINAL_SIZE,
    P_AT,
    Q_AT,
    V_AT,
    eskf_correct_altitude,
    eskf_correct_attitude,
    eskf_correct_magnetometer,
    eskf_correct_position,
    eskf_correct_position_axis,
    eskf_correct_velocity,
    eskf_predict,
)
from quadsim.control.estimation.kalman import WORK_EXTRA
from quadsim.control.estimation.mahony import mahony_update_field
from quadsim.control.estimation.parameters import EskfNoise, MahonyGains, MekfNoise
from quadsim.control.estimation.quaternion import local_error
from quadsim.engine.sensing import due, reading_row
from quadsim.physics.dynamics import (
    euler_from_quaternion,
    quaternion_product,
    rotation_vector_quaternion,
)
from quadsim.physics.sensors import (
    L_ACCEL,
    L_BARO,
    L_GPS,
    L_GPS_V,
    L_GYRO,
    L_MAG,
    L_MOCAP,
    L_MOCAP_Q,
    SLOTS,
)

_BARO, _MAG, _GPS, _MOCAP = SLOTS["barometer"], SLOTS["magnetometer"], SLOTS["gps"], SLOTS["mocap"]
#: The navigation error logged and scored: position, velocity, attitude (9 of the 15 states).
N_NAVIGATION = 9
#: Held between IMU samples: the accelerometer's and the gyroscope's last samples (body).
HELD_ACCEL, HELD_GYRO, N_HELD = 0, 3, 6
#: What every flight sums over its IMU samples: their number, the squared norms of the
#: position (m²), velocity (m²/s²) and attitude (rad²) errors, and the NEES of the errors
#: the estimator has a covariance of (NaN for what it does not estimate).
SCORE_NAMES = ("samples", "position_sq", "velocity_sq", "attitude_sq", "nees")
S_SAMPLES, S_POSITION, S_VELOCITY, S_ATTITUDE, S_NEES = range(len(SCORE_NAMES))
N_SCORE = len(SCORE_NAMES)
#: A batch's estimation metrics, from each flight's sums: the RMS over the IMU samples of the
#: norms of the position (m), velocity (m/s) and attitude (rad) errors, and the mean NEES;
#: as :func:`quadsim.analysis.consistency.estimation_metrics` of its single flight's log.
ESTIMATION_COLUMNS = (
    "estimate_position_rms", "estimate_velocity_rms", "estimate_attitude_rms",
    "estimate_nees_mean",
)  # fmt: skip


def estimation_columns(score: np.ndarray) -> dict:
    """:data:`ESTIMATION_COLUMNS` of the sums ``score`` (N_SCORE, N) of N flights (NaN for a
    flight on the truth, whose sums are NaN)."""
    samples = score[S_SAMPLES]
    with np.errstate(invalid="ignore", divide="ignore"):
        means = [score[row] / samples for row in (S_POSITION, S_VELOCITY, S_ATTITUDE, S_NEES)]
    return dict(zip(ESTIMATION_COLUMNS, [*np.sqrt(means[:3]), means[3]], strict=True))


class EstimatorArrays(NamedTuple):
    """One vehicle's filter: its state, covariance, scratch, held IMU sample, score, block."""

    #: the filter's state: the ESKF's nominal state (16, eskf.P_AT ...), or an attitude
    #: filter's quaternion and gyroscope bias (7, mekf.Q_AT, mekf.BG_AT)
    nominal: np.ndarray
    P: np.ndarray  #: (15, 15) or (6, 6) its error covariance (zero for Mahony's)
    work: np.ndarray  #: (25, 15) or (16, 6) scratch (kalman.workspace)
    held: np.ndarray  #: (N_HELD,) the last IMU sample
    score: np.ndarray  #: (N_SCORE,) the sums of SCORE_NAMES
    parameters: np.ndarray  #: the flight's estimator block (control.estimation.config.E)


@njit(cache=True, inline="always")
def _is_eskf(block):
    return block[E.type] == ESTIMATOR_ESKF


@njit(cache=True)
def estimator_arrays(block):
    """Fresh arrays for one vehicle's filter of estimator block ``block``."""
    size, errors = NOMINAL_SIZE, ERROR_SIZE
    if block[E.type] != 0.0 and not _is_eskf(block):
        size, errors = mekf.STATE_SIZE, mekf.ERROR_SIZE
    return EstimatorArrays(
        nominal=np.zeros(size), P=np.zeros((errors, errors)),
        work=np.zeros((errors + WORK_EXTRA, errors)), held=np.zeros(N_HELD),
        score=np.zeros(N_SCORE), parameters=block,
    )  # fmt: skip


def _estimate_columns() -> tuple[str, ...]:
    axes = ("x", "y", "z")
    nominal = (
        *(f"{a}_est" for a in axes), *(f"v{a}_est" for a in axes),
        "qw_est", "qx_est", "qy_est", "qz_est",
        *(f"accel_bias_{a}" for a in axes), *(f"gyro_bias_{a}" for a in axes),
    )  # fmt: skip
    error = (
        *(f"{a}_err" for a in axes), *(f"v{a}_err" for a in axes),
        *(f"theta_{a}_err" for a in axes),
    )  # fmt: skip
    covariance = tuple(f"P_{i}_{j}" for i in range(N_NAVIGATION) for j in range(i + 1))
    bias_std = (*(f"accel_bias_{a}_std" for a in axes), *(f"gyro_bias_{a}_std" for a in axes))
    return ("t", *nominal, *error, *covariance, *bias_std)


#: The estimate log's columns: t (s); the nominal state (m, m/s, quaternion, m/s², rad/s);
#: the error truth - estimate of position, velocity and attitude (the local rotation vector
#: Log(q̂* ⊗ q), rad); the lower triangle of the covariance of those nine errors, row by
#: row; the standard deviations of the bias estimates.
ESTIMATE_COLUMNS = _estimate_columns()
N_ESTIMATE_LOG = len(ESTIMATE_COLUMNS)
C_NOMINAL = 1
C_ERROR = C_NOMINAL + NOMINAL_SIZE
C_COVARIANCE = C_ERROR + N_NAVIGATION
C_BIAS_STD = C_COVARIANCE + N_NAVIGATION * (N_NAVIGATION + 1) // 2


def estimate_rows(block: np.ndarray, n: int) -> int:
    """Rows of the estimate log of a flight of ``n`` samples (0 if it flies on the truth)."""
    steps = int(block[E.imu_decimation])
    return 0 if block[E.type] == 0 else -(-n // steps)


@njit(cache=True, inline="always")
def _noise(block):
    return EskfNoise(block[E.noise], block[E.noise + 1], block[E.noise + 2], block[E.noise + 3])


@njit(cache=True, inline="always")
def _initial_draws(key):
    """The initial error's nine standard normal draws (draws 0 .. 4 of stream ``key``):
    position, velocity, attitude. Every estimator takes its attitude error from the same
    three, so that flights on different estimators start from the same attitude."""
    d = (normal_pair(key, 0), normal_pair(key, 1), normal_pair(key, 2), normal_pair(key, 3),
         normal_pair(key, 4))  # fmt: skip
    return (d[0][0], d[0][1], d[1][0], d[1][1], d[2][0], d[2][1], d[3][0], d[3][1], d[4][0])


@njit(cache=True, inline="always")
def _start_attitude(quaternion, std, draws):
    """q̂ of an initial attitude error δθ of std ``std`` (rad): q_true = q̂ ⊗ Exp(δθ), so
    q̂ = q_true ⊗ Exp(-δθ)."""
    turn = rotation_vector_quaternion(-std * draws[6], -std * draws[7], -std * draws[8])
    return quaternion_product(quaternion, turn)


@compiled_once()
def start_estimate(position, velocity, quaternion, est, key):
    """The filter at sample 0: the truth plus an error drawn from its initial covariance
    (:func:`_initial_draws` of the estimator's stream ``key``), the biases' estimates at
    zero; an attitude filter starts its attitude alone so."""
    inline_in_llvm()
    block = est.parameters
    std = (block[E.initial_std], block[E.initial_std + 1], block[E.initial_std + 2],
           block[E.initial_std + 3], block[E.initial_std + 4])  # fmt: skip
    draws = _initial_draws(key)
    nominal, P = est.nominal, est.P
    q = _start_attitude(quaternion, std[2], draws)
    P[:, :] = 0.0
    if not _is_eskf(block):
        for i in range(4):
            nominal[mekf.Q_AT + i] = q[i]
        for i in range(3):
            nominal[mekf.BG_AT + i] = 0.0
            if block[E.type] != ESTIMATOR_MAHONY:
                P[mekf.DTHETA + i, mekf.DTHETA + i] = std[2] * std[2]
                P[mekf.DBG + i, mekf.DBG + i] = std[4] * std[4]
        return
    for i in range(3):
        nominal[P_AT + i] = position[i] - std[0] * draws[i]
        nominal[V_AT + i] = velocity[i] - std[1] * draws[3 + i]
        nominal[BA_AT + i] = 0.0
        nominal[BG_AT + i] = 0.0
    for i in range(4):
        nominal[Q_AT + i] = q[i]
    for i in range(ERROR_SIZE):
        s = std[i // 3]
        P[i, i] = s * s


@njit(cache=True, inline="always")
def _present(readings, row, column):
    return not math.isnan(readings[row, column])


@njit(cache=True, inline="always")
def _magnetometer_due(k, sensors, readings, row):
    return due(sensors, _MAG, k) and _present(readings, row, L_MAG)


@compiled_once()
def correct(k, est, sensors, readings, row):
    """Correct the filter with each aiding sensor that sampled at k (its reading in row
    ``row`` of ``readings``; NaN where it gave none, a dropout): the ESKF with all of them,
    the MEKF with the magnetometer (Mahony's filter takes it in its step)."""
    inline_in_llvm()
    nominal, P, work, block = est.nominal, est.P, est.work, est.parameters
    r = readings
    if not _is_eskf(block):
        if block[E.type] != ESTIMATOR_MAHONY and _magnetometer_due(k, sensors, r, row):
            field = r[row, L_MAG : L_MAG + 3]
            reference = block[E.field : E.field + 3]
            mekf.mekf_correct_magnetometer(nominal, P, work, field, reference, block[E.mag_std])
        return
    if due(sensors, _GPS, k) and _present(r, row, L_GPS):
        # Axis by axis: the GPS's errors differ by axis (R diagonal, sequential updates).
        for i in range(3):
            eskf_correct_position_axis(nominal, P, work, i, r[row, L_GPS + i],
                                       block[E.gps_position_std + i])  # fmt: skip
        eskf_correct_velocity(nominal, P, work, r[row, L_GPS_V : L_GPS_V + 3],
                              block[E.gps_velocity_std])  # fmt: skip
    if due(sensors, _MOCAP, k) and _present(r, row, L_MOCAP):
        eskf_correct_position(nominal, P, work, r[row, L_MOCAP : L_MOCAP + 3],
                              block[E.mocap_position_std])  # fmt: skip
        eskf_correct_attitude(nominal, P, work, r[row, L_MOCAP_Q : L_MOCAP_Q + 4],
                              block[E.mocap_attitude_std])  # fmt: skip
    if due(sensors, _BARO, k) and _present(r, row, L_BARO):
        eskf_correct_altitude(nominal, P, work, r[row, L_BARO], block[E.baro_std])
    if _magnetometer_due(k, sensors, r, row):
        eskf_correct_magnetometer(nominal, P, work, r[row, L_MAG : L_MAG + 3],
                                  block[E.field : E.field + 3], block[E.mag_std])  # fmt: skip


@compiled_once()
def step_attitude_filter(k, dt, est, sensors, readings, row):
    """Advance an attitude filter from the last IMU sample to sample k, ``dt`` (s) later,
    with that sample held (module docstring); Mahony's takes the magnetometer's sample at k
    in the same step, if one is due."""
    inline_in_llvm()
    state, P, work, block, held = est.nominal, est.P, est.work, est.parameters, est.held
    r = readings
    if block[E.type] == ESTIMATOR_MAHONY:
        field = (0.0, 0.0, 0.0)
        if _magnetometer_due(k, sensors, r, row):
            field = (r[row, L_MAG], r[row, L_MAG + 1], r[row, L_MAG + 2])
        mahony_update_field(state[mekf.Q_AT : mekf.Q_AT + 4], state[mekf.BG_AT : mekf.BG_AT + 3],
                            held[HELD_GYRO : HELD_GYRO + 3], held[HELD_ACCEL : HELD_ACCEL + 3],
                            field, block[E.field : E.field + 3], dt,
                            MahonyGains(block[E.gains], block[E.gains + 1]))  # fmt: skip
        return
    mekf.mekf_correct_gravity(state, P, work, held[HELD_ACCEL : HELD_ACCEL + 3],
                              block[E.gravity_std])  # fmt: skip
    mekf.mekf_predict(state, P, work, held[HELD_GYRO : HELD_GYRO + 3], dt,
                      MekfNoise(block[E.noise + 1], block[E.noise + 3]))  # fmt: skip


@njit(cache=True, inline="always")
def _estimated(est, position, velocity):
    """(position, velocity, quaternion, gyroscope bias) of the estimate; an attitude
    filter's position and velocity are the truth's ``position`` and ``velocity``."""
    n = est.nominal
    if _is_eskf(est.parameters):
        return (
            (n[P_AT], n[P_AT + 1], n[P_AT + 2]), (n[V_AT], n[V_AT + 1], n[V_AT + 2]),
            (n[Q_AT], n[Q_AT + 1], n[Q_AT + 2], n[Q_AT + 3]),
            (n[BG_AT], n[BG_AT + 1], n[BG_AT + 2]),
        )  # fmt: skip
    q, b = mekf.Q_AT, mekf.BG_AT
    return (position, velocity, (n[q], n[q + 1], n[q + 2], n[q + 3]), (n[b], n[b + 1], n[b + 2]))


@njit(cache=True, inline="always")
def controlled_state(est, position, velocity, previous):
    """The 12-state (layout.STATE_NAMES) the controllers fly on: the estimate's position,
    velocity and Euler angles (yaw continued from ``previous``, the last one), and the
    gyroscope's last sample less the estimated bias; an attitude filter's position and
    velocity are the true ``position`` and ``velocity``."""
    p, v, q, bias = _estimated(est, position, velocity)
    held = est.held
    phi, theta, psi = euler_from_quaternion(q[0], q[1], q[2], q[3])
    # The nearest turn to the last yaw: the controllers' yaw error must not jump by 2 pi.
    last = previous[layout.PSI]
    psi += 2.0 * math.pi * round((last - psi) / (2.0 * math.pi))
    return (
        p[0], p[1], p[2], v[0], v[1], v[2], phi, theta, psi,
        held[HELD_GYRO] - bias[0], held[HELD_GYRO + 1] - bias[1], held[HELD_GYRO + 2] - bias[2],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _navigation_error(est, position, velocity, quaternion):
    """The nine errors truth - estimate: position (m), velocity (m/s), attitude (the local
    rotation vector Log(q̂* ⊗ q), rad); NaN for the position and velocity of an attitude
    filter, which estimates neither."""
    n = est.nominal
    nan = math.nan
    _, _, q, _ = _estimated(est, position, velocity)
    dtheta = local_error(q, quaternion)
    if not _is_eskf(est.parameters):
        return (nan, nan, nan, nan, nan, nan, dtheta[0], dtheta[1], dtheta[2])
    return (
        position[0] - n[P_AT], position[1] - n[P_AT + 1], position[2] - n[P_AT + 2],
        velocity[0] - n[V_AT], velocity[1] - n[V_AT + 1], velocity[2] - n[V_AT + 2],
        dtheta[0], dtheta[1], dtheta[2],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _navigation_covariance(est, i, j):
    """Entry (i, j) of the covariance of the nine navigation errors: the ESKF's, an MEKF's
    attitude block, NaN for what a filter has none of."""
    block = est.parameters
    if _is_eskf(block):
        return est.P[i, j]
    a = N_NAVIGATION - 3
    if block[E.type] == ESTIMATOR_MAHONY or i < a or j < a:
        return math.nan
    return est.P[mekf.DTHETA + i - a, mekf.DTHETA + j - a]


@njit(cache=True, inline="always")
def _bias_std(est, i):
    """The standard deviation of bias estimate i (accelerometer 0-2, gyroscope 3-5)."""
    block = est.parameters
    if _is_eskf(block):
        return math.sqrt(est.P[DBA + i, DBA + i])
    if block[E.type] == ESTIMATOR_MAHONY or i < 3:
        return math.nan
    return math.sqrt(est.P[mekf.DBG + i - 3, mekf.DBG + i - 3])


@compiled_once()
def log_estimate(log, row, t, est, position, velocity, quaternion):
    """Row ``row`` of the estimate log: the estimate, its error against the truth and its
    covariance (:data:`ESTIMATE_COLUMNS`; NaN for what the estimator does not estimate)."""
    inline_in_llvm()
    n = est.nominal
    log[row, 0] = t
    if _is_eskf(est.parameters):
        for i in range(NOMINAL_SIZE):
            log[row, C_NOMINAL + i] = n[i]
    else:
        _, _, q, bias = _estimated(est, position, velocity)
        for i in range(NOMINAL_SIZE):
            log[row, C_NOMINAL + i] = math.nan
        for i in range(4):
            log[row, C_NOMINAL + Q_AT + i] = q[i]
        for i in range(3):
            log[row, C_NOMINAL + BG_AT + i] = bias[i]
    error = _navigation_error(est, position, velocity, quaternion)
    for i in range(N_NAVIGATION):
        log[row, C_ERROR + i] = error[i]
    c = C_COVARIANCE
    for i in range(N_NAVIGATION):
        for j in range(i + 1):
            log[row, c] = _navigation_covariance(est, i, j)
            c += 1
    for i in range(6):
        log[row, C_BIAS_STD + i] = _bias_std(est, i)


@njit(cache=True, inline="always")
def _nees(est, error):
    """eᵀ P⁻¹ e of the errors the estimator has a covariance of (the nine navigation errors
    for the ESKF, the attitude's for an MEKF, NaN for Mahony's), by a Cholesky factor L of P
    and the solve L z = e (|z|² = eᵀ P⁻¹ e), written in the filter's scratch."""
    block = est.parameters
    if block[E.type] == ESTIMATOR_MAHONY:
        return math.nan
    eskf = _is_eskf(block)
    lo = 0 if eskf else N_NAVIGATION - 3
    size = N_NAVIGATION - lo
    L, P = est.work, est.P
    at = 0 if eskf else mekf.DTHETA
    total = 0.0
    for i in range(size):
        for j in range(i + 1):
            s = P[at + i, at + j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if s <= 0.0:
                    return math.nan
                L[i, i] = math.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
        # z_i of the forward solve, once row i of L is known.
        z = error[lo + i]
        for m in range(i):
            z -= L[i, m] * L[size, m]
        z /= L[i, i]
        L[size, i] = z
        total += z * z
    return total


@compiled_once()
def score_estimate(est, position, velocity, quaternion):
    """Add this sample's errors and NEES to the flight's sums (:data:`SCORE_NAMES`)."""
    inline_in_llvm()
    error = _navigation_error(est, position, velocity, quaternion)
    score = est.score
    score[S_SAMPLES] += 1.0
    score[S_POSITION] += error[0] * error[0] + error[1] * error[1] + error[2] * error[2]
    score[S_VELOCITY] += error[3] * error[3] + error[4] * error[4] + error[5] * error[5]
    score[S_ATTITUDE] += error[6] * error[6] + error[7] * error[7] + error[8] * error[8]
    score[S_NEES] += _nees(est, error)


# A function of its own, like hold_imu, not inlined: inlined into the flight loop (by numba
# or by LLVM), their stores into the filter's arrays were lost (numba 0.68.1). It takes the
# arrays it needs, not the flight's bundles: numba passes a bundle as all its fields.
@njit(cache=True)
def estimate(k, t, h, g, truth, previous, est, sensors, readings, key, log):
    """The filter at IMU sample k and the state the controllers fly on (module docstring).

    Parameters
    ----------
    k, t, h, g : int, float, float, float
        The sample, its time (s), the plant step (s) and gravity (m/s²); the IMU samples at k.
    truth : tuple
        (position, velocity, quaternion) at k (m, m/s, body to Earth): the start at k = 0,
        the logged and scored error, and an attitude filter's position and velocity.
    previous : tuple of float
        The state the controllers flew on last (12).
    est : EstimatorArrays
        The filter; updated in place.
    sensors, readings : numpy.ndarray
        The flight's sensor block, and its sensor log, whose row ``(k // every) % rows``
        holds the readings of k.
    key : uint64
        The estimator's random stream (its initial error).
    log : numpy.ndarray
        The estimate log (rows, N_ESTIMATE_LOG); none for (0, N_ESTIMATE_LOG).
    """
    block = est.parameters
    steps = int(block[E.imu_decimation])
    row = reading_row(sensors, k, readings)
    position, velocity, quaternion = truth
    eskf = _is_eskf(block)
    if k == 0:
        start_estimate(position, velocity, quaternion, est, key)
    elif eskf:
        eskf_predict(est.nominal, est.P, est.work, est.held[HELD_ACCEL : HELD_ACCEL + 3],
                     est.held[HELD_GYRO : HELD_GYRO + 3], steps * h, _noise(block), g)  # fmt: skip
    else:
        step_attitude_filter(k, steps * h, est, sensors, readings, row)
    correct(k, est, sensors, readings, row)
    for i in range(3):
        est.held[HELD_GYRO + i] = readings[row, L_GYRO + i]
    if log.shape[0] > 0:
        log_estimate(log, k // steps, t, est, position, velocity, quaternion)
    score_estimate(est, position, velocity, quaternion)
    return controlled_state(est, position, velocity, previous)


@njit(cache=True)
def hold_imu(est, readings, row):
    """Keep the accelerometer's sample of row ``row`` for the next prediction."""
    for i in range(3):
        est.held[HELD_ACCEL + i] = readings[row, L_ACCEL + i]
