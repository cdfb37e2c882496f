"""Compiled models of the onboard sensors: one pure function per sensor.

Each model maps the truth at a sample (and the sensor's own state: its biases, filters)
to a reading and the sensor's next state, with its noise drawn from its own counter-based
stream (:mod:`quadsim._jit.rng`): the draws of sample j are counters ``DRAWS * j + i``, so a
reading is a pure function of (seed, sensor, j) and batches repeat single flights. The
parameters come from the flight's sensor block, a float array in which each sensor of
:data:`quadsim.physics.sensor_config.SENSORS` has its slot (:data:`SLOTS`): whether it is
fitted, its decimation and latency in plant steps, then its record's declared block.

Definitions (docs/sensors.md): a white-noise density N gives samples of std N √f_s; a
random walk K moves the bias by K √Δt per sample; the bias instability B is a first-order
Gauss–Markov bias of correlation time T_c and steady std 0.664 B / :data:`GM_PEAK`, whose
Allan deviation peaks at 0.664 B, the floor IEEE 952 gives a bias instability B
(:data:`quadsim.physics.sensor_config.BIAS_FLOOR`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import normal_pair
from quadsim._util.declare import block_of, pack
from quadsim.physics.dynamics import quaternion_product, rotation_vector_quaternion
from quadsim.physics.sensor_config import (
    BIAS_FLOOR,
    SENSORS,
    Accelerometer,
    Barometer,
    Gps,
    Gyroscope,
    Imu,
    Magnetometer,
    MotionCapture,
    Rangefinder,
)


def _gm_allan_peak() -> float:
    """max over x = τ / T_c of the Allan deviation of a unit Gauss–Markov process,
    sqrt((2x - 3 + 4 e^-x - e^-2x) / x^2) (IEEE Std 952-1997, annex C; derived in
    docs/sensors.md), by golden-section search on [0.5, 5]."""

    def deviation(x: float) -> float:
        return math.sqrt((2 * x - 3 + 4 * math.exp(-x) - math.exp(-2 * x)) / (x * x))

    low, high = 0.5, 5.0
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(100):
        a, b = high - ratio * (high - low), low + ratio * (high - low)
        if deviation(a) > deviation(b):
            high = b
        else:
            low = a
    return deviation(0.5 * (low + high))


#: The peak of a unit Gauss–Markov process's Allan deviation (≈ 0.6174, at τ ≈ 1.89 T_c).
GM_PEAK = _gm_allan_peak()

# --- The flight's sensor block ------------------------------------------------------------
#: The block's first entry: plant steps between rows of the sensor log (the greatest common
#: divisor of the fitted sensors' decimations), 0 if no sensor is fitted.
EVERY = 0
#: Per sensor, before its record's block: fitted (1.0) or not, plant steps per sample, age
#: of the truth it reports (plant steps).
FITTED, DECIMATION, DELAY, HEADER = 0, 1, 2, 3


def _slots() -> dict:
    start, slots = 1, {}
    for name, record in SENSORS:
        slots[name] = start
        start += HEADER + block_of(record).size
    return slots, start


#: Where each sensor's slot starts in the flight's sensor block, and the block's length.
SLOTS, N_SENSOR_BLOCK = _slots()
IMU = block_of(Imu).at(SLOTS["imu"] + HEADER)
ACCEL = block_of(Accelerometer).at(SLOTS["imu"] + HEADER + block_of(Imu)["accelerometer"])
GYRO = block_of(Gyroscope).at(SLOTS["imu"] + HEADER + block_of(Imu)["gyroscope"])
BARO = block_of(Barometer).at(SLOTS["barometer"] + HEADER)
MAG = block_of(Magnetometer).at(SLOTS["magnetometer"] + HEADER)
GPS = block_of(Gps).at(SLOTS["gps"] + HEADER)
MOCAP = block_of(MotionCapture).at(SLOTS["mocap"] + HEADER)
RANGE = block_of(Rangefinder).at(SLOTS["rangefinder"] + HEADER)


def steps_of(name: str, seconds: float, dt: float) -> int:
    """``seconds`` as a whole number of plant steps of ``dt`` (s), else a ValueError naming
    ``name``."""
    steps = round(seconds / dt)
    if steps < 1 or abs(steps * dt - seconds) > 1e-9 * max(seconds, dt):
        raise ValueError(
            f"{name}: {1.0 / seconds:g} Hz is not a whole number of plant steps of "
            f"dt = {dt:g} s (a rate of 1 / (k dt) is: {1.0 / dt:g}, {0.5 / dt:g}, ... Hz)"
        )
    return steps


def sensor_block(fitted: dict, dt: float) -> np.ndarray:
    """The flight's sensor block for the sensors ``fitted`` (key -> record) at plant step dt.

    Raises
    ------
    ValueError
        For a rate that is not a whole number of plant steps; the message names its key.
    """
    block = np.zeros(N_SENSOR_BLOCK)
    decimations = []
    for name, record in fitted.items():
        slot = SLOTS[name]
        decimation = steps_of(f"sensors.{name}.rate", 1.0 / record.rate, dt)
        decimations.append(decimation)
        block[slot + FITTED] = 1.0
        block[slot + DECIMATION] = decimation
        block[slot + DELAY] = round(getattr(record, "latency", 0.0) / dt)
        values = pack(record)
        block[slot + HEADER : slot + HEADER + len(values)] = values
    block[EVERY] = math.gcd(*decimations) if decimations else 0
    return block


def reading_columns(block: np.ndarray) -> dict:
    """The sensor log's columns that the fitted sensors of ``block`` fill: name (``accel_x``,
    ``baro_z``, ``range``, ...) -> column, time (``t``) first."""
    columns = {"t": 0}
    for name, axes, _ in READINGS:
        if block[SLOTS[READING_SENSOR[name]] + FITTED]:
            for i, axis in enumerate(axes):
                columns[f"{name}_{axis}" if axis else name] = READING_COLUMN[name] + i
    return columns


def log_every(fitted: dict, dt: float) -> int:
    """Plant steps between the sensor log's rows for the sensors ``fitted`` at step ``dt``
    (0 if none), their rates rounded to whole steps: for sizing the log before
    :func:`sensor_block` checks the rates."""
    return math.gcd(*(max(1, round(1.0 / (record.rate * dt))) for record in fitted.values()))


def sensor_rows(block: np.ndarray, n: int) -> int:
    """Rows of the sensor log of a flight of ``n`` samples (0 if no sensor is fitted)."""
    every = int(block[EVERY])
    return 0 if every == 0 else -(-n // every)


def history_rows(block: np.ndarray) -> int:
    """Rows of the truth ring buffer that the late sensors of ``block`` read (1 if none)."""
    delays = [block[slot + DELAY] for slot in SLOTS.values() if block[slot + FITTED]]
    return int(max(delays, default=0)) + 1


# --- The sensors' state ---------------------------------------------------------------
#: A triad's state: Gauss–Markov bias (3), random-walk bias (3), low-pass output (3, NaN
#: before the first sample), constant switch-on bias (3).
N_TRIAD_STATE = 12
#: The whole state: accelerometer, gyroscope, barometer (bias, lag output), GPS error (3),
#: the rotors' angles (4, rad) that the IMU's vibration turns with, and their shares of the
#: hover's thrust over the last IMU interval (4, :func:`rotor_vibration`).
S_ACCEL, S_GYRO, S_BARO, S_GPS, S_ROTOR, S_SHARE, N_SENSOR_STATE = 0, 12, 24, 26, 29, 33, 37

# --- The readings, in the sensor log's columns ------------------------------------------
#: Column of each reading (after the time in column 0); NaN where a sensor did not sample.
READINGS = (
    ("accel", ("x", "y", "z"), "m/s²"),
    ("gyro", ("x", "y", "z"), "rad/s"),
    ("baro", ("z",), "m"),
    ("mag", ("x", "y", "z"), "µT"),
    ("gps", ("x", "y", "z"), "m"),
    ("gps_v", ("x", "y", "z"), "m/s"),
    ("mocap", ("x", "y", "z"), "m"),
    ("mocap_q", ("w", "x", "y", "z"), "-"),
    ("range", ("",), "m"),
)
#: Which sensor writes each reading.
READING_SENSOR = {"accel": "imu", "gyro": "imu", "baro": "barometer", "mag": "magnetometer",
                  "gps": "gps", "gps_v": "gps", "mocap": "mocap", "mocap_q": "mocap",
                  "range": "rangefinder"}  # fmt: skip


def _columns() -> dict:
    start, columns = 1, {}
    for name, axes, _ in READINGS:
        columns[name] = start
        start += len(axes)
    return columns, start


#: Column of each reading's first axis, and the sensor log's width (time first).
READING_COLUMN, N_SENSOR_LOG = _columns()
L_ACCEL, L_GYRO, L_BARO = READING_COLUMN["accel"], READING_COLUMN["gyro"], READING_COLUMN["baro"]
L_MAG, L_GPS, L_GPS_V = READING_COLUMN["mag"], READING_COLUMN["gps"], READING_COLUMN["gps_v"]
L_MOCAP, L_MOCAP_Q = READING_COLUMN["mocap"], READING_COLUMN["mocap_q"]
L_RANGE = READING_COLUMN["range"]
#: Streams of the sensors' noise (0 is the turbulence's, 1 the state noise's, [sensors]).
STREAM = {name: 2 + i for i, (name, _) in enumerate(SENSORS)}
#: A second stream per sensor for what is drawn once at switch-on.
SWITCH_ON_STREAM = 2 + len(SENSORS)


# --- Models -----------------------------------------------------------------------------
@njit(cache=True, inline="always")
def cross(a, b):
    """a × b of two 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def in_body(earth_to_body, v):
    """R_e^b v: an Earth-frame vector in body axes (the matrix row by row, eq. (13))."""
    e = earth_to_body
    return (
        e[0][0] * v[0] + e[0][1] * v[1] + e[0][2] * v[2],
        e[1][0] * v[0] + e[1][1] * v[1] + e[1][2] * v[2],
        e[2][0] * v[0] + e[2][1] * v[1] + e[2][2] * v[2],
    )


