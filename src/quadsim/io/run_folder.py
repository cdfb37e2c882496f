"""A run folder: its files' names, what ``run.json`` holds, the one reader, the attitude.

``quadsim run`` writes a run folder, ``quadsim reproduce`` one per preset;
``quadsim report`` and ``quadsim animate`` read one. This module owns the
format: the names of the files (:data:`TRAJECTORY_FILE`, :data:`RUN_FILE`, ...),
the content of ``run.json`` (:func:`run_document`) and the writing of the two
format files (:func:`write_trajectory`, :func:`write_run_file`; the figures are
drawn by :mod:`quadsim.report`), the reader (:func:`read_run_folder`, which
returns a :class:`RunFolder`) and the body-to-Earth rotations of the logged
attitude (:func:`body_to_earth`).

Every file is written atomically (:mod:`quadsim._util.files`): a reader finds a
file complete or not at all.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim._jit import layout
from quadsim._util.files import atomic_open, json_number
from quadsim.analysis.measure import RunOutcome
from quadsim.physics.dynamics import quaternion_to_rotation, rotation_earth_to_body
from quadsim.physics.mixer import FRAMES
from quadsim.physics.params import PARAM_RANGES, PRESET_NAMES, out_of_range, preset
from quadsim.sim.result import QUATERNION_NAMES, SimulationResult

# --- The files' names ---------------------------------------------------------------------
#: Folder under which ``quadsim run`` writes ``<name>/`` when no ``--out`` is given.
RUN_OUTPUT_ROOT = "out"
#: Every logged sample, one row each (:meth:`SimulationResult.to_csv`); the one file needed.
TRAJECTORY_FILE = "trajectory.csv"
#: The onboard sensors' readings (SimulationResult.sensors), when any sensor is fitted: one
#: row per sample of the fastest, ``nan`` where a sensor did not sample.
SENSORS_FILE = "sensors.csv"
#: Their figure: each reading beside the truth it measures.
SENSORS_FIGURE_FILE = "sensors.png"
#: A flight on an estimator's estimate: the estimate at each IMU sample, its error against
#: the truth and that error's covariance (SimulationResult.estimate), and its figure.
ESTIMATE_FILE = "estimate.csv"
ESTIMATE_FIGURE_FILE = "estimate.png"
#: What was flown and how it ended (:func:`run_document`); ``quadsim reproduce`` writes none.
RUN_FILE = "run.json"
#: The metrics (``quadsim reproduce`` writes them beside its presets' folders).
METRICS_FILE = "metrics.json"
METRICS_TABLE_FILE = "metrics.csv"
#: The 2 x 2 (closed loop) or state (open loop) overview figure.
OVERVIEW_FILE = "responses.png"
#: Formats of each channel's figure, ``<channel>.<format>`` (:func:`channel_figure_file`).
FIGURE_FORMATS = ("png", "svg")
#: ``quadsim report``'s page and ``quadsim animate``'s video, when no ``--out`` is given.
REPORT_FILE = "report.html"
ANIMATION_FILE = "animation.mp4"
#: Columns of the logged attitude and of a tracking run's position reference.
ANGLE_NAMES = ("phi", "theta", "psi")
REFERENCE_NAMES = ("x_ref", "y_ref", "z_ref")
#: Columns every trajectory has.
REQUIRED_COLUMNS = ("t", "x", "y", "z")


def channel_figure_file(channel: str, fmt: str) -> str:
    """The file name of ``channel``'s figure in format ``fmt`` (one of :data:`FIGURE_FORMATS`)."""
    return f"{channel}.{fmt}"


# --- Writing --------------------------------------------------------------------------------
def tracking_document(tracking) -> dict:
    """Tracking metrics as JSON: RMS, maximum and final position error (m), RMS per axis."""
    return {
        "rms": json_number(float(tracking.rms)),
        "max": json_number(float(tracking.max)),
        "final": json_number(float(tracking.final)),
        "rms_axis": [json_number(float(v)) for v in tracking.rms_axis],
    }


def waypoints_document(trajectory) -> dict | None:
    """A trajectory's timed waypoints as JSON, ``{"times": [s], "points": [[x, y, z] m]}``;
    None for a trajectory without waypoints (hover, circle, figure-eight) or none at all."""
    points = getattr(trajectory, "points", None)
    times = getattr(trajectory, "times", None)
    if points is None or times is None:
        return None
    return {
        "times": [float(t) for t in times],
        "points": [[float(v) for v in point] for point in points],
    }


