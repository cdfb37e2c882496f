"""A PX4 ULog written by quadsim: a simulated flight as the log a PX4 autopilot would keep.

:func:`write_ulog` writes ULog version 1 after PX4's published format ("ULog File Format",
PX4 developer guide), little-endian and packed:

- the file header: the magic ``ULog`` 0x01 0x12 0x35, the version byte 1, and the logger's
  start time (uint64, µs of the autopilot's clock);
- the definitions: a ``B`` flag-bits message (8 compatible and 8 incompatible flag bytes, all
  zero, and three appended-data offsets, zero), the ``I`` information messages (``char[n]
  sys_name`` and the like), the ``P`` parameters (``int32_t NAME`` or ``float NAME``, 4 bytes
  of value) and one ``F`` format per topic (``name:uint64_t timestamp;float[4] q;...``);
- the data: an ``A`` subscription per topic instance (its ``multi_id``, its message id, its
  name), then the ``D`` data messages (message id, then the fields as the format lays them
  out, no padding), all topics interleaved in time order as the logger writes them.

Each message is a uint16 size (of what follows its 3-byte header), a uint8 type, its payload.
The file is written atomically (:func:`quadsim._util.files.atomic_open`).

:func:`flight_log` turns a simulated flight (a :class:`~quadsim.sim.result.SimulationResult`
with its onboard IMU) into the topics PX4 logs, in PX4's frames (north-east-down,
forward-right-down: :mod:`quadsim.logs.frames` undone), each at its own rate and on its own
clock (:data:`RATES`, :data:`PHASES`), with the airframe's parameters; :func:`write_flight`
writes it.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadsim._util.files import atomic_open
from quadsim.logs import frames, thrust_curve
from quadsim.physics.mixer import YAW_SIGNS, rotor_positions

#: The file header's magic bytes and the version written.
MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
#: ULog's field types and their struct codes.
TYPES = {
    "int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
    "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
    "bool": "?", "char": "c",
}  # fmt: skip
#: The data messages' header: size (uint16), type 'D' (uint8), message id (uint16).
_DATA_HEADER = np.dtype([("size", "<u2"), ("type", "u1"), ("msg_id", "<u2")])

#: The rates (Hz) PX4's logger keeps by default (its logged_topics.cpp intervals): the IMU's
#: combined readings at 200 Hz, the attitude and the rates at 50 Hz, the motors and the
#: position at 10 Hz.
RATES = {
    "sensor_combined": 200.0,
    "vehicle_attitude": 50.0,
    "vehicle_angular_velocity": 50.0,
    "actuator_motors": 10.0,
    "vehicle_local_position": 10.0,
}
#: Each topic's first sample, as a fraction of its period after the flight's start: the
#: topics are published by different modules, so their clocks do not tick together.
PHASES = {
    "sensor_combined": 0.0,
    "vehicle_attitude": 0.3,
    "vehicle_angular_velocity": 0.55,
    "actuator_motors": 0.15,
    "vehicle_local_position": 0.7,
}
#: The fields :func:`flight_log` writes of each topic after its timestamp, as PX4's messages
#: name them (a subset of each: those the import reads, and sensor_combined's timing fields).
FORMATS = {
    "sensor_combined": (
        ("float", "gyro_rad", 3), ("uint32_t", "gyro_integral_dt", 0),
        ("int32_t", "accelerometer_timestamp_relative", 0), ("float", "accelerometer_m_s2", 3),
        ("uint32_t", "accelerometer_integral_dt", 0),
    ),
    "vehicle_attitude": (("float", "q", 4),),
    "vehicle_angular_velocity": (("float", "xyz", 3),),
    "vehicle_local_position": tuple(("float", n, 0) for n in ("x", "y", "z", "vx", "vy", "vz")),
    "actuator_motors": (("float", "control", 12),),
}  # fmt: skip
#: The autopilot's clock at the flight's start (µs): a log starts some time after boot.
BOOT = 12_345_678
#: PX4's quad-x rotor order (its CA_ROTOR indices) by the rotor's direction from the centre in
#: forward-right-down (rad from forward, towards the right): front right, rear left, front
#: left, rear right; and the quad-+ order: right, left, front, rear.
PX4_ORDER = {
    "x": np.radians([45.0, -135.0, -45.0, 135.0]),
    "+": np.radians([90.0, -90.0, 0.0, 180.0]),
}


@dataclass
class Topic:
    """One instance of a logged topic: its format and its samples.

    Attributes
    ----------
    name : str
        The topic's (message format's) name, ``vehicle_attitude``.
    fields : tuple of (str, str, int)
        After the timestamp: each field's ULog type, its name and its array length (0 for a
        scalar), in the order of the format.
    timestamp : ndarray of uint64, shape (n,)
        Each sample's time (µs of the autopilot's clock), non-decreasing.
    values : dict of ndarray
        By field name: shape (n,) for a scalar, (n, length) for an array.
    multi_id : int
        The instance (0 for the first).
    """

    name: str
    fields: tuple[tuple[str, str, int], ...]
    timestamp: np.ndarray
    values: dict[str, np.ndarray]
    multi_id: int = 0

    def format(self) -> str:
        """The ``F`` message's text, ``name:uint64_t timestamp;float[4] q;``."""
        parts = ["uint64_t timestamp"] + [
            f"{kind}[{length}] {name}" if length else f"{kind} {name}"
            for kind, name, length in self.fields
        ]
        return f"{self.name}:" + "".join(f"{part};" for part in parts)

    def dtype(self) -> np.dtype:
        """One sample's packed layout, the timestamp first."""
        layout = [("timestamp", "<u8")]
        for kind, name, length in self.fields:
            code = np.dtype("<" + TYPES[kind]) if kind not in ("bool", "char") else "u1"
            layout.append((name, code, (length,)) if length else (name, code))
        return np.dtype(layout)

    def rows(self) -> np.ndarray:
        """The samples as packed records (:meth:`dtype`)."""
        out = np.zeros(len(self.timestamp), dtype=self.dtype())
        out["timestamp"] = self.timestamp
        for _, name, _ in self.fields:
            out[name] = self.values[name]
        return out