@njit(cache=True, inline="always")
def specific_force_at(specific_force, rates, angular_acceleration, lever_arm):
    """The specific force at ``lever_arm`` from the centre of mass (body frame, m/s²):
    f + ω̇ × r + ω × (ω × r), the rigid body's relative acceleration terms."""
    tangential = cross(angular_acceleration, lever_arm)
    centripetal = cross(rates, cross(rates, lever_arm))
    return (
        specific_force[0] + tangential[0] + centripetal[0],
        specific_force[1] + tangential[1] + centripetal[1],
        specific_force[2] + tangential[2] + centripetal[2],
    )


@njit(cache=True, inline="always")
def gauss_markov_step(value, phi, steady, draw):
    """One step of a first-order Gauss–Markov process: φ b + σ sqrt(1 - φ²) w."""
    return phi * value + steady * math.sqrt(1.0 - phi * phi) * draw


@njit(cache=True, inline="always")
def finish_reading(value, full_scale, resolution):
    """Saturate at ± ``full_scale``, then quantise to ``resolution`` (0: not quantised)."""
    value = min(max(value, -full_scale), full_scale)
    if resolution > 0.0:
        value = resolution * math.floor(value / resolution + 0.5)
    return value


@compiled_once()
def triad_reading(truth, state, block, o, dt, cutoff, key, counter):
    """One sample of an accelerometer or gyroscope (3 axes).

    Parameters
    ----------
    truth : tuple of float
        What an ideal sensor reads, body axes (specific force m/s², or rates rad/s).
    state : tuple of float
        The triad's :data:`N_TRIAD_STATE` floats.
    block : numpy.ndarray
        The flight's sensor block; ``o`` the triad's offsets in it (:data:`ACCEL`, :data:`GYRO`).
    dt : float
        The sensor's sample interval (s).
    cutoff : float
        The anti-alias low-pass corner (Hz); 0: none.
    key, counter : uint64, int
        The sensor's stream and the first pair of this sample's draws (5 pairs: white
        noise, Gauss–Markov and random-walk steps of three axes, one spare).

    Returns
    -------
    reading : tuple of float
    state : tuple of float
        The triad's state at the next sample.
    """
    inline_in_llvm()
    n0, n1 = normal_pair(key, counter), normal_pair(key, counter + 1)
    white = (n0[0], n0[1], n1[0])
    # Misaligned axes, to first order in the small rotation m: v - m × v; then scale.
    m = (block[o.misalignment], block[o.misalignment + 1], block[o.misalignment + 2])
    tilted = cross(m, truth)
    sigma = block[o.noise_density] * math.sqrt(1.0 / dt)
    phi = math.exp(-dt / block[o.bias_time])
    steady = block[o.bias_instability] * (BIAS_FLOOR / GM_PEAK)
    walk_step = block[o.random_walk] * math.sqrt(dt)
    # Draws are functions of their counters: those a zero term would scale are skipped (most
    # datasheets give no walk or instability), the same numbers bit for bit.
    walk_draw = (0.0, 0.0, 0.0)
    if walk_step != 0.0:
        n2 = normal_pair(key, counter + 2)
        walk_draw = (n1[1], n2[0], n2[1])
    gm_draw = (0.0, 0.0, 0.0)
    if steady != 0.0:
        n3, n4 = normal_pair(key, counter + 3), normal_pair(key, counter + 4)
        gm_draw = (n3[0], n3[1], n4[0])
    alpha = 1.0 if cutoff <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
    # Axis by axis into tuples: lists here were two heap allocations per sample.
    x = _triad_axis(0, truth, tilted, state, block, o, sigma, alpha, white)
    y = _triad_axis(1, truth, tilted, state, block, o, sigma, alpha, white)
    z = _triad_axis(2, truth, tilted, state, block, o, sigma, alpha, white)
    gm = (gauss_markov_step(state[0], phi, steady, gm_draw[0]),
          gauss_markov_step(state[1], phi, steady, gm_draw[1]),
          gauss_markov_step(state[2], phi, steady, gm_draw[2]))  # fmt: skip
    walk = (state[3] + walk_step * walk_draw[0], state[4] + walk_step * walk_draw[1],
            state[5] + walk_step * walk_draw[2])  # fmt: skip
    return (x[0], y[0], z[0]), (
        gm[0], gm[1], gm[2], walk[0], walk[1], walk[2], x[1], y[1], z[1], state[9], state[10],
        state[11],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _triad_axis(i, truth, tilted, state, block, o, sigma, alpha, white):
    """Axis i of :func:`triad_reading`: (its reading, its low-pass output)."""
    gm, walk, filtered, switch_on = state[i], state[3 + i], state[6 + i], state[9 + i]
    value = (1.0 + block[o.scale_factor + i]) * (truth[i] - tilted[i])
    value += switch_on + gm + walk + sigma * white[i]
    # The low-pass starts at its first input: no transient from zero.
    filtered = value if not math.isfinite(filtered) else filtered + alpha * (value - filtered)
    return finish_reading(filtered, block[o.range], block[o.resolution]), filtered


@njit(cache=True, inline="always")
def vibrates(block, o):
    """Whether the triad at offsets ``o`` (:data:`ACCEL`, :data:`GYRO`) has a vibration from
    the rotors (any axis's amplitude)."""
    return (
        block[o.vibration] != 0.0 or block[o.vibration + 1] != 0.0 or block[o.vibration + 2] != 0.0
    )


@njit(cache=True, inline="always")
def rotor_vibration(block, o, angles, shares):
    """The rotors' vibration on a triad (body axes, its unit): the amplitude a of its
    ``vibration`` times Σ_i s_i sin θ_i on each axis.

    Parameters
    ----------
    block : numpy.ndarray
        The flight's sensor block; ``o`` the triad's offsets in it (:data:`ACCEL`: m/s²,
        :data:`GYRO`: rad/s).
    angles : tuple of float
        The rotors' angles θ_i (rad), ∫ w_i dt from switch-on.
    shares : tuple of float
        Each rotor's thrust over the hover's weight, s_i = b w_i² / (m g) (a quarter each in
        a hover): an imbalance's force grows as w_i², as the thrust does.
    """
    line = (shares[0] * math.sin(angles[0]) + shares[1] * math.sin(angles[1])
            + shares[2] * math.sin(angles[2]) + shares[3] * math.sin(angles[3]))  # fmt: skip
    v = o.vibration
    return block[v] * line, block[v + 1] * line, block[v + 2] * line


@njit(cache=True, inline="always")
def advance_rotors(angles, speeds, dt):
    """The rotors' angles one sample of ``dt`` (s) later, each turned by its speed at this
    sample (rad/s) held over the interval: θ_i + w_i Δt."""
    return (angles[0] + speeds[0] * dt, angles[1] + speeds[1] * dt,
            angles[2] + speeds[2] * dt, angles[3] + speeds[3] * dt)  # fmt: skip


#: Pairs of draws per sample of a triad (:func:`triad_reading`); the IMU draws two triads.
TRIAD_PAIRS = 5


@njit(cache=True, inline="always")
def triad_start(block, o, key, counter):
    """A triad's state at switch-on: its Gauss–Markov bias drawn from its steady law, no
    random walk yet, the low-pass unset (NaN) and its switch-on bias drawn (3 pairs)."""
    n0, n1 = normal_pair(key, counter), normal_pair(key, counter + 1)
    n2 = normal_pair(key, counter + 2)
    steady = block[o.bias_instability] * (BIAS_FLOOR / GM_PEAK)
    on = block[o.turn_on_bias]
    nan = math.nan
    return (
        steady * n0[0], steady * n0[1], steady * n1[0], 0.0, 0.0, 0.0, nan, nan, nan,
        on * n1[1], on * n2[0], on * n2[1],
    )  # fmt: skip


@njit(cache=True, inline="always")
def barometer_reading(z, state, block, dt, key, j):
    """One barometer sample: the lagged altitude plus its drifting bias, plus white noise.

    ``state`` is (bias (m), lag output (m), NaN before the first sample); returns the
    reading (m) and the next state. One pair of draws per sample."""
    n = normal_pair(key, j)
    bias, lagged = state
    tau = block[BARO.time_constant]
    alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
    target = z + bias
    lagged = target if not math.isfinite(lagged) else lagged + alpha * (target - lagged)
    reading = lagged + block[BARO.noise] * n[0]
    return reading, (bias + block[BARO.bias_walk] * math.sqrt(dt) * n[1], lagged)


@njit(cache=True, inline="always")
def magnetometer_reading(earth_to_body, block, key, j):
    """One magnetometer sample (µT, body axes): soft iron ⊙ R_e^b m + hard iron + noise.
    Two pairs of draws per sample."""
    field = in_body(earth_to_body, (block[MAG.field], block[MAG.field + 1], block[MAG.field + 2]))
    n0, n1 = normal_pair(key, 2 * j), normal_pair(key, 2 * j + 1)
    noise = (n0[0], n0[1], n1[0])
    sigma = block[MAG.noise]
    return (
        block[MAG.soft_iron] * field[0] + block[MAG.hard_iron] + sigma * noise[0],
        block[MAG.soft_iron + 1] * field[1] + block[MAG.hard_iron + 1] + sigma * noise[1],
        block[MAG.soft_iron + 2] * field[2] + block[MAG.hard_iron + 2] + sigma * noise[2],
    )


@njit(cache=True, inline="always")
def gps_reading(position, velocity, error, block, dt, key, j):
    """One GPS sample: position plus its Gauss–Markov error plus white noise, and velocity
    plus white noise (Earth frame). ``error`` is the Gauss–Markov error now (m); returns
    (position, velocity, next error). Five pairs of draws per sample."""
    n = (normal_pair(key, 5 * j), normal_pair(key, 5 * j + 1), normal_pair(key, 5 * j + 2),
         normal_pair(key, 5 * j + 3), normal_pair(key, 5 * j + 4))  # fmt: skip
    phi = math.exp(-dt / block[GPS.error_time])
    sv = block[GPS.velocity_noise]
    p = (
        position[0] + error[0] + block[GPS.position_noise] * n[0][0],
        position[1] + error[1] + block[GPS.position_noise + 1] * n[0][1],
        position[2] + error[2] + block[GPS.position_noise + 2] * n[1][0],
    )
    v = (velocity[0] + sv * n[1][1], velocity[1] + sv * n[2][0], velocity[2] + sv * n[2][1])
    new_error = (
        gauss_markov_step(error[0], phi, block[GPS.position_error], n[3][0]),
        gauss_markov_step(error[1], phi, block[GPS.position_error + 1], n[3][1]),
        gauss_markov_step(error[2], phi, block[GPS.position_error + 2], n[4][0]),
    )
    return p, v, new_error


@njit(cache=True, inline="always")
def gps_start(block, key):
    """The GPS's Gauss–Markov error at switch-on, from its steady law (2 pairs)."""
    n0, n1 = normal_pair(key, 0), normal_pair(key, 1)
    return (block[GPS.position_error] * n0[0], block[GPS.position_error + 1] * n0[1],
            block[GPS.position_error + 2] * n1[0])  # fmt: skip


@njit(cache=True, inline="always")
def mocap_reading(position, quaternion, block, key, j):
    """One motion-capture sample: position plus noise (m) and the attitude turned by a small
    random rotation in body axes (q ⊗ exp(δ/2)), or NaN throughout when the sample drops
    out. Four pairs of draws per sample."""
    n0, n1 = normal_pair(key, 4 * j), normal_pair(key, 4 * j + 1)
    n2, n3 = normal_pair(key, 4 * j + 2), normal_pair(key, 4 * j + 3)
    # The dropout's uniform from a normal draw: P(Φ(n) < p) = p.
    if 0.5 * math.erfc(-n3[0] / math.sqrt(2.0)) < block[MOCAP.dropout]:
        nan = math.nan
        return (nan, nan, nan), (nan, nan, nan, nan)
    sp, sa = block[MOCAP.position_noise], block[MOCAP.attitude_noise]
    p = (position[0] + sp * n0[0], position[1] + sp * n0[1], position[2] + sp * n1[0])
    turn = rotation_vector_quaternion(sa * n1[1], sa * n2[0], sa * n2[1])
    q = quaternion_product(quaternion, turn)
    return p, q


@njit(cache=True, inline="always")
def rangefinder_reading(z, earth_to_body, block, key, j):
    """One rangefinder sample: z / cos(tilt) to the plane z = 0 along body -z, plus noise;
    NaN when the beam points up or the distance is out of range. One pair per sample."""
    down = earth_to_body[2][2]  # Earth z of the body z axis: the cosine of the tilt
    if down <= 0.0:
        return math.nan
    distance = z / down + block[RANGE.noise] * normal_pair(key, j)[0]
    if distance < block[RANGE.min_range] or distance > block[RANGE.max_range]:
        return math.nan
    return distance
