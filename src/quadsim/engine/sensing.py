"""Sampling the onboard sensors inside the flight loop (models: :mod:`quadsim.physics.sensors`).

At a sample k the loop calls :func:`sense` once the controller has set the inputs held over
the next step: the accelerometer then reads the specific force of that step's start (the
plant derivative with those inputs), as a real IMU sampled at t_k would. Each fitted sensor
whose decimation divides k writes its reading into row k / every of the sensor log, where
``every`` is the greatest common divisor of the decimations; what did not sample stays NaN.
Sensors with a latency read the truth of ``delay`` samples before from a ring buffer of the
flight's recent truth.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import overload

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import stream_key
from quadsim.engine.plant import plant_context, plant_derivative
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
    SLOTS,
    STREAM,
    SWITCH_ON_STREAM,
    TRIAD_PAIRS,
    barometer_reading,
    gps_reading,
    gps_start,
    in_body,
    magnetometer_reading,
    mocap_reading,
    rangefinder_reading,
    specific_force_at,
    triad_reading,
    triad_start,
)

#: Columns of the truth ring buffer: position (3), velocity (3), quaternion (4).
H_POSITION, H_VELOCITY, H_QUATERNION, N_HISTORY = 0, 3, 6, 10
_IMU, _BARO, _MAG = SLOTS["imu"], SLOTS["barometer"], SLOTS["magnetometer"]
_GPS, _MOCAP, _RANGE = SLOTS["gps"], SLOTS["mocap"], SLOTS["rangefinder"]
#: The sensors' streams in sensor_keys' order (numba reads no dictionary).
_STREAMS = tuple(STREAM[name] for name in ("imu", "barometer", "magnetometer", "gps", "mocap",
                                           "rangefinder"))  # fmt: skip


@njit(cache=True, inline="always")
def sensor_keys(seed):
    """The streams of the sensors (imu, barometer, magnetometer, GPS, mocap, rangefinder)
    and the one of what they draw at switch-on, for the flight's sensor ``seed``."""
    return (
        stream_key(seed, _STREAMS[0]), stream_key(seed, _STREAMS[1]),
        stream_key(seed, _STREAMS[2]), stream_key(seed, _STREAMS[3]),
        stream_key(seed, _STREAMS[4]), stream_key(seed, _STREAMS[5]),
        stream_key(seed, SWITCH_ON_STREAM),
    )  # fmt: skip


@njit(cache=True, inline="always")
def _due(block, slot, k):
    """Whether the sensor at ``slot`` is fitted and samples at k."""
    return block[slot + FITTED] != 0.0 and k % int(block[slot + DECIMATION]) == 0


@compiled_once()
def start_sensors(block, keys):
    """The sensors' state at sample 0 (:data:`quadsim.physics.sensors.N_SENSOR_STATE`)."""
    inline_in_llvm()
    on = keys[6]
    accel = triad_start(block, ACCEL, on, 0)
    gyro = triad_start(block, GYRO, on, 3)
    gps = gps_start(block, keys[3])
    return accel + gyro + (0.0, math.nan) + gps


@njit(cache=True, inline="always")
def _truth_quaternion(x, observed):
    """The attitude quaternion (scalar first, body to Earth) of either body."""
    if len(x) == layout.N_EULER_PLANT:
        return quaternion_from_euler(observed[layout.PHI], observed[layout.THETA],
                                     observed[layout.PSI])  # fmt: skip
    return x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ]


@njit(cache=True, inline="always")
def _angular_acceleration(x, derivative):
    """ω̇ (rad/s², body) from the plant derivative of either body."""
    if len(x) == layout.N_EULER_PLANT:
        return derivative[layout.P], derivative[layout.Q], derivative[layout.R]
    return derivative[layout.QP_P], derivative[layout.QP_Q], derivative[layout.QP_R]