@dataclass
class ULogContent:
    """What a ULog holds: its topics, its parameters, its information and its start (µs)."""

    topics: list[Topic]
    parameters: dict[str, int | float] = field(default_factory=dict)
    info: dict[str, str] = field(default_factory=dict)
    start: int = BOOT


def _message(kind: bytes, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError(f"ULog message {kind!r} of {len(payload)} bytes: at most 65535")
    return struct.pack("<Hc", len(payload), kind) + payload


def _keyed(key: str, value: bytes) -> bytes:
    """An ``I`` or ``P`` payload: the key's length, the key ("type name"), the value."""
    encoded = key.encode()
    return struct.pack("<B", len(encoded)) + encoded + value


def _parameter(name: str, value: int | float) -> bytes:
    # PX4's parameters are int32 or float; a Python int is the former.
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"parameter {name}: {value!r} is not an int or a float")
    if isinstance(value, int | np.integer):
        return _keyed(f"int32_t {name}", struct.pack("<i", int(value)))
    return _keyed(f"float {name}", struct.pack("<f", float(value)))


def ulog_bytes(content: ULogContent) -> bytes:
    """The bytes of a ULog of ``content`` (module docstring)."""
    parts = [MAGIC, struct.pack("<BQ", VERSION, content.start)]
    parts.append(_message(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0)))
    for key, text in content.info.items():
        value = str(text).encode()
        parts.append(_message(b"I", _keyed(f"char[{len(value)}] {key}", value)))
    for name, value in content.parameters.items():
        parts.append(_message(b"P", _parameter(name, value)))
    formats = {}
    for topic in content.topics:
        text = topic.format()
        if formats.setdefault(topic.name, text) != text:
            raise ValueError(f"topic {topic.name}: its instances have different fields")
    parts += [_message(b"F", text.encode()) for text in formats.values()]
    for msg_id, topic in enumerate(content.topics):
        subscription = struct.pack("<BH", topic.multi_id, msg_id) + topic.name.encode()
        parts.append(_message(b"A", subscription))
    parts.append(_data(content.topics))
    return b"".join(parts)


def _data(topics: list[Topic]) -> bytes:
    """Every topic's ``D`` messages, interleaved in time order (ties in topic order)."""
    blocks, times = [], []
    for msg_id, topic in enumerate(topics):
        rows = topic.rows()
        if np.any(np.diff(rows["timestamp"].astype(np.int64)) < 0):
            raise ValueError(f"topic {topic.name}: its timestamps decrease")
        header = np.zeros(rows.size, dtype=_DATA_HEADER)
        header["size"] = 2 + rows.dtype.itemsize
        header["type"] = ord("D")
        header["msg_id"] = msg_id
        record = np.empty((rows.size, _DATA_HEADER.itemsize + rows.dtype.itemsize), np.uint8)
        record[:, : _DATA_HEADER.itemsize] = header.view(np.uint8).reshape(rows.size, -1)
        record[:, _DATA_HEADER.itemsize :] = rows.view(np.uint8).reshape(rows.size, -1)
        blocks.append(record)
        times.append(rows["timestamp"])
    if not blocks:
        return b""
    # Each message's place: in time order, each after the messages before it.
    which = np.concatenate([np.full(b.shape[0], i) for i, b in enumerate(blocks)])
    order = np.lexsort((which, np.concatenate(times)))
    sizes = np.array([b.shape[1] for b in blocks])[which[order]]
    start = np.empty(order.size, dtype=np.int64)
    start[order] = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    out = np.empty(int(sizes.sum()), dtype=np.uint8)
    for i, block in enumerate(blocks):
        mine = which == i
        places = start[mine][:, None] + np.arange(block.shape[1])
        out[places] = block
    return out.tobytes()