def run_document(outcome: RunOutcome, source: str | None, files: list[str]) -> dict:
    """The content of ``run.json``: what was flown and how the flight ended.

    Keys are documented in ``docs/scenarios.md``; a value that does not exist
    (e.g. the time of the first saturated sample when none was) is null.
    """
    spec, result = outcome.spec, outcome.result
    saturation = result.saturation
    final_state = None
    if result.t.size:
        names = (*layout.STATE_NAMES, *QUATERNION_NAMES)
        values = (*result.states[-1], *result.quaternion[-1])
        final_state = {name: json_number(float(v)) for name, v in zip(names, values, strict=True)}
    return {
        "name": spec.name,
        "description": spec.description,
        "scenario_file": source,
        "preset": spec.preset.name,
        "controller": spec.options.controller,
        "attitude": spec.options.attitude,
        "integrator": spec.options.integrator,
        # The vehicle's geometry, for drawing it (quadsim animate).
        "frame": spec.options.frame,
        "arm_length": spec.preset.vehicle.arm_length,
        "status": result.status,
        "message": result.message,
        "samples": int(result.t.size),
        "record_every": spec.record_every,
        "final_time": json_number(float(result.t[-1])) if result.t.size else None,
        "saturation": {
            "samples": saturation.samples,
            "duration": saturation.duration,
            "first_time": json_number(saturation.first_time),
            "intervals": saturation.intervals,
        },
        "negative_rotor_speed_requests": [
            {"motor": m.motor, "samples": m.samples, "first_time": m.first_time}
            for m in result.motor_infeasibility
        ],
        "final_state": final_state,
        "touchdown": None
        if result.touchdown is None
        else {"time": result.touchdown[0], "speed": result.touchdown[1]},
        "tracking": None if outcome.tracking is None else tracking_document(outcome.tracking),
        "estimation": None
        if outcome.estimation is None
        else estimation_document(outcome.estimation),
        "waypoints": waypoints_document(spec.options.trajectory),
        "files": files,
    }


def write_trajectory(
    result: SimulationResult, folder: str | os.PathLike, columns: tuple[str, ...] | None = None
) -> Path:
    """Write ``result``'s :data:`TRAJECTORY_FILE` into ``folder`` atomically; return its path.

    ``columns`` default to every column of the result (:meth:`SimulationResult.to_csv`).
    """
    path = Path(folder) / TRAJECTORY_FILE
    result.to_csv(path, columns=columns)
    return path


def write_columns(columns: dict, path: str | os.PathLike) -> Path:
    """Write the equal-length arrays ``columns`` (name -> values) as a CSV file with a header
    line at ``path`` atomically (floats in their shortest round-trip form); return its path."""
    path = Path(path)
    names = tuple(columns)
    table = np.column_stack([columns[name] for name in names])
    with atomic_open(path) as handle:
        handle.write(",".join(names) + "\n")
        for row in table.tolist():
            handle.write(",".join(map(repr, row)) + "\n")
    return path


def write_sensors(result: SimulationResult, folder: str | os.PathLike) -> Path:
    """Write ``result``'s sensor readings as :data:`SENSORS_FILE` into ``folder``; the result
    must have some."""
    return write_columns(result.sensors, Path(folder) / SENSORS_FILE)


def write_estimate(result: SimulationResult, folder: str | os.PathLike) -> Path:
    """Write ``result``'s estimate log as :data:`ESTIMATE_FILE` into ``folder``; the result
    must have one."""
    return write_columns(result.estimate, Path(folder) / ESTIMATE_FILE)


def estimation_document(metrics) -> dict:
    """Estimation metrics (:class:`quadsim.analysis.consistency.EstimationMetrics`) as JSON."""
    return {
        "samples": metrics.samples,
        "position_rms": json_number(metrics.position_rms),
        "velocity_rms": json_number(metrics.velocity_rms),
        "attitude_rms": json_number(metrics.attitude_rms),
        "position_rms_axis": [json_number(v) for v in metrics.position_rms_axis],
        "nees_dimension": metrics.nees_dimension,
        "nees_mean": json_number(metrics.nees_mean),
        "nees_band": [json_number(v) for v in metrics.nees_band],
        "nees_inside": json_number(metrics.inside),
    }


