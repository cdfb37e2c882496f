"""Sampling the onboard sensors inside the flight loop (models: :mod:`quadsim.physics.sensors`).

At a sample k the loop calls :func:`sense` before the controller runs (every sensor but the
accelerometer reads the state alone, so that an estimator can correct with them before the
controller flies on its estimate), then :func:`sense_accelerometer` once the controller has
set the inputs held over the next step: the accelerometer reads the specific force of that
step's start (the plant derivative with those inputs), as a real IMU sampled at t_k would.
Each fitted sensor whose decimation divides k writes its reading into row k / every of the
sensor log, where ``every`` is the greatest common divisor of the decimations; what did not
sample stays NaN. A loop that keeps no log passes a one-row log, which every sample
overwrites (row k / every modulo its rows). Sensors with a latency read the truth of
``delay`` samples before from a ring buffer of the flight's recent truth. The accelerometer's
vibration from the rotors (docs/sensors.md) turns with the rotors' angles, which the sensors'
state carries from sample to sample.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import stream_key
from quadsim.engine.plant import plant_context, plant_derivative, rotors_of
from quadsim.physics.actuators import mix
from quadsim.physics.dynamics import quaternion_from_euler, rotation_earth_to_body
from quadsim.physics.sensors import (
    ACCEL,
    DECIMATION,
    DELAY,
    EVERY,
    FITTED,
    GYRO,
    IMU,
    L_ACCEL,
    L_BARO,
    L_GPS,
    L_GPS_V,
    L_GYRO,
    L_MAG,
    L_MOCAP,
    L_MOCAP_Q,
    L_RANGE,
    N_SENSOR_STATE,
    S_ACCEL,
    S_BARO,
    S_GPS,
    S_GYRO,
    S_ROTOR,
    S_SHARE,
    SLOTS,
    STREAM,
    SWITCH_ON_STREAM,
    TRIAD_PAIRS,
    advance_rotors,
    barometer_reading,
    gps_reading,
    gps_start,
    in_body,
    magnetometer_reading,
    mocap_reading,
    rangefinder_reading,
    rotor_vibration,
    specific_force_at,
    triad_reading,
    triad_start,
    vibrates,
)

#: Columns of the truth ring buffer: position (3), velocity (3), quaternion (4).
H_POSITION, H_VELOCITY, H_QUATERNION, N_HISTORY = 0, 3, 6, 10
_IMU, _BARO, _MAG = SLOTS["imu"], SLOTS["barometer"], SLOTS["magnetometer"]
_GPS, _MOCAP, _RANGE = SLOTS["gps"], SLOTS["mocap"], SLOTS["rangefinder"]
#: The sensors' streams in sensor_keys' order (numba reads no dictionary).
_STREAMS = tuple(STREAM[name] for name in ("imu", "barometer", "magnetometer", "gps", "mocap",
                                           "rangefinder"))  # fmt: skip
#: The estimator's stream (its initial error), after the sensors' switch-on stream, and its
#: place in :func:`sensor_keys`.
ESTIMATOR_STREAM = SWITCH_ON_STREAM + 1
ESTIMATOR_KEY = 7


@njit(cache=True, inline="always")
def sensor_keys(seed):
    """The streams of the sensors (imu, barometer, magnetometer, GPS, mocap, rangefinder),
    the one of what they draw at switch-on and the estimator's, for the flight's sensor
    ``seed``."""
    return (
        stream_key(seed, _STREAMS[0]), stream_key(seed, _STREAMS[1]),
        stream_key(seed, _STREAMS[2]), stream_key(seed, _STREAMS[3]),
        stream_key(seed, _STREAMS[4]), stream_key(seed, _STREAMS[5]),
        stream_key(seed, SWITCH_ON_STREAM), stream_key(seed, ESTIMATOR_STREAM),
    )  # fmt: skip


@njit(cache=True, inline="always")
def due(block, slot, k):
    """Whether the sensor at ``slot`` is fitted and samples at k."""
    return block[slot + FITTED] != 0.0 and k % int(block[slot + DECIMATION]) == 0


@njit(cache=True, inline="always")
def reading_row(block, k, log):
    """The sensor log's row of sample k (a multiple of the block's ``EVERY``): k / every,
    modulo the log's rows (a loop that keeps no log overwrites one row)."""
    return (k // int(block[EVERY])) % log.shape[0]


@compiled_once()
def start_sensors(block, keys):
    """The sensors' state at sample 0 (:data:`quadsim.physics.sensors.N_SENSOR_STATE`); the
    rotors' angles start at 0, and no rotor has turned yet (their shares 0)."""
    inline_in_llvm()
    on = keys[6]
    accel = triad_start(block, ACCEL, on, 0)
    gyro = triad_start(block, GYRO, on, 3)
    gps = gps_start(block, keys[3])
    rotors = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # angles, shares
    return accel + gyro + (0.0, math.nan) + gps + rotors


@njit(cache=True, inline="always")
def truth_quaternion(x, observed):
    """The attitude quaternion (scalar first, body to Earth) of either body."""
    if len(x) == layout.N_EULER_PLANT:
        return quaternion_from_euler(observed[layout.PHI], observed[layout.THETA],
                                     observed[layout.PSI])  # fmt: skip
    return x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ]