def write_ulog(content: ULogContent, path: str | Path) -> Path:
    """Write ``content`` as a ULog at ``path``, atomically; return the path."""
    data = ulog_bytes(content)
    with atomic_open(path, "wb") as handle:
        handle.write(data)
    return Path(path)


def _sampled(times: np.ndarray, rate: float, phase: float) -> np.ndarray:
    """The rows of a series at ``times`` (s) that a topic at ``rate`` Hz takes: at each of its
    ticks (from ``phase`` of its period after the first time), the latest sample at or before
    it. The topic's timestamps are those samples' own times: nothing is interpolated."""
    period = 1.0 / rate
    ticks = times[0] + period * (phase + np.arange(int((times[-1] - times[0]) / period) + 1))
    ticks = ticks[ticks <= times[-1] + 1e-12]
    rows = np.searchsorted(times, ticks + 1e-9, side="right") - 1
    return np.unique(rows[rows >= 0])


def rotor_parameters(frame: str, arm_length: float, thrust_factor: float, torque_factor: float):
    """PX4's ``CA_ROTOR{i}_PX``, ``_PY``, ``_KM`` of quadsim's rotors, and which of quadsim's
    rotors each PX4 index is.

    quadsim's rotors M1..M4 sit at :func:`~quadsim.physics.mixer.rotor_positions` (forward,
    left) with reaction torques of sign :data:`~quadsim.physics.mixer.YAW_SIGNS` about its
    body's z (up). PX4 numbers them in its own order (:data:`PX4_ORDER`) in forward-right-down:
    PX = x, PY = −y, and KM = torque per thrust (m), positive for a counter-clockwise rotor,
    whose reaction torque is + about FRD's z (down), so KM = −sign d / b.

    Returns
    -------
    parameters : dict
        ``CA_ROTOR_COUNT`` and ``CA_ROTOR{i}_PX, _PY, _KM`` (m, m, m).
    order : ndarray of int, shape (4,)
        quadsim's rotor index (0 for M1) of each PX4 index.
    """
    xy = rotor_positions(frame, arm_length)
    frd = xy * np.array([1.0, -1.0])
    angle = np.arctan2(frd[:, 1], frd[:, 0])
    wanted = PX4_ORDER[frame]
    # The rotor nearest each of PX4's directions (the frames put exactly one there).
    distance = np.abs(np.angle(np.exp(1j * (angle[None, :] - wanted[:, None]))))
    order = np.argmin(distance, axis=1)
    parameters: dict[str, int | float] = {"CA_ROTOR_COUNT": len(order)}
    for i, rotor in enumerate(order):
        parameters[f"CA_ROTOR{i}_PX"] = float(frd[rotor, 0])
        parameters[f"CA_ROTOR{i}_PY"] = float(frd[rotor, 1])
        parameters[f"CA_ROTOR{i}_KM"] = float(-YAW_SIGNS[rotor] * torque_factor / thrust_factor)
    return parameters, order


