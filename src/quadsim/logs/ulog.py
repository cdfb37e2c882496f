"""A PX4 ULog read into quadsim's quantities, by one declaration of where each one is.

:data:`QUANTITIES` says, for each quantity quadsim takes from a log (position, attitude, the
IMU's readings, the motors' outputs, ...), its columns in quadsim's files and where PX4 writes
it: one or more :class:`Source` records, in order of preference, for PX4's topic names old and
new (``vehicle_angular_velocity`` since PX4 1.12, the body rates of ``vehicle_attitude``
before it; ``actuator_motors`` since 1.13, ``actuator_outputs`` before). The first source a
log has is read; a quantity with none is reported missing, with what was looked for. Of a
topic logged in several instances (``sensor_accel`` of three IMUs) the first, instance 0, is
read, and the log's other instances are named in the import's record.

Before pyulog reads a file, :func:`integrity` walks its messages: corrupt definitions are
refused, and a file cut short or with corrupt data is read as far as it goes and said so. A log
of a vehicle that is not a multirotor (a fixed-wing, a VTOL) is refused (:func:`check_airframe`).

Times are the topics' ``timestamp`` (µs of the autopilot's clock), as seconds from the log's
start. Values are in quadsim's frames (:mod:`quadsim.logs.frames`) and SI units, the
magnetometer in µT.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from quadsim.logs import frames

#: What to install for reading ULogs.
INSTALL = "pip install 'quadsim[logs]' (pyulog)"
#: Gauss to µT.
GAUSS = 100.0


def _triple(name: str) -> tuple[str, str, str]:
    return tuple(f"{name}[{i}]" for i in range(3))


def _scaled(factor) -> Callable[[np.ndarray], np.ndarray]:
    """Values times ``factor`` (a number, or one per field)."""
    return lambda values: np.asarray(values, dtype=float) * np.asarray(factor, dtype=float)


def _flipped_field(values: np.ndarray) -> np.ndarray:
    return frames.body_vectors(values) * GAUSS


def _up(values: np.ndarray) -> np.ndarray:
    return np.asarray(values, dtype=float)


def _three_d_fix(data: dict) -> np.ndarray:
    """The GPS's samples with a 3D fix (PX4's ``fix_type`` 3 or more): before one, and
    with no receiver at all, PX4 logs placeholders (latitude and longitude 0 with no
    receiver), which are no fixes. A topic without ``fix_type`` keeps every sample."""
    if "fix_type" not in data:
        return np.ones(len(data["timestamp"]), dtype=bool)
    return np.asarray(data["fix_type"]) >= 3


class Source(NamedTuple):
    """Where a log holds a quantity: a topic's fields and their conversion to quadsim's."""

    topic: str
    fields: tuple[str, ...]
    convert: Callable[[np.ndarray], np.ndarray]  #: (n, len(fields)) -> (n, columns)
    #: The samples that are measurements, from the topic's data (all when None).
    valid: Callable[[dict], np.ndarray] | None = None


class Quantity(NamedTuple):
    """A quantity quadsim takes from a log."""

    name: str
    columns: tuple[str, ...]  #: its columns in quadsim's files
    file: str  #: "trajectory", "sensors" or "inputs": the run folder's file it goes to
    sources: tuple[Source, ...]  #: in order of preference (new topic names first)
    doc: str


#: Every quantity, one record each (module docstring).
QUANTITIES = (
    Quantity("position", ("x", "y", "z"), "trajectory",
             (Source("vehicle_local_position", ("x", "y", "z"), frames.earth_vectors),),
             "the autopilot's position estimate, local frame from its origin (m)"),
    Quantity("velocity", ("vx", "vy", "vz"), "trajectory",
             (Source("vehicle_local_position", ("vx", "vy", "vz"), frames.earth_vectors),),
             "the autopilot's velocity estimate (m/s)"),
    Quantity("attitude", ("qw", "qx", "qy", "qz"), "trajectory",
             (Source("vehicle_attitude", tuple(f"q[{i}]" for i in range(4)), frames.attitudes),),
             "the autopilot's attitude estimate, body to Earth"),
    Quantity("rates", ("p", "q", "r"), "trajectory",
             (Source("vehicle_angular_velocity", _triple("xyz"), frames.body_vectors),
              Source("vehicle_attitude", ("rollspeed", "pitchspeed", "yawspeed"),
                     frames.body_vectors)),
             "the body rates the autopilot controls on (rad/s, filtered gyroscope)"),
    Quantity("accelerometer", ("accel_x", "accel_y", "accel_z"), "sensors",
             (Source("sensor_combined", _triple("accelerometer_m_s2"), frames.body_vectors),),
             "the IMU's specific force (m/s², body)"),
    Quantity("gyroscope", ("gyro_x", "gyro_y", "gyro_z"), "sensors",
             (Source("sensor_combined", _triple("gyro_rad"), frames.body_vectors),),
             "the IMU's rates (rad/s, body)"),
    Quantity("barometer", ("baro_z",), "sensors",
             (Source("vehicle_air_data", ("baro_alt_meter",), _up),
              Source("sensor_combined", ("baro_alt_meter",), _up)),
             "the barometric altitude (m, above mean sea level)"),
    Quantity("magnetometer", ("mag_x", "mag_y", "mag_z"), "sensors",
             (Source("vehicle_magnetometer", _triple("magnetometer_ga"), _flipped_field),
              Source("sensor_combined", _triple("magnetometer_ga"), _flipped_field)),
             "the magnetometer's field (µT, body)"),
    Quantity("gps", ("gps_latitude", "gps_longitude", "gps_altitude"), "sensors",
             (Source("vehicle_gps_position", ("latitude_deg", "longitude_deg", "altitude_msl_m"),
                     _up, _three_d_fix),
              Source("vehicle_gps_position", ("lat", "lon", "alt"), _scaled((1e-7, 1e-7, 1e-3)),
                     _three_d_fix)),
             "the GPS's fix (deg, deg, m above mean sea level), its samples with a 3D fix; the "
             "import writes it as gps_x, gps_y, gps_z (m) in the local frame "
             "(quadsim.logs.importing.local_fixes)"),
    Quantity("mocap", ("mocap_x", "mocap_y", "mocap_z"), "sensors",
             (Source("vehicle_mocap_odometry", _triple("position"), frames.earth_vectors),
              Source("vehicle_mocap_odometry", ("x", "y", "z"), frames.earth_vectors),
              Source("att_pos_mocap", ("x", "y", "z"), frames.earth_vectors)),
             "the motion capture's position (m), in its own frame north-east-down as PX4 takes "
             "it: vehicle_mocap_odometry (PX4 1.11 on; position[3] since 1.14), att_pos_mocap "
             "before"),
    Quantity("mocap_attitude", ("mocap_q_w", "mocap_q_x", "mocap_q_y", "mocap_q_z"), "sensors",
             (Source("vehicle_mocap_odometry", tuple(f"q[{i}]" for i in range(4)),
                     frames.attitudes),
              Source("att_pos_mocap", tuple(f"q[{i}]" for i in range(4)), frames.attitudes)),
             "the motion capture's attitude, body to Earth"),
    Quantity("gps_velocity", ("gps_v_x", "gps_v_y", "gps_v_z"), "sensors",
             (Source("vehicle_gps_position", ("vel_n_m_s", "vel_e_m_s", "vel_d_m_s"),
                     frames.earth_vectors, _three_d_fix),),
             "the GPS's velocity (m/s), its samples with a 3D fix"),
    Quantity("motors", ("motor_0", "motor_1", "motor_2", "motor_3"), "inputs",
             (Source("actuator_motors", tuple(f"control[{i}]" for i in range(4)), _up),
              Source("actuator_outputs", tuple(f"output[{i}]" for i in range(4)), _up)),
             "the first four motors' commands: actuator_motors' 0-1, or actuator_outputs' "
             "PWM (µs) mapped to 0-1 by PWM_MIN and PWM_MAX"),
    Quantity("position_setpoint", ("x_ref", "y_ref", "z_ref"), "inputs",
             (Source("vehicle_local_position_setpoint", ("x", "y", "z"), frames.earth_vectors),),
             "the position controller's setpoint (m)"),
    Quantity("thrust_setpoint", ("thrust_ref",), "inputs",
             (Source("vehicle_attitude_setpoint", ("thrust_body[2]",), _scaled(-1.0)),
              Source("vehicle_attitude_setpoint", ("thrust",), _up)),
             "the collective thrust setpoint, normalised (0-1, up)"),
)  # fmt: skip
#: The parameters recorded with an import (docs/flight-logs.md).
PARAMETERS = (
    "SYS_AUTOSTART", "MPC_THR_HOVER", "THR_MDL_FAC", "PWM_MIN", "PWM_MAX", "PWM_MAIN_MIN1",
    "PWM_MAIN_MAX1", "CA_AIRFRAME", "MC_ROLLRATE_P", "MC_PITCHRATE_P", "MC_YAWRATE_P",
    "IMU_GYRO_CUTOFF", "IMU_GYRO_RATEMAX", "EKF2_GPS_DELAY", "MAV_TYPE", "CA_ROTOR_COUNT",
    *(f"CA_ROTOR{i}_{axis}" for i in range(4) for axis in ("PX", "PY", "KM")),
)  # fmt: skip
#: PX4's airframe classes (``CA_AIRFRAME``, its control allocation's, PX4 1.13 on): only 0,
#: a multirotor, is imported; the names of the others a refusal gives.
AIRFRAMES = {0: "multirotor", 1: "fixed-wing", 2: "standard VTOL", 3: "tiltrotor VTOL",
             4: "tailsitter VTOL"}  # fmt: skip
#: MAVLink's vehicle types (``MAV_TYPE``, in every PX4 version) of the multirotors, read where a
#: log has no CA_AIRFRAME: quadrotor, hexarotor, octorotor, tricopter, dodecarotor, decarotor.
MULTIROTOR_TYPES = (2, 13, 14, 15, 29, 35)
#: MAVLink's fixed-wing and VTOL types, named in a refusal.
WINGED_TYPES = {1: "fixed-wing", 19: "VTOL (tailsitter, two rotors)",
                20: "VTOL (tailsitter, four rotors)", 21: "VTOL (tiltrotor)",
                22: "VTOL (fixed rotors: standard VTOL)", 23: "VTOL (tailsitter)",
                24: "VTOL (tiltwing)"}  # fmt: skip


#: ULog version 1's message types (PX4's format spec): a message header naming another is
#: corruption. Its definitions end at the first subscription or logged string.
MESSAGE_TYPES = frozenset(b"BFIMPQARDLCSO")
DATA_TYPES = frozenset(b"ALC")
#: The file header: the magic bytes, then the version byte and the start time (uint64, µs).
MAGIC = b"ULog\x01\x12\x35"
HEADER_SIZE = 16
#: The text of a format (``F``: ``name:type field;...``) and the key of an information or a
#: parameter (``I``, ``P``: ``type name``), ASCII: other bytes there are corruption.
_FORMAT = re.compile(rb"[A-Za-z0-9_]+:(?:[A-Za-z0-9_]+(?:\[\d+\])? [A-Za-z0-9_]+;)*")
_KEY = re.compile(rb"[A-Za-z0-9_]+(?:\[\d+\])? [\x21-\x7e]+")
#: A start time past this (µs, 146 000 years) is a corrupt header.
LATEST_START = 2**62


@dataclass
class Series:
    """One quantity read from a log."""

    quantity: Quantity
    source: Source
    t: np.ndarray  #: (n,) seconds from the log's start
    values: np.ndarray  #: (n, len(quantity.columns)), quadsim's frames and units
    instances: int  #: how many instances of the topic the log has (instance 0 read)


@dataclass
class FlightLog:
    """What a log gave: its series, the ones it lacks, its parameters and its header."""

    path: Path
    series: dict[str, Series]
    missing: dict[str, tuple[str, ...]]  #: quantity -> the topics looked for
    parameters: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    duration: float = 0.0
    integrity: dict = field(default_factory=lambda: {"complete": True})  #: :func:`integrity`


def _pyulog():
    try:
        return importlib.import_module("pyulog")
    except ImportError:
        raise ValueError(f"reading a ULog needs pyulog: {INSTALL}") from None


def integrity(data: bytes) -> dict:
    """Whether the bytes of a ULog hold whole messages to their end.

    The messages are walked by their headers (size, type) from the file header on, each
    appended part (the flag bits' offsets) from its own offset. pyulog stops silently at a
    message the file ends inside, and resynchronises past bytes it cannot read; this says so.

    Returns
    -------
    dict
        ``{"complete": True}``; or ``complete`` False with ``truncated_at`` (the byte where
        the last, partial message starts) and ``bytes_unread``; or with ``corrupt_at`` (the
        byte of the first header that is no message) and ``in_definitions`` (True when it
        lies before the first subscription: the topics' formats may then be wrong).

    Raises
    ------
    ValueError
        For bytes that do not start with ULog's magic, or a version other than 1.
    """
    if len(data) < HEADER_SIZE or data[:7] != MAGIC:
        raise ValueError("not a ULog (no ULog file header)")
    if data[7] != 1:
        raise ValueError(f"a ULog of version {data[7]}: quadsim reads version 1 (or the header "
                         "is corrupt)")  # fmt: skip
    if struct.unpack_from("<Q", data, 8)[0] >= LATEST_START:
        raise ValueError("corrupt ULog header: its start time is no time")
    ends, offset, definitions = [len(data)], HEADER_SIZE, True
    if len(data) >= HEADER_SIZE + 43 and data[HEADER_SIZE + 2] == ord("B"):
        appended = struct.unpack_from("<3Q", data, HEADER_SIZE + 3 + 16)
        ends = sorted({*(a for a in appended if 0 < a < len(data)), len(data)})
    for end in ends:
        while offset + 3 <= end:
            size, kind = struct.unpack_from("<HB", data, offset)
            definitions = definitions and kind not in DATA_TYPES
            if kind not in MESSAGE_TYPES or size == 0 or not _readable(data, offset, size, kind):
                return {"complete": False, "corrupt_at": offset, "in_definitions": definitions}
            if offset + 3 + size > end:
                break
            offset += 3 + size
        if end == len(data) and offset < end:
            return {"complete": False, "truncated_at": offset, "bytes_unread": end - offset}
        offset = end
    return {"complete": True}


def _readable(data: bytes, offset: int, size: int, kind: int) -> bool:
    """Whether a format's text or an information's or parameter's key is ASCII as it must be
    (checked where the message is whole)."""
    payload = data[offset + 3 : offset + 3 + size]
    if len(payload) < size:
        return True
    if kind == ord("F"):
        return _FORMAT.fullmatch(payload) is not None
    if kind in (ord("I"), ord("P")):
        return _KEY.fullmatch(payload[1 : 1 + payload[0]]) is not None
    return True


def read_ulog(path: str | Path) -> FlightLog:
    """Read the quantities of :data:`QUANTITIES` from the ULog ``path``.

    A log cut short (its last message partial) or with corrupt bytes among its data is read as
    far as pyulog reads it, and :attr:`FlightLog.integrity` says so (:func:`integrity`).

    Raises
    ------
    ValueError
        In one line: pyulog is not installed (with what to install), the file does not
        exist or is not a ULog, its header or definitions are corrupt, it is the log of a
        fixed-wing or VTOL vehicle (:func:`check_airframe`), or it has neither a position
        nor an attitude.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{str(path)!r}: no such file")
    pyulog = _pyulog()
    try:
        state = integrity(path.read_bytes())
    except ValueError as error:
        raise ValueError(f"{str(path)!r}: {error}") from None
    if state.get("in_definitions"):
        raise ValueError(f"{str(path)!r}: corrupt ULog: the message at byte "
                         f"{state['corrupt_at']} of its definitions (formats, parameters) cannot "
                         "be read")  # fmt: skip
    # pyulog prints what it meets (corruption, a missing subscription) on stdout: kept.
    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said):
            log = pyulog.ULog(str(path))
    except Exception as error:  # pyulog raises what its parser meets: the file is not one
        raise ValueError(f"{str(path)!r}: not a ULog pyulog reads ({type(error).__name__}: "
                         f"{error})") from None  # fmt: skip
    if log.file_corruption or said.getvalue().strip():
        state = {**state, "complete": False}
    if said.getvalue().strip():
        state["pyulog"] = " ".join(said.getvalue().split())
    check_airframe(log.initial_parameters, path)
    topics: dict[str, list] = {}
    for data in log.data_list:
        topics.setdefault(data.name, []).append(data)
    start = log.start_timestamp
    series, missing = {}, {}
    for quantity in QUANTITIES:
        found = None
        for source in quantity.sources:
            instances = sorted(topics.get(source.topic, ()), key=lambda d: d.multi_id)
            if instances and all(f in instances[0].data for f in source.fields):
                found = (source, instances)
                break
        if found is None:
            missing[quantity.name] = tuple(dict.fromkeys(s.topic for s in quantity.sources))
            continue
        source, instances = found
        data = instances[0].data
        raw = np.column_stack([np.asarray(data[f], dtype=float) for f in source.fields])
        t = (np.asarray(data["timestamp"], dtype=np.int64) - start) / 1e6
        if source.valid is not None:
            kept = source.valid(data)
            if not kept.any():  # a topic of placeholders only (a GPS that never had a fix)
                missing[quantity.name] = (source.topic,)
                continue
            raw, t = raw[kept], t[kept]
        order = np.argsort(t, kind="stable")
        series[quantity.name] = Series(quantity, source, t[order], source.convert(raw)[order],
                                       len(instances))  # fmt: skip
    if "position" not in series and "attitude" not in series:
        raise ValueError(
            f"{str(path)!r}: the log has neither vehicle_local_position nor vehicle_attitude; "
            "nothing to import"
        )
    parameters = {name: log.initial_parameters[name] for name in PARAMETERS
                  if name in log.initial_parameters}  # fmt: skip
    info = {key: value for key, value in log.msg_info_dict.items()
            if key in ("sys_name", "ver_hw", "ver_sw", "ver_sw_release", "sys_uuid")}  # fmt: skip
    if all(s.t[-1] < 0.0 for s in series.values()):
        raise ValueError(f"{str(path)!r}: corrupt ULog header: its start time follows every "
                         "sample")  # fmt: skip
    return FlightLog(path, series, missing, parameters, info,
                     duration=(log.last_timestamp - start) / 1e6, integrity=state)  # fmt: skip


def check_airframe(parameters: dict, path: Path) -> None:
    """Refuse the log of a vehicle that is not a multirotor.

    By ``CA_AIRFRAME`` where the log has it (PX4 1.13 on: the class its control allocation
    flies the vehicle as, :data:`AIRFRAMES`; 0 is a multirotor), else by ``MAV_TYPE``
    (:data:`MULTIROTOR_TYPES`); a log with neither is read. ``SYS_AUTOSTART`` is not used: its
    numbers are not ranges of one kind (PX4's simulation airframes, ROMFS/px4fmu_common/
    init.d-posix/airframes: 4001 the Gazebo x500, 4004 its standard VTOL).
    """
    airframe, kind = parameters.get("CA_AIRFRAME"), parameters.get("MAV_TYPE")
    if airframe is not None and int(airframe) != 0:
        name = AIRFRAMES.get(int(airframe), "vehicle that is not a multirotor")
        raise ValueError(f"{str(path)!r}: the log of a {name} (CA_AIRFRAME {int(airframe)}): "
                         "quadsim imports multirotors (CA_AIRFRAME 0)")  # fmt: skip
    if airframe is None and kind is not None and int(kind) not in MULTIROTOR_TYPES:
        name = WINGED_TYPES.get(int(kind), "vehicle that is not a multirotor")
        raise ValueError(f"{str(path)!r}: the log of a {name} (MAV_TYPE {int(kind)}): quadsim "
                         "imports multirotors")  # fmt: skip
