"""A flight log as a run folder: ``quadsim log FILE.ulg --out DIR``.

The folder has quadsim's format (:mod:`quadsim.io.run_folder`), so that what reads a
simulated flight reads a logged one:

- ``trajectory.csv``: t and the measured state (the autopilot's estimate of position,
  velocity and attitude, the body rates it controls on) in quadsim's frames, with the Euler
  angles of the attitude by quadsim's convention;
- ``sensors.csv``: the IMU's, the barometer's, the magnetometer's and the GPS's readings (its
  fixes in the local frame from its first fix, :func:`local_fixes`);
- ``inputs.csv``: the motors' commands (0-1) and the setpoints;
- ``run.json``: ``"kind": "flight log"``, the log's file, its hardware and software, the
  parameters of :data:`quadsim.logs.ulog.PARAMETERS`, for each quantity the topic it came
  from, its own rate and its gaps, or why it is missing, and whether the file was whole
  (:func:`quadsim.logs.ulog.integrity`).

Every series is resampled to one uniform clock (:mod:`quadsim.logs.resample`): by default at
the rate of the fastest series (its median sample period, rounded to a whole Hz: the IMU's on
PX4), from the first attitude sample to the last; a series has NaN where it did not sample
(before its first sample, after its last, across a gap of more than three of its periods).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from quadsim.io.run_folder import RUN_FILE, SENSORS_FILE, TRAJECTORY_FILE, write_columns, write_json
from quadsim.logs import frames, ulog
from quadsim.logs.resample import GAP_PERIODS, median_period, resample, resample_attitude

#: The quantities that are attitude quaternions (resampled on the sphere, signs kept alike).
ATTITUDES = ("attitude", "mocap_attitude")
#: The motors' commands and the setpoints, one row per clock tick.
INPUTS_FILE = "inputs.csv"
#: The files of each kind, by the quantities' ``file``.
FILES = {"trajectory": TRAJECTORY_FILE, "sensors": SENSORS_FILE, "inputs": INPUTS_FILE}
#: The fastest clock an import makes (Hz), and the most ticks (a day at 1 kHz is 8.6e7).
MAX_RATE = 1000.0
MAX_TICKS = 20_000_000


def clock_of(log: ulog.FlightLog, rate: float | None) -> np.ndarray:
    """The common clock (s): uniform at ``rate`` Hz (default the fastest series' rate, the
    IMU's on PX4, at most :data:`MAX_RATE`), over the attitude's span (else the position's).

    Raises
    ------
    ValueError
        For a rate that is not positive or above :data:`MAX_RATE`, or a clock of more than
        :data:`MAX_TICKS` ticks (checked before it is made).
    """
    base = log.series.get("attitude") or log.series["position"]
    if rate is None:
        fastest = min(median_period(series.t) for series in log.series.values())
        rate = min(float(round(1.0 / fastest)), MAX_RATE)
    if not (math.isfinite(rate) and 0.0 < rate <= MAX_RATE):
        raise ValueError(f"--rate: {rate:g} Hz must be in (0, {MAX_RATE:g}]")
    start, end = float(base.t[0]), float(base.t[-1])
    ticks = math.floor((end - start) * rate + 1e-9) + 1
    if ticks > MAX_TICKS:
        raise ValueError(f"--rate: {rate:g} Hz over {end - start:.6g} s is {ticks} rows, "
                         f"more than {MAX_TICKS}; give a lower rate")  # fmt: skip
    return start + np.arange(ticks) / rate


def _motors(series: ulog.Series, parameters: dict) -> np.ndarray:
    """The motors' commands 0-1: actuator_motors' as they are; actuator_outputs' PWM mapped
    by PWM_MAIN_MIN1/MAX1 (else PWM_MIN/MAX), below the minimum (a stopped motor) 0."""
    if series.source.topic != "actuator_outputs":
        return series.values
    low = parameters.get("PWM_MAIN_MIN1", parameters.get("PWM_MIN"))
    high = parameters.get("PWM_MAIN_MAX1", parameters.get("PWM_MAX"))
    if low is None or high is None or high <= low:
        raise ValueError("actuator_outputs: the log has no PWM_MIN and PWM_MAX to map the "
                         "motors' PWM to 0-1")  # fmt: skip
    return np.clip((series.values - low) / (high - low), 0.0, None)


#: WGS-84's semi-major axis (m) and first eccentricity squared.
WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


def first_fix(fixes: np.ndarray) -> int:
    """The row of the first complete GPS fix (every component finite)."""
    return int(np.flatnonzero(np.all(np.isfinite(fixes), axis=1))[0])


def local_fixes(fixes: np.ndarray) -> np.ndarray:
    """GPS fixes (n, 3) of latitude, longitude (deg) and altitude (m) as positions (n, 3) in
    quadsim's local frame (north, west, up; m) from the first fix.

    The plane tangent at the first fix, by WGS-84's radii of curvature there, meridian
    M = a (1 - e²) / (1 - e² sin² φ0)^(3/2) and prime vertical N = a / √(1 - e² sin² φ0), at
    the fix's height h0: north = (M + h0) Δφ, east = (N + h0) cos φ0 Δλ, up = Δh; over a
    flight's kilometre it is exact to millimetres horizontally (its error grows as the
    distance's square over the Earth's radius), and its up leaves out the Earth's curvature,
    d² / 2R: 2 cm at 500 m.
    """
    fixes = np.asarray(fixes, dtype=float)
    first = fixes[first_fix(fixes)]
    lat0 = np.radians(first[0])
    w = 1.0 - WGS84_E2 * np.sin(lat0) ** 2
    meridian, vertical = WGS84_A * (1.0 - WGS84_E2) / w**1.5, WGS84_A / np.sqrt(w)
    north = (meridian + first[2]) * np.radians(fixes[:, 0] - first[0])
    east = (vertical + first[2]) * np.cos(lat0) * np.radians(fixes[:, 1] - first[1])
    return np.column_stack([north, -east, fixes[:, 2] - first[2]])


#: The tables a column map reads (quadsim.logs.table), by their files' suffix.
TABLE_SUFFIXES = (".csv", ".parquet")


def import_log(
    path: str | Path, out: str | Path, rate: float | None = None, column_map: str | None = None
) -> list[Path]:
    """Write the run folder of the log ``path`` into the folder ``out`` (which must exist;
    ``quadsim log`` gives a temporary one and swaps it in); return the files written.

    A ULog is read by :mod:`quadsim.logs.ulog` and resampled to one clock of ``rate`` Hz; a
    table (CSV or Parquet) by the column map ``column_map`` (:mod:`quadsim.logs.table`), on its
    own rows' times.

    Raises
    ------
    ValueError
        In one line: a table without a map or a ULog with one, and what the readers refuse.
    """
    table = Path(path).suffix.lower() in TABLE_SUFFIXES
    if table != (column_map is not None):
        raise ValueError(
            f"{str(path)!r}: a table (.csv, .parquet) is read with --map MAP.toml"
            if table else f"{str(path)!r}: --map is for a table (.csv, .parquet), not a ULog"
        )  # fmt: skip
    if table:
        return _import_table(Path(path), Path(out), column_map, rate)
    log = ulog.read_ulog(path)
    clock = clock_of(log, rate)
    tables: dict[str, dict] = {name: {"t": clock} for name in FILES}
    record = {}
    for name, series in log.series.items():
        quantity = series.quantity
        period = median_period(series.t)
        gap = GAP_PERIODS * period
        values = _motors(series, log.parameters) if name == "motors" else series.values
        columns = quantity.columns
        if name == "gps":
            values, columns = local_fixes(values), ("gps_x", "gps_y", "gps_z")
        if name in ATTITUDES:
            sampled = resample_attitude(series.t, values, clock, gap)
        else:
            sampled = resample(series.t, values, clock, gap)
        for i, column in enumerate(columns):
            tables[quantity.file][column] = sampled[:, i]
        record[name] = {
            "topic": series.source.topic,
            "fields": list(series.source.fields),
            "samples": int(series.t.size),
            "rate": 1.0 / period if period > 0.0 else None,
            "gaps": int(np.count_nonzero(np.diff(series.t) > gap)),
            "instances": series.instances,
        }
    trajectory = tables["trajectory"]
    if "qw" in trajectory:
        q = [trajectory[c] for c in ("qw", "qx", "qy", "qz")]
        angles = dict(zip(("phi", "theta", "psi"), frames.euler_angles(*q), strict=True))
        # Yaw continuous across ±π, as a simulated flight's.
        angles["psi"] = _unwrapped(angles["psi"])
        # The Euler columns first, as quadsim run writes them; the quaternion after.
        quaternion = {c: trajectory.pop(c) for c in ("qw", "qx", "qy", "qz")}
        trajectory.update(angles)
        rates = {c: trajectory.pop(c) for c in ("p", "q", "r") if c in trajectory}
        trajectory.update(rates)
        trajectory.update(quaternion)
    if "x" not in trajectory:
        for column in ("x", "y", "z"):
            trajectory[column] = np.full(clock.size, np.nan)
    folder = Path(out)
    written = []
    for kind, table in tables.items():
        if len(table) > 1:
            written.append(write_columns(table, folder / FILES[kind]))
    document = {
        "kind": "flight log",
        "log": {
            "file": str(path),
            "format": "ulog",
            "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
            "duration": log.duration,
            **log.info,
        },
        "parameters": log.parameters,
        "clock": {
            "rate": 1.0 / (clock[1] - clock[0]) if clock.size > 1 else None,
            "start": float(clock[0]),
            "samples": int(clock.size),
            "gap_periods": GAP_PERIODS,
        },
        "quantities": record,
        "missing": {name: list(topics) for name, topics in log.missing.items()},
        # A log cut short or with corrupt data is imported as far as it reads: said here.
        "integrity": log.integrity,
        "gps_origin": _gps_origin(log),
        "files": [p.name for p in written],
    }
    written.append(write_json(document, folder / RUN_FILE))
    return written


def _import_table(path: Path, folder: Path, column_map: str, rate: float | None) -> list[Path]:
    """:func:`import_log` of a table: its rows as they are, by the map's columns."""
    from quadsim.logs import table

    if rate is not None:
        raise ValueError("--rate: a table is written on its own rows' times; give no --rate")
    mapping = table.read_map(column_map)
    tables = table.read_table_log(path, mapping)
    written = [write_columns(columns, folder / FILES[kind]) for kind, columns in tables.items()]
    t = tables["trajectory"]["t"]
    document = {
        "kind": "flight log",
        "log": {
            "file": str(path),
            "format": path.suffix.lower().lstrip("."),
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            "duration": float(t[-1]),
            "map": str(column_map),
        },
        "map": {**{k: v for k, v in mapping.items() if k != "columns"},
                "columns": {name: {"column": column, "scale": scale}
                            for name, (column, scale) in mapping["columns"].items()}},
        "clock": {"rate": None, "start": 0.0, "samples": int(t.size), "rule": "the rows' times"},
        "files": [p.name for p in written],
    }  # fmt: skip
    written.append(write_json(document, folder / RUN_FILE))
    return written


def _gps_origin(log: ulog.FlightLog) -> dict | None:
    """The first GPS fix (deg, deg, m): the origin of gps_x, gps_y, gps_z; None without."""
    if "gps" not in log.series:
        return None
    fixes = log.series["gps"].values
    first = fixes[first_fix(fixes)]
    return dict(zip(("latitude", "longitude", "altitude"), map(float, first), strict=True))


def _unwrapped(psi: np.ndarray) -> np.ndarray:
    """Yaw unwrapped where it is defined (NaN rows kept)."""
    out = np.array(psi, dtype=float)
    finite = np.isfinite(out)
    out[finite] = np.unwrap(out[finite])
    return out