def flight_log(
    result,
    spec,
    *,
    rates: Mapping[str, float] | None = None,
    thr_mdl_fac: float = 0.0,
    sys_autostart: int = 4001,
) -> ULogContent:
    """The ULog PX4 would keep of a simulated flight.

    Parameters
    ----------
    result : SimulationResult
        The flight, with the rotor actuator (its rotor speeds) and an onboard IMU
        (``result.sensors``).
    spec : RunSpec
        What was flown: its vehicle, frame and rotors' top speed.
    rates : mapping, optional
        Topic name to rate (Hz), over :data:`RATES`.
    thr_mdl_fac : float
        PX4's ``THR_MDL_FAC`` (0-1) that maps a rotor's thrust fraction to its command
        (:func:`quadsim.logs.thrust_curve.command_for`); 0, PX4's default, a linear curve.
    sys_autostart : int
        The ``SYS_AUTOSTART`` written (4001: PX4's airframe of the Gazebo x500).

    Returns
    -------
    ULogContent
        The topics ``sensor_combined`` (the IMU: ``gyro_rad``, ``accelerometer_m_s2``),
        ``vehicle_attitude`` (``q``, FRD to NED), ``vehicle_angular_velocity`` (``xyz``, the
        true body rates, FRD), ``vehicle_local_position`` (the true ``x y z vx vy vz``, NED)
        and ``actuator_motors`` (``control``: the commands of the rotors' requested speeds w,
        within their limits, fraction (w / max_speed)², in PX4's rotor order; the rotors
        follow them with their lag), and the parameters ``THR_MDL_FAC``,
        ``MPC_THR_HOVER`` (the hover command), ``SYS_AUTOSTART``, ``CA_AIRFRAME`` 0
        (multirotor), ``MAV_TYPE`` 2 (quadrotor) and :func:`rotor_parameters`'.
    """
    if result.sensors is None or "accel_x" not in result.sensors:
        raise ValueError("flight_log: the flight has no onboard IMU ([sensors.imu])")
    rates = {**RATES, **(rates or {})}
    vehicle, actuator = spec.preset.vehicle, spec.options.actuator
    start = BOOT - round(result.t[0] * 1e6)

    def stamps(times):
        return (start + np.round(np.asarray(times) * 1e6)).astype(np.uint64)

    def topic(name, times, values):
        rows = _sampled(times, rates[name], PHASES.get(name, 0.0))
        taken = {k: v[rows] for k, v in values.items()}
        return Topic(name, FORMATS[name], stamps(times[rows]), taken)

    def columns(source, names):
        return np.column_stack([source[name] for name in names])

    imu = result.sensors
    imu_rows = np.flatnonzero(np.isfinite(imu["accel_x"]))
    # quadsim's frames to PX4's: the reflections of quadsim.logs.frames are their own inverses
    # (T² = 1, and conjugation by T twice is the identity).
    body = {kind: frames.body_vectors(columns(imu, [f"{kind}_{a}" for a in "xyz"]))[imu_rows]
            for kind in ("accel", "gyro")}  # fmt: skip
    t = result.t
    position = frames.earth_vectors(columns(result, ("x", "y", "z")))
    velocity = frames.earth_vectors(columns(result, ("vx", "vy", "vz")))
    quaternion = frames.attitudes(result.quaternion)
    rates_frd = frames.body_vectors(columns(result, ("p", "q", "r")))
    parameters, order = rotor_parameters(spec.options.frame, vehicle.arm_length,
                                         vehicle.thrust_factor, vehicle.torque_factor)  # fmt: skip
    # What PX4 logs is the command the allocation sends, which the rotors then follow with
    # their lag: the requested speeds within the rotors' limits, not the rotors' speeds.
    requested = np.clip(
        result.motor_speed_sq[:, order], actuator.min_speed**2, actuator.max_speed**2
    )
    fraction = requested / actuator.max_speed**2
    control = np.full((t.size, 12), np.nan, dtype=np.float32)
    control[:, :4] = thrust_curve.command_for(fraction, thr_mdl_fac)
    hover = vehicle.mass * vehicle.g / (4.0 * vehicle.thrust_factor * actuator.max_speed**2)
    zeros = np.zeros(imu_rows.size)
    imu_values = {"gyro_rad": body["gyro"], "gyro_integral_dt": zeros,
                  "accelerometer_timestamp_relative": zeros, "accelerometer_m_s2": body["accel"],
                  "accelerometer_integral_dt": zeros}  # fmt: skip
    local = dict(zip(("x", "y", "z", "vx", "vy", "vz"), np.hstack([position, velocity]).T,
                     strict=True))  # fmt: skip
    topics = [
        topic("sensor_combined", imu["t"][imu_rows], imu_values),
        topic("vehicle_attitude", t, {"q": quaternion}),
        topic("vehicle_angular_velocity", t, {"xyz": rates_frd}),
        topic("vehicle_local_position", t, local),
        topic("actuator_motors", t, {"control": control}),
    ]
    parameters = {
        "SYS_AUTOSTART": int(sys_autostart), "MAV_TYPE": 2, "CA_AIRFRAME": 0,
        "THR_MDL_FAC": float(thr_mdl_fac),
        "MPC_THR_HOVER": float(thrust_curve.command_for(hover, thr_mdl_fac)), **parameters,
    }  # fmt: skip
    info = {"sys_name": "quadsim", "ver_hw": "SITL", "ver_sw": f"quadsim {spec.name}"}
    return ULogContent(topics, parameters, info, start=BOOT)


def write_flight(flight, path: str | Path, spec=None, **options) -> Path:
    """Write a simulated flight as a PX4 ULog at ``path`` (atomically); return the path.

    ``flight`` is a :class:`~quadsim.sim.result.SimulationResult`, written by
    :func:`flight_log` with ``spec`` and ``options`` (``rates``, ``thr_mdl_fac``,
    ``sys_autostart``), or a :class:`ULogContent` as it is (for one changed by hand: a
    dropout cut out, a second instance added).
    """
    if not isinstance(flight, ULogContent):
        if spec is None:
            raise ValueError("write_flight: a simulated flight needs its spec (RunSpec)")
        flight = flight_log(flight, spec, **options)
    elif spec is not None or options:
        raise ValueError("write_flight: a ULogContent is written as it is; give no spec")
    return write_ulog(flight, path)
