"""A flight recorded as a table (CSV or Parquet), read by a small TOML column map.

Motion-capture systems and the Crazyflie's client log tables: one row per sample, a time
column and named columns. A **map** says which of the table's columns are which of quadsim's
(docs/flight-logs.md, "Tables"):

.. code-block:: toml

    time = "timestamp"     # the time column
    time_unit = "ms"       # s, ms, us or ns
    frame = "z_up"         # z_up: the table's axes are quadsim's (right-handed, z up);
                           # ned: PX4's north-east-down and forward-right-down
    angles = "deg"         # the unit of the Euler angle columns: rad or deg

    [columns]              # quadsim's column = the table's, or {column = ..., scale = ...}
    x = "stateEstimate.x"
    theta = {column = "stabilizer.pitch", scale = -1.0}

The rows are written as they are, on the table's own times (nothing is interpolated), to the
run folder's files by quadsim's column names (:data:`COLUMNS`); vectors and the attitude are
turned into quadsim's frames (:mod:`quadsim.logs.frames`), and a table with Euler angles and no
quaternion gets the quaternion of those angles (quadsim's convention,
:func:`quadsim.physics.dynamics.quaternion_from_euler`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quadsim.io.toml_input import read_toml
from quadsim.logs import frames
from quadsim.physics.dynamics import quaternion_from_euler


def _triples(*names: str) -> tuple[tuple[str, str, str], ...]:
    return tuple((f"{n}x", f"{n}y", f"{n}z") for n in names)


#: quadsim's columns a map may name, by the run folder's file they go to.
COLUMNS = {
    "trajectory": ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r",
                   "qw", "qx", "qy", "qz"),
    "sensors": tuple(f"{n}_{a}" for n in ("accel", "gyro", "mag", "gps", "gps_v", "mocap")
                     for a in "xyz") + ("baro_z", "mocap_q_w", "mocap_q_x", "mocap_q_y",
                                        "mocap_q_z"),
    "inputs": ("motor_0", "motor_1", "motor_2", "motor_3", "x_ref", "y_ref", "z_ref",
               "thrust_ref"),
}  # fmt: skip
#: The vectors turned by a frame: Earth (position, velocity, ...) and body (rates, IMU, field).
VECTORS = (
    ("x", "y", "z"), ("vx", "vy", "vz"), ("p", "q", "r"), ("x_ref", "y_ref", "z_ref"),
    *(tuple(f"{n}_{a}" for a in "xyz") for n in ("accel", "gyro", "mag", "gps", "gps_v", "mocap")),
)  # fmt: skip
QUATERNIONS = (("qw", "qx", "qy", "qz"), ("mocap_q_w", "mocap_q_x", "mocap_q_y", "mocap_q_z"))
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
FRAMES = ("z_up", "ned")
ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0}
_KEYS = ("time", "time_unit", "frame", "angles", "columns")


class MapError(ValueError):
    """A column map or a table it does not fit: one line naming the key or the column."""


def read_map(path: str | Path) -> dict:
    """The column map at ``path``, checked: its keys, units, frame and columns.

    Raises
    ------
    MapError
        Naming the key: an unknown key or quadsim column, a bad unit or frame, a column
        entry that is not a name or {column, scale}.
    """
    document = read_toml(path, MapError, "column map")
    where = str(path)
    unknown = sorted(set(document) - set(_KEYS))
    if unknown:
        raise MapError(f"{where}: unknown key {unknown[0]!r}; a map has {', '.join(_KEYS)}")
    if not isinstance(document.get("time"), str):
        raise MapError(f"{where}: time: give the table's time column, a string")
    choices = (("time_unit", TIME_UNITS, "s"), ("frame", FRAMES, "z_up"),
               ("angles", ANGLE_UNITS, "rad"))  # fmt: skip
    checked = {"time": document["time"]}
    for key, allowed, default in choices:
        value = document.get(key, default)
        if value not in allowed:
            raise MapError(f"{where}: {key}: {value!r} is not one of {', '.join(allowed)}")
        checked[key] = value
    known = {name for names in COLUMNS.values() for name in names}
    columns = document.get("columns")
    if not isinstance(columns, dict) or not columns:
        raise MapError(f"{where}: [columns]: map at least one of quadsim's columns")
    checked["columns"] = {}
    for name, entry in columns.items():
        if name not in known:
            raise MapError(f"{where}: columns.{name}: not one of quadsim's columns "
                           "(docs/flight-logs.md, \"Tables\")")  # fmt: skip
        if isinstance(entry, str):
            entry = {"column": entry}
        scale = entry.get("scale", 1.0) if isinstance(entry, dict) else None
        if (not isinstance(entry, dict) or set(entry) - {"column", "scale"}
                or not isinstance(entry.get("column"), str)
                or isinstance(scale, bool) or not isinstance(scale, int | float)
                or not math.isfinite(scale)):  # fmt: skip
            raise MapError(f"{where}: columns.{name}: give the table's column name, or "
                           "{column = \"...\", scale = <finite number>}")  # fmt: skip
        checked["columns"][name] = (entry["column"], float(scale))
    return checked


def _read(path: Path) -> dict:
    """The table's columns (name -> array): CSV by numpy, Parquet by pyarrow."""
    if path.suffix.lower() == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise MapError("a Parquet table needs pyarrow: pip install 'quadsim[sweep]'") from None
        table = pq.read_table(path)
        return {name: table.column(name).to_numpy(zero_copy_only=False)
                for name in table.column_names}  # fmt: skip
    try:
        data = np.genfromtxt(path, delimiter=",", names=True, dtype=float, deletechars="",
                             replace_space=" ", encoding="utf-8")  # fmt: skip
    except (OSError, ValueError) as error:
        raise MapError(f"{path}: not a table of numbers ({error})") from None
    if data.dtype.names is None:
        raise MapError(f"{path}: no header row of column names")
    return {name: np.atleast_1d(data[name]) for name in data.dtype.names}


