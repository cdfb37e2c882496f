"""The estimator inside the flight loop: what the controllers fly on when it is not the truth.

At each IMU sample k, before the controller runs, :func:`estimate` predicts the error-state
EKF (:mod:`quadsim.control.estimation.eskf`) from the last IMU sample to t_k with that
sample held, then corrects it with each aiding sensor that sampled at k (GPS position axis
by axis and velocity, motion-capture position and attitude, barometric altitude, the
magnetometer's field), in that order, and gives the controllers the estimate's state: its
position, velocity and Euler angles, and the gyroscope's latest sample less the estimated
bias. The accelerometer samples after the controller (it reads the specific force of the
inputs just set), and :func:`hold_imu` keeps that sample for the next prediction.

The filter's arrays are the flight's (:class:`EstimatorArrays`, in the
:class:`~quadsim.engine.inputs.FlightLog`); a single flight also logs the estimate, its
error against the truth and its covariance at each IMU sample (:data:`ESTIMATE_COLUMNS`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import normal_pair
from quadsim.control.estimation.config import E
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
from quadsim.control.estimation.parameters import EskfNoise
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


class EstimatorArrays(NamedTuple):
    """One vehicle's filter: its state, covariance, scratch, held IMU sample and block."""

    nominal: np.ndarray  #: (16,) the ESKF's nominal state (eskf.P_AT ...)
    P: np.ndarray  #: (15, 15) its error covariance
    work: np.ndarray  #: (25, 15) scratch (kalman.workspace)
    held: np.ndarray  #: (N_HELD,) the last IMU sample
    parameters: np.ndarray  #: the flight's estimator block (control.estimation.config.E)


@njit(cache=True)
def estimator_arrays(block):
    """Fresh arrays for one vehicle's filter of estimator block ``block``."""
    return EstimatorArrays(
        nominal=np.zeros(NOMINAL_SIZE), P=np.zeros((ERROR_SIZE, ERROR_SIZE)),
        work=np.zeros((ERROR_SIZE + WORK_EXTRA, ERROR_SIZE)), held=np.zeros(N_HELD),
        parameters=block,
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


@compiled_once()
def start_estimate(position, velocity, quaternion, est, key):
    """The filter at sample 0: the truth plus an error drawn from its initial covariance
    (draws 0 .. 4 of the estimator's stream ``key``), the biases' estimates at zero."""
    inline_in_llvm()
    block = est.parameters
    std = (block[E.initial_std], block[E.initial_std + 1], block[E.initial_std + 2],
           block[E.initial_std + 3], block[E.initial_std + 4])  # fmt: skip
    d = (normal_pair(key, 0), normal_pair(key, 1), normal_pair(key, 2), normal_pair(key, 3),
         normal_pair(key, 4))  # fmt: skip
    draws = (d[0][0], d[0][1], d[1][0], d[1][1], d[2][0], d[2][1], d[3][0], d[3][1], d[4][0])
    nominal, P = est.nominal, est.P
    for i in range(3):
        nominal[P_AT + i] = position[i] - std[0] * draws[i]
        nominal[V_AT + i] = velocity[i] - std[1] * draws[3 + i]
        nominal[BA_AT + i] = 0.0
        nominal[BG_AT + i] = 0.0
    # q_true = q̂ ⊗ Exp(δθ), so q̂ = q_true ⊗ Exp(-δθ).
    turn = rotation_vector_quaternion(-std[2] * draws[6], -std[2] * draws[7], -std[2] * draws[8])
    q = quaternion_product(quaternion, turn)
    for i in range(4):
        nominal[Q_AT + i] = q[i]
    P[:, :] = 0.0
    for i in range(ERROR_SIZE):
        s = std[i // 3]
        P[i, i] = s * s


@njit(cache=True, inline="always")
def _present(readings, row, column):
    return not math.isnan(readings[row, column])


@compiled_once()
def correct(k, est, sensors, readings, row):
    """Correct the filter with each aiding sensor that sampled at k (its reading in row
    ``row`` of ``readings``; NaN where it gave none, a dropout)."""
    inline_in_llvm()
    nominal, P, work, block = est.nominal, est.P, est.work, est.parameters
    r = readings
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
    if due(sensors, _MAG, k) and _present(r, row, L_MAG):
        eskf_correct_magnetometer(nominal, P, work, r[row, L_MAG : L_MAG + 3],
                                  block[E.field : E.field + 3], block[E.mag_std])  # fmt: skip


@njit(cache=True, inline="always")
def controlled_state(est, previous):
    """The 12-state (layout.STATE_NAMES) the controllers fly on: the estimate's position,
    velocity and Euler angles (yaw continued from ``previous``, the last one), and the
    gyroscope's last sample less the estimated bias."""
    n, held = est.nominal, est.held
    phi, theta, psi = euler_from_quaternion(n[Q_AT], n[Q_AT + 1], n[Q_AT + 2], n[Q_AT + 3])
    # The nearest turn to the last yaw: the controllers' yaw error must not jump by 2 pi.
    last = previous[layout.PSI]
    psi += 2.0 * math.pi * round((last - psi) / (2.0 * math.pi))
    return (
        n[P_AT], n[P_AT + 1], n[P_AT + 2], n[V_AT], n[V_AT + 1], n[V_AT + 2], phi, theta, psi,
        held[HELD_GYRO] - n[BG_AT], held[HELD_GYRO + 1] - n[BG_AT + 1],
        held[HELD_GYRO + 2] - n[BG_AT + 2],
    )  # fmt: skip


@compiled_once()
def log_estimate(log, row, t, est, position, velocity, quaternion):
    """Row ``row`` of the estimate log: the estimate, its error against the truth and its
    covariance (:data:`ESTIMATE_COLUMNS`)."""
    inline_in_llvm()
    n, P = est.nominal, est.P
    log[row, 0] = t
    for i in range(NOMINAL_SIZE):
        log[row, C_NOMINAL + i] = n[i]
    dtheta = local_error((n[Q_AT], n[Q_AT + 1], n[Q_AT + 2], n[Q_AT + 3]), quaternion)
    for i in range(3):
        log[row, C_ERROR + i] = position[i] - n[P_AT + i]
        log[row, C_ERROR + 3 + i] = velocity[i] - n[V_AT + i]
        log[row, C_ERROR + 6 + i] = dtheta[i]
    c = C_COVARIANCE
    for i in range(N_NAVIGATION):
        for j in range(i + 1):
            log[row, c] = P[i, j]
            c += 1
    for i in range(6):
        log[row, C_BIAS_STD + i] = math.sqrt(P[DBA + i, DBA + i])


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
        and the logged error.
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
    if k == 0:
        start_estimate(position, velocity, quaternion, est, key)
    else:
        eskf_predict(est.nominal, est.P, est.work, est.held[HELD_ACCEL : HELD_ACCEL + 3],
                     est.held[HELD_GYRO : HELD_GYRO + 3], steps * h, _noise(block), g)  # fmt: skip
    correct(k, est, sensors, readings, row)
    for i in range(3):
        est.held[HELD_GYRO + i] = readings[row, L_GYRO + i]
    if log.shape[0] > 0:
        log_estimate(log, k // steps, t, est, position, velocity, quaternion)
    return controlled_state(est, previous)


@njit(cache=True)
def hold_imu(est, readings, row):
    """Keep the accelerometer's sample of row ``row`` for the next prediction."""
    for i in range(3):
        est.held[HELD_ACCEL + i] = readings[row, L_ACCEL + i]