def write_json(document: dict, path: str | os.PathLike) -> Path:
    """Write ``document`` as indented JSON (and a line end) to ``path`` atomically."""
    path = Path(path)
    with atomic_open(path) as handle:
        json.dump(document, handle, indent=2)
        handle.write("\n")
    return path


def write_run_file(
    outcome: RunOutcome, folder: str | os.PathLike, source: str | None, files: list[str]
) -> Path:
    """Write :data:`RUN_FILE` (:func:`run_document`) into ``folder`` atomically; return its path.

    ``files`` are the names of the folder's other files; ``quadsim run`` writes this
    file last, so a folder with a ``run.json`` holds every file it lists.
    """
    return write_json(run_document(outcome, source, files), Path(folder) / RUN_FILE)


def listed_files(folder: str | os.PathLike) -> set[str]:
    """The names a folder's ``run.json`` lists, and ``run.json`` itself; empty without a
    readable one (a missing, linked or malformed file lists nothing)."""
    manifest = Path(folder) / RUN_FILE
    if not manifest.is_file() or manifest.is_symlink():
        return set()
    try:
        files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
        return {RUN_FILE, *(name for name in files if isinstance(name, str))}
    except (OSError, ValueError, KeyError, TypeError):
        return set()


# --- Reading ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Trajectory:
    """The columns of a ``trajectory.csv``, by the names of its header row.

    Attributes
    ----------
    columns : tuple of str
        The header's names, in file order.
    values : numpy.ndarray
        Shape (n, len(columns)), float64, one row per sample.
    """

    columns: tuple[str, ...]
    values: np.ndarray

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]

    def __len__(self) -> int:
        return self.values.shape[0]

    def stacked(self, names: tuple[str, ...]) -> np.ndarray | None:
        """The columns ``names`` side by side, shape (n, len(names)); None unless all exist."""
        if not all(name in self for name in names):
            return None
        return np.column_stack([self[name] for name in names])

    def attitude(self, rows=slice(None)) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The logged attitude at ``rows`` (default all), as :func:`body_to_earth` takes it:
        (quaternion (k, 4), None) when the file has qw, qx, qy, qz; else (None, Euler
        angles (k, 3) rad) when it has phi, theta, psi; else (None, None)."""
        quaternion = self.stacked(QUATERNION_NAMES)
        if quaternion is not None:
            return quaternion[rows], None
        angles = self.stacked(ANGLE_NAMES)
        return None, None if angles is None else angles[rows]


def _first_line(error: Exception) -> str:
    """An error's text up to its first line end (numpy's can run over several)."""
    return str(error).splitlines()[0] if str(error) else type(error).__name__


def read_header(path: Path) -> tuple[str, ...]:
    """The names in the header row of the CSV file ``path``, stripped.

    Raises
    ------
    ValueError
        In one line naming the file: not UTF-8 text, cannot be read, or empty.
    """
    try:
        with open(path, encoding="utf-8") as handle:
            header = handle.readline().strip()
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if not header:
        raise ValueError(f"{path}: empty file, no header row")
    return tuple(name.strip() for name in header.split(","))


def read_trajectory(path: str | os.PathLike) -> Trajectory:
    """Read a ``trajectory.csv`` as quadsim writes it: a header row, then numbers.

    Raises
    ------
    ValueError
        In one line, naming the file, when it is not UTF-8 text or cannot be
        read, is empty, its header repeats a name or lacks ``t``, ``x``, ``y`` or
        ``z``, a row is not numbers or has another number of values, or it has
        no sample.
    """
    return read_table(path, REQUIRED_COLUMNS, "a quadsim trajectory")


def read_table(
    path: str | os.PathLike, required=("t",), kind: str = "a quadsim table"
) -> Trajectory:
    """Read any CSV file of a run folder (``sensors.csv``, an imported log's ``inputs.csv``):
    a header row naming at least ``required``, then numbers; as :func:`read_trajectory`.

    Raises
    ------
    ValueError
        As :func:`read_trajectory`, a missing column named with ``kind``.
    """
    path = Path(path)
    columns = read_header(path)
    if len(set(columns)) != len(columns):
        raise ValueError(f"{path}: the header row names a column twice")
    missing = [name for name in required if name not in columns]
    if missing:
        raise ValueError(f"{path}: no column {missing[0]!r} in the header row; is it {kind}?")
    try:
        with warnings.catch_warnings():
            # An empty table (a flight that stopped at once) is refused below, not warned of.
            warnings.simplefilter("ignore", UserWarning)
            values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    except ValueError as error:
        raise ValueError(f"{path}: not a table of numbers ({_first_line(error)})") from None
    if values.size == 0:
        raise ValueError(f"{path}: no samples")
    if values.shape[1] != len(columns):
        raise ValueError(
            f"{path}: {values.shape[1]} values a row but {len(columns)} names in the header"
        )
    return Trajectory(columns, values)


def read_json_object(path: Path) -> dict | None:
    """The JSON object in ``path``, or None if there is no such file.

    Raises
    ------
    ValueError
        Naming the file, when it cannot be read, is not valid JSON (or not
        UTF-8) or is not a JSON object.
    """
    if not path.exists():
        return None
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeError, ValueError) as error:
        raise ValueError(f"{path}: not valid JSON ({error})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a JSON object")
    return document


@dataclass(frozen=True)
class Vehicle:
    """The vehicle's geometry that a run folder records, for drawing it.

    Attributes
    ----------
    frame : str
        "+" or "x".
    arm_length : float
        Centre of gravity to rotor axis (m).
    notes : tuple of str
        What had to be assumed (a folder whose ``run.json`` does not record it).
    """

    frame: str
    arm_length: float
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunFolder:
    """A run folder as read (:func:`read_run_folder`).

    Attributes
    ----------
    path : Path
        The folder.
    trajectory : Trajectory
    run : dict or None
        ``run.json`` (``quadsim run`` writes it; ``quadsim reproduce``'s folders have none).
    metrics : dict or None
        ``metrics.json`` of the folder, else of its parent (``quadsim reproduce``
        writes it beside the presets' folders), else None.
    scenario_file : str or None
        The scenario file ``run.json`` names.
    scenario_text : str or None
        Its text, when that file is found from the current folder.
    """

    path: Path
    trajectory: Trajectory
    run: dict | None
    metrics: dict | None
    scenario_file: str | None = None
    scenario_text: str | None = None

    @property
    def run_path(self) -> Path:
        """Where ``run.json`` is (or would be)."""
        return self.path / RUN_FILE

    @property
    def name(self) -> str:
        """The run's name (``run.json``), else the folder's."""
        name = (self.run or {}).get("name")
        return name if isinstance(name, str) and name else self.path.resolve().name

    def vehicle(self) -> Vehicle:
        """Frame and arm length from ``run.json``; the seed's for a folder that does not
        record them (older folders, and ``quadsim reproduce``'s, fly a preset).

        Raises
        ------
        ValueError
            Naming ``run.json`` and the key: a frame not one of
            :data:`quadsim.physics.mixer.FRAMES`, an arm length that is not a
            positive number or outside a vehicle's range.
        """
        document, path = self.run or {}, self.run_path
        notes = []
        frame = document.get("frame")
        if frame is None:
            frame = "+"
            notes.append("frame")
        elif frame not in FRAMES:
            raise ValueError(f"{path}: frame must be one of {', '.join(FRAMES)}; got {frame!r}")
        arm = document.get("arm_length")
        if arm is None:
            name = document.get("preset")
            arm = preset(name if name in PRESET_NAMES else "script").vehicle.arm_length
            notes.append("arm_length")
        elif isinstance(arm, bool) or not isinstance(arm, int | float) or not (0 < arm < math.inf):
            raise ValueError(f"{path}: arm_length must be a positive number of m; got {arm!r}")
        elif (reason := out_of_range("arm_length", arm)) is not None:
            # A hand-edited folder: a drawing is sized from the arm, which must be a
            # vehicle's (the range of the scenario key vehicle.arm_length), or it overflows.
            low, high = PARAM_RANGES["arm_length"]
            raise ValueError(
                f"{path}: arm_length {reason} (a vehicle's arm: {low:g} to {high:g} m)"
            )
        told = ()
        if notes:
            told = (
                f"run.json does not record the vehicle's {' and '.join(notes)}: "
                f"drawn as a '{frame}' frame with {float(arm):g} m arms (the seed's)",
            )
        return Vehicle(frame, float(arm), told)

    def waypoints(self) -> np.ndarray | None:
        """The trajectory's waypoints (m), shape (k, 3), from ``run.json``; None without.

        Raises
        ------
        ValueError
            Naming ``run.json``, for waypoints that are not finite [x, y, z] triples.
        """
        waypoints = (self.run or {}).get("waypoints")
        if waypoints is None:
            return None
        try:
            points = np.array(waypoints["points"], dtype=float)
        except (TypeError, KeyError, ValueError):
            raise ValueError(
                f"{self.run_path}: waypoints must be {{'points': [[x, y, z], ...]}}"
            ) from None
        if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
            raise ValueError(f"{self.run_path}: waypoints.points must be finite [x, y, z] triples")
        return points


def is_run_folder(folder: str | os.PathLike) -> bool:
    """True if ``folder`` holds a ``trajectory.csv``."""
    return (Path(folder) / TRAJECTORY_FILE).is_file()


def read_run_folder(folder: str | os.PathLike) -> RunFolder:
    """Read a run folder: ``trajectory.csv``, and ``run.json`` and ``metrics.json`` when there.

    Parameters
    ----------
    folder : path-like
        A folder ``quadsim run`` (or ``quadsim reproduce``, one per preset) wrote.

    Returns
    -------
    RunFolder

    Raises
    ------
    ValueError
        In one line, naming the folder or file: no such folder, no
        ``trajectory.csv``, a malformed one (:func:`read_trajectory`), or a
        ``run.json`` or ``metrics.json`` that is not a JSON object.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{str(folder)!r} is not a folder")
    if not is_run_folder(folder):
        raise ValueError(
            f"{str(folder)!r} holds no {TRAJECTORY_FILE}; give a folder that quadsim run wrote"
        )
    trajectory = read_trajectory(folder / TRAJECTORY_FILE)
    run = read_json_object(folder / RUN_FILE)
    metrics = read_json_object(folder / METRICS_FILE)
    if metrics is None and run is None:
        # quadsim reproduce: <out>/<preset>/trajectory.csv beside <out>/metrics.json.
        parent = read_json_object(folder.parent / METRICS_FILE)
        if parent is not None and folder.name in parent:
            metrics = {folder.name: parent[folder.name]}
    source = run.get("scenario_file") if run else None
    text = None
    if isinstance(source, str) and source:
        # run.json names the file as it was given, relative to the folder quadsim ran in.
        try:
            text = Path(source).read_text(encoding="utf-8")
        except (OSError, UnicodeError):
            text = None
    return RunFolder(folder, trajectory, run, metrics, source, text)


# --- Attitude -----------------------------------------------------------------------------
def body_to_earth(
    quaternion: np.ndarray | None = None, angles: np.ndarray | None = None
) -> np.ndarray | None:
    """Rotation matrices body to Earth, shape (k, 3, 3), of a logged attitude; None without.

    The equations of the flight (:mod:`quadsim.physics.dynamics`): for quaternions
    (qw, qx, qy, qz), scalar first, shape (k, 4), normalised first (a file's may
    have been rounded; a zero one is left as it is),
    :func:`~quadsim.physics.dynamics.quaternion_to_rotation` evaluated on all
    rows at once; else for Euler angles (phi, theta, psi) (rad), shape (k, 3), the
    transpose of the seed's R_e^b of eq. (13)
    (:func:`~quadsim.physics.dynamics.rotation_earth_to_body`, compiled, with the
    flight's own sine and cosine, row by row).
    """
    if quaternion is not None:
        w, x, y, z = np.asarray(quaternion, dtype=np.float64).T
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        norm[norm == 0.0] = 1.0
        # The pure-Python body of the compiled function works on arrays element by element
        # (under NUMBA_DISABLE_JIT=1 the function is that body, without py_func).
        rotation = getattr(quaternion_to_rotation, "py_func", quaternion_to_rotation)
        rows = rotation(w / norm, x / norm, y / norm, z / norm)
        return np.moveaxis(np.array(rows, dtype=np.float64), -1, 0)
    if angles is not None:
        out = np.empty((len(angles), 3, 3))
        for k, (phi, theta, psi) in enumerate(np.asarray(angles, dtype=np.float64)):
            out[k] = np.array(rotation_earth_to_body(phi, theta, psi)).T
        return out
    return None