def read_table_log(path: str | Path, mapping: dict) -> dict[str, dict]:
    """The run folder's tables (file kind -> {column -> values}, time ``t`` in s first) of
    the table ``path`` read by the checked ``mapping`` (:func:`read_map`).

    Raises
    ------
    MapError
        Naming the column: one the map names that the table lacks, a time column that is
        not increasing, a value that is not a number.
    """
    path = Path(path)
    if not path.is_file():
        raise MapError(f"{str(path)!r}: no such file")
    raw = _read(path)
    for name, (column, _) in [("time", (mapping["time"], 1.0)), *mapping["columns"].items()]:
        if column not in raw:
            shown = ", ".join(list(raw)[:8]) + (", ..." if len(raw) > 8 else "")
            raise MapError(f"{path}: no column {column!r} (the map's {name}); the table has "
                           f"{shown}")  # fmt: skip
    t = np.asarray(raw[mapping["time"]], dtype=float) * TIME_UNITS[mapping["time_unit"]]
    if t.size == 0 or not np.all(np.isfinite(t)):
        raise MapError(f"{path}: the time column {mapping['time']!r} is empty or not numbers")
    backwards = np.flatnonzero(np.diff(t) <= 0.0)
    if backwards.size:
        # Data row i + 1 is the one that does not increase: line i + 3 of the file (a header).
        raise MapError(f"{path}: the time column {mapping['time']!r} does not increase at line "
                       f"{backwards[0] + 3}")  # fmt: skip
    t = t - t[0]
    values = {name: np.asarray(raw[column], dtype=float) * scale
              for name, (column, scale) in mapping["columns"].items()}  # fmt: skip
    angles = ANGLE_UNITS[mapping["angles"]]
    for name in ("phi", "theta", "psi"):
        if name in values:
            values[name] = values[name] * angles
    if {"phi", "theta", "psi"} <= set(values) and "qw" not in values:
        q = np.vectorize(quaternion_from_euler, otypes=[float] * 4)(
            values["phi"], values["theta"], values["psi"])  # fmt: skip
        values.update(zip(("qw", "qx", "qy", "qz"), q, strict=True))
    if mapping["frame"] == "ned":
        for triple in VECTORS:
            if set(triple) <= set(values):
                turned = frames.earth_vectors(np.column_stack([values[c] for c in triple]))
                values.update(zip(triple, turned.T, strict=True))
        for four in QUATERNIONS:
            if set(four) <= set(values):
                turned = frames.attitudes(np.column_stack([values[c] for c in four]))
                values.update(zip(four, turned.T, strict=True))
    if "qw" in values and (mapping["frame"] == "ned" or not {"phi", "theta", "psi"} <= set(values)):
        # The Euler angles of the (turned) attitude, by quadsim's convention.
        euler = frames.euler_angles(*(values[c] for c in ("qw", "qx", "qy", "qz")))
        values.update(zip(("phi", "theta", "psi"), euler, strict=True))
    tables = {}
    for kind, names in COLUMNS.items():
        kept = {name: values[name] for name in names if name in values}
        if kept or kind == "trajectory":
            tables[kind] = {"t": t, **kept}
    trajectory = tables["trajectory"]
    for name in ("x", "y", "z"):
        trajectory.setdefault(name, np.full(t.size, np.nan))
    return tables