@njit(cache=True, inline="always")
def navigation_truth(x, observed):
    """(position, velocity, quaternion) of the plant state ``x`` (m, m/s, body to Earth):
    what an estimator starts from and is scored against."""
    return (
        (x[layout.X], x[layout.Y], x[layout.Z]),
        (x[layout.VX], x[layout.VY], x[layout.VZ]),
        truth_quaternion(x, observed),
    )


@njit(cache=True, inline="always")
def _angular_acceleration(x, derivative):
    """ω̇ (rad/s², body) from the plant derivative of either body."""
    if len(x) == layout.N_EULER_PLANT:
        return derivative[layout.P], derivative[layout.Q], derivative[layout.R]
    return derivative[layout.QP_P], derivative[layout.QP_Q], derivative[layout.QP_R]


@compiled_once()
def sense(k, t, h, x, observed, state, block, keys, log, history):
    """Sample every sensor due at sample ``k`` but the accelerometer into the sensor log;
    the sensors' next state.

    Parameters
    ----------
    k, t, h : int, float, float
        The sample, its time (s) and the plant step (s).
    x, observed : tuple of float
        The plant state and its Euler-angle state at k.
    state : tuple of float
        The sensors' state.
    block : numpy.ndarray
        The flight's sensor block (:mod:`quadsim.physics.sensors`).
    keys : tuple of uint64
        :func:`sensor_keys` of the flight.
    log, history : numpy.ndarray
        The sensor log (rows, N_SENSOR_LOG) and the truth ring buffer (rows, N_HISTORY).
    """
    inline_in_llvm()
    every = int(block[EVERY])
    position = (x[layout.X], x[layout.Y], x[layout.Z])
    velocity = (x[layout.VX], x[layout.VY], x[layout.VZ])
    quaternion = truth_quaternion(x, observed)
    if history.shape[0] > 1:
        slot = k % history.shape[0]
        for i in range(3):
            history[slot, H_POSITION + i] = position[i]
            history[slot, H_VELOCITY + i] = velocity[i]
        for i in range(4):
            history[slot, H_QUATERNION + i] = quaternion[i]
    if k % every != 0:
        return state
    row = reading_row(block, k, log)
    log[row, 0] = t
    to_body = rotation_earth_to_body(observed[layout.PHI], observed[layout.THETA],
                                     observed[layout.PSI])  # fmt: skip
    accel_state = state[S_ACCEL:S_GYRO]
    gyro_state = state[S_GYRO:S_BARO]
    baro_state = state[S_BARO:S_GPS]
    gps_error = state[S_GPS:S_ROTOR]
    rotor_angles = state[S_ROTOR:S_SHARE]
    rotor_shares = state[S_SHARE:N_SENSOR_STATE]
    if due(block, _IMU, k):
        dt = h * block[_IMU + DECIMATION]
        base = 2 * TRIAD_PAIRS * (k // int(block[_IMU + DECIMATION]))
        rates = (observed[layout.P], observed[layout.Q], observed[layout.R])
        # Before the controller sets this step's rotors: their shares over the last interval.
        if vibrates(block, GYRO):
            shake = rotor_vibration(block, GYRO, rotor_angles, rotor_shares)
            rates = (rates[0] + shake[0], rates[1] + shake[1], rates[2] + shake[2])
        gyro, gyro_state = triad_reading(rates, gyro_state, block, GYRO, dt, block[IMU.cutoff],
                                         keys[0], base + TRIAD_PAIRS)  # fmt: skip
        for i in range(3):
            log[row, L_GYRO + i] = gyro[i]
    if due(block, _BARO, k):
        dt = h * block[_BARO + DECIMATION]
        j = k // int(block[_BARO + DECIMATION])
        log[row, L_BARO], baro_state = barometer_reading(position[2], baro_state, block, dt,
                                                         keys[1], j)  # fmt: skip
    if due(block, _MAG, k):
        mag = magnetometer_reading(to_body, block, keys[2], k // int(block[_MAG + DECIMATION]))
        for i in range(3):
            log[row, L_MAG + i] = mag[i]
    if due(block, _GPS, k):
        dt = h * block[_GPS + DECIMATION]
        late = _late(history, k, int(block[_GPS + DELAY]), position, velocity, quaternion)
        p, v, gps_error = gps_reading(late[0], late[1], gps_error, block, dt, keys[3],
                                      k // int(block[_GPS + DECIMATION]))  # fmt: skip
        for i in range(3):
            log[row, L_GPS + i] = p[i]
            log[row, L_GPS_V + i] = v[i]
    if due(block, _MOCAP, k):
        late = _late(history, k, int(block[_MOCAP + DELAY]), position, velocity, quaternion)
        p, q = mocap_reading(late[0], late[2], block, keys[4],
                             k // int(block[_MOCAP + DECIMATION]))  # fmt: skip
        for i in range(3):
            log[row, L_MOCAP + i] = p[i]
        for i in range(4):
            log[row, L_MOCAP_Q + i] = q[i]
    if due(block, _RANGE, k):
        log[row, L_RANGE] = rangefinder_reading(position[2], to_body, block, keys[5],
                                                k // int(block[_RANGE + DECIMATION]))  # fmt: skip
    return accel_state + gyro_state + baro_state + gps_error + rotor_angles + rotor_shares


@njit(cache=True, inline="always")
def held_rotor_speeds(x, command, options, mixer_inv):
    """The rotors' speeds w_i (rad/s) and their squares over the step from the sample: the
    plant's rotor states with the ``rotors`` actuator; with the seed's ideal one, the speeds
    its inputs U = ``command[:4]`` need, w_i² = max((M⁻¹ U)_i, 0)."""
    if options[layout.OPT_ACTUATOR] == layout.ACTUATOR_ROTORS:
        w = rotors_of(x)
        return w, (w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3])
    sq = mix(mixer_inv, (command[0], command[1], command[2], command[3]))
    sq = (max(sq[0], 0.0), max(sq[1], 0.0), max(sq[2], 0.0), max(sq[3], 0.0))
    return (math.sqrt(sq[0]), math.sqrt(sq[1]), math.sqrt(sq[2]), math.sqrt(sq[3])), sq


@compiled_once()
def sense_accelerometer(k, t, h, x, observed, command, wind, plant, mixer_inv, state, block,
                        keys, log):  # fmt: skip
    """Sample the accelerometer if it is due at ``k``, with the inputs and rotor commands
    ``command`` and the wind (m/s) held over the next step; the sensors' next state (the
    rest as for :func:`sense`).

    With a ``vibration``, the rotors' line :func:`~quadsim.physics.sensors.rotor_vibration`
    adds to the specific force before the accelerometer's errors, with the rotors' speeds of
    :func:`held_rotor_speeds` (``mixer_inv`` the inverse of the allocation matrix M, row by
    row, for the ideal actuator's) and their angles from the state, which then turn by
    w_i Δt to the next sample; their shares are kept for the gyroscope's next sample. Without
    a vibration on either triad, the angles stay 0 and the readings are as before.
    """
    inline_in_llvm()
    if not due(block, _IMU, k):
        return state
    row = reading_row(block, k, log)
    dt = h * block[_IMU + DECIMATION]
    base = 2 * TRIAD_PAIRS * (k // int(block[_IMU + DECIMATION]))
    derivative = plant_derivative(x, t, plant_context(command, wind, plant))
    g = plant.par[layout.PAR_G]
    earth = (derivative[layout.VX], derivative[layout.VY], derivative[layout.VZ] + g)
    rates = (observed[layout.P], observed[layout.Q], observed[layout.R])
    to_body = rotation_earth_to_body(observed[layout.PHI], observed[layout.THETA],
                                     observed[layout.PSI])  # fmt: skip
    arm = (block[IMU.lever_arm], block[IMU.lever_arm + 1], block[IMU.lever_arm + 2])
    force = specific_force_at(in_body(to_body, earth), rates,
                              _angular_acceleration(x, derivative), arm)  # fmt: skip
    angles, shares = state[S_ROTOR:S_SHARE], state[S_SHARE:N_SENSOR_STATE]
    # Tested, not added as zeros: f + 0.0 turns a -0.0 into 0.0, and the readings would change.
    if vibrates(block, ACCEL) or vibrates(block, GYRO):
        speeds, squares = held_rotor_speeds(x, command, plant.options, mixer_inv)
        # b w_i² / (m g): w_hover² = m g / (4 b), so a hover's rotors give a quarter each.
        per_share = plant.par[layout.PAR_B] / (plant.par[layout.PAR_MASS] * g)
        shares = (squares[0] * per_share, squares[1] * per_share, squares[2] * per_share,
                  squares[3] * per_share)  # fmt: skip
        if vibrates(block, ACCEL):
            shake = rotor_vibration(block, ACCEL, angles, shares)
            force = (force[0] + shake[0], force[1] + shake[1], force[2] + shake[2])
        angles = advance_rotors(angles, speeds, dt)
    accel, accel_state = triad_reading(force, state[S_ACCEL:S_GYRO], block, ACCEL, dt,
                                       block[IMU.cutoff], keys[0], base)  # fmt: skip
    for i in range(3):
        log[row, L_ACCEL + i] = accel[i]
    return accel_state + state[S_GYRO:S_ROTOR] + angles + shares


@njit(cache=True, inline="always")
def _late(history, k, delay, position, velocity, quaternion):
    """The truth (position, velocity, quaternion) of sample max(k - delay, 0)."""
    if delay == 0:
        return position, velocity, quaternion
    i = max(k - delay, 0) % history.shape[0]
    h = history
    return (
        (h[i, H_POSITION], h[i, H_POSITION + 1], h[i, H_POSITION + 2]),
        (h[i, H_VELOCITY], h[i, H_VELOCITY + 1], h[i, H_VELOCITY + 2]),
        (h[i, H_QUATERNION], h[i, H_QUATERNION + 1], h[i, H_QUATERNION + 2],
         h[i, H_QUATERNION + 3]),
    )  # fmt: skip


#: The keys of a flight that samples no sensors.
NO_SENSOR_KEYS = (np.uint64(0),) * 8
#: The sensors' state before any is started (the loops that do not sample them carry it).
NO_SENSOR_STATE = (0.0,) * N_SENSOR_STATE


@njit(cache=True)
def record_imu(block, seed, force, rates, dt, out):
    """Samples of an IMU held still (a bench test): ``out`` (n, 6) gets the accelerometer's and
    the gyroscope's readings of the constant ``force`` (m/s², body) and ``rates`` (rad/s), one
    row per sample of interval ``dt`` (s), from the same models and streams (of ``seed``) as
    in flight."""
    keys = sensor_keys(seed)
    state = start_sensors(block, keys)
    accel_state, gyro_state = state[S_ACCEL:S_GYRO], state[S_GYRO:S_BARO]
    cutoff = block[IMU.cutoff]
    for j in range(out.shape[0]):
        base = 2 * TRIAD_PAIRS * j
        accel, accel_state = triad_reading(force, accel_state, block, ACCEL, dt, cutoff,
                                           keys[0], base)  # fmt: skip
        gyro, gyro_state = triad_reading(rates, gyro_state, block, GYRO, dt, cutoff, keys[0],
                                         base + TRIAD_PAIRS)  # fmt: skip
        for i in range(3):
            out[j, i] = accel[i]
            out[j, 3 + i] = gyro[i]


def stationary_imu(imu, duration: float, seed: int = 0, g: float = 9.81,
                   rates=(0.0, 0.0, 0.0)) -> np.ndarray:  # fmt: skip
    """The readings of ``imu`` (a :class:`~quadsim.physics.sensor_config.Imu`) held level and
    still for ``duration`` seconds at its rate: (n, 6) accelerometer x, y, z (m/s²; it reads
    +g along z) and gyroscope x, y, z (rad/s), with the flight's noise streams of ``seed``.

    The check of a sensor's specification the way a lab makes it: record it still, compute
    its Allan deviation (:func:`quadsim.analysis.allan.allan_deviation`).
    """
    from quadsim.physics.sensors import sensor_block

    n = round(duration * imu.rate)
    if n < 1 or n > 10**9:
        raise ValueError(
            f"duration: {duration!r} s at {imu.rate:g} Hz is {n} samples; give 1 to 1e9"
        )
    block = sensor_block({"imu": imu}, 1.0 / imu.rate)
    out = np.empty((n, 6))
    record_imu(block, np.int64(seed), (0.0, 0.0, float(g)),
               tuple(float(r) for r in rates), 1.0 / imu.rate, out)  # fmt: skip
    return out