@compiled_once()
def sense(k, t, h, x, observed, command, wind, plant, state, block, keys, log, history):
    """Sample every sensor due at sample ``k`` into the sensor log; the sensors' next state.

    Parameters
    ----------
    k, t, h : int, float, float
        The sample, its time (s) and the plant step (s).
    x, observed : tuple of float
        The plant state and its Euler-angle state at k.
    command, wind : tuple of float
        The inputs and rotor commands held over the next step, and the wind (m/s).
    plant : quadsim.engine.plant.PlantStep
        The vehicle.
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
    quaternion = _truth_quaternion(x, observed)
    if history.shape[0] > 1:
        slot = k % history.shape[0]
        for i in range(3):
            history[slot, H_POSITION + i] = position[i]
            history[slot, H_VELOCITY + i] = velocity[i]
        for i in range(4):
            history[slot, H_QUATERNION + i] = quaternion[i]
    if k % every != 0:
        return state
    row = k // every
    log[row, 0] = t
    to_body = rotation_earth_to_body(observed[layout.PHI], observed[layout.THETA],
                                     observed[layout.PSI])  # fmt: skip
    accel_state = state[S_ACCEL:S_GYRO]
    gyro_state = state[S_GYRO:S_BARO]
    baro_state = state[S_BARO:S_GPS]
    gps_error = state[S_GPS:N_SENSOR_STATE]
    if _due(block, _IMU, k):
        dt = h * block[_IMU + DECIMATION]
        j = k // int(block[_IMU + DECIMATION])
        derivative = plant_derivative(x, t, plant_context(command, wind, plant))
        g = plant.par[layout.PAR_G]
        earth = (derivative[layout.VX], derivative[layout.VY], derivative[layout.VZ] + g)
        rates = (observed[layout.P], observed[layout.Q], observed[layout.R])
        arm = (block[IMU.lever_arm], block[IMU.lever_arm + 1], block[IMU.lever_arm + 2])
        force = specific_force_at(in_body(to_body, earth), rates,
                                  _angular_acceleration(x, derivative), arm)  # fmt: skip
        cutoff = block[IMU.cutoff]
        base = 2 * TRIAD_PAIRS * j
        accel, accel_state = triad_reading(force, accel_state, block, ACCEL, dt, cutoff,
                                           keys[0], base)  # fmt: skip
        gyro, gyro_state = triad_reading(rates, gyro_state, block, GYRO, dt, cutoff, keys[0],
                                         base + TRIAD_PAIRS)  # fmt: skip
        for i in range(3):
            log[row, L_ACCEL + i] = accel[i]
            log[row, L_GYRO + i] = gyro[i]
    if _due(block, _BARO, k):
        dt = h * block[_BARO + DECIMATION]
        j = k // int(block[_BARO + DECIMATION])
        log[row, L_BARO], baro_state = barometer_reading(position[2], baro_state, block, dt,
                                                         keys[1], j)  # fmt: skip
    if _due(block, _MAG, k):
        mag = magnetometer_reading(to_body, block, keys[2], k // int(block[_MAG + DECIMATION]))
        for i in range(3):
            log[row, L_MAG + i] = mag[i]
    if _due(block, _GPS, k):
        dt = h * block[_GPS + DECIMATION]
        late = _late(history, k, int(block[_GPS + DELAY]), position, velocity, quaternion)
        p, v, gps_error = gps_reading(late[0], late[1], gps_error, block, dt, keys[3],
                                      k // int(block[_GPS + DECIMATION]))  # fmt: skip
        for i in range(3):
            log[row, L_GPS + i] = p[i]
            log[row, L_GPS_V + i] = v[i]
    if _due(block, _MOCAP, k):
        late = _late(history, k, int(block[_MOCAP + DELAY]), position, velocity, quaternion)
        p, q = mocap_reading(late[0], late[2], block, keys[4],
                             k // int(block[_MOCAP + DECIMATION]))  # fmt: skip
        for i in range(3):
            log[row, L_MOCAP + i] = p[i]
        for i in range(4):
            log[row, L_MOCAP_Q + i] = q[i]
    if _due(block, _RANGE, k):
        log[row, L_RANGE] = rangefinder_reading(position[2], to_body, block, keys[5],
                                                k // int(block[_RANGE + DECIMATION]))  # fmt: skip
    return accel_state + gyro_state + baro_state + gps_error


def sensors_at(general, k, t, h, x, observed, command, wind, plant, state, setup, out):
    """The flight loop's sensors at sample ``k``: :func:`sense` when the flight fits sensors
    and logs their readings (started at sample 0), else ``state`` unchanged.

    ``general`` is the loop's tag: the seed's loop (tag 0) compiles none of it, so that the
    sensors cost its first run nothing. ``setup`` is the flight's
    :class:`~quadsim.engine.kernels.FlightSetup`, ``out`` its
    :class:`~quadsim.engine.inputs.FlightLog`; the rest as for :func:`sense`.
    """
    if len(general) == 0 or not setup.sensing or out.readings.shape[0] == 0:
        return state
    if k == 0:
        state = start_sensors(out.sensor_parameters, setup.sensor_keys)
    return sense(k, t, h, x, observed, command, wind, plant, state, out.sensor_parameters,
                 setup.sensor_keys, out.readings, out.history)  # fmt: skip


@overload(sensors_at, inline="always")
def _sensors_at(general, k, t, h, x, observed, command, wind, plant, state, setup, out):
    if len(general) == 0:
        return lambda general, k, t, h, x, observed, command, wind, plant, state, setup, out: state

    # The same as the Python function (which runs with the JIT off), compiled.
    return sensors_at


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
NO_SENSOR_KEYS = (np.uint64(0),) * 7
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
