"""``quadsim report``: one self-contained, interactive HTML page of a run's folder.

The page holds the flight's 3D path with a play button and a time slider, the
time series of the states, inputs and rotor speeds on one shared (linked) time
axis, the metrics table and the scenario. plotly draws the plots; its
JavaScript bundle is embedded in the page, so the file opens with no network
and can be mailed or archived as it is.

plotly is the optional ``view`` extra (``pip install 'quadsim[view]'``). This
module imports it only inside the functions that build figures, so that the
command can check the folder and say what to install before anything needs it.
The page builder (:func:`build_page`, :class:`Section`) is shared with a
sweep's report, :mod:`quadsim.sweep.html`.

Sizes. A browser keeps every point of every trace in memory and redraws them
all on each zoom, so long records are decimated for the page only (the CSV
keeps every sample):

- each time series keeps at most :data:`MAX_POINTS` points: the first and last
  samples and, for each of ``(MAX_POINTS - 2) // 2`` equal buckets of samples
  between them, the sample with the smallest and the one with the largest
  value (min-max decimation), so peaks, spikes and steps stay visible;
- the 3D path keeps at most :data:`MAX_POINTS` samples evenly spaced in index,
  first and last included;
- the animation has at most :data:`MAX_FRAMES` frames, evenly spaced in index,
  first and last included; a frame moves only the vehicle's marker.
"""

from __future__ import annotations

import html
import importlib
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadsim._util.files import atomic_open, check_writable_file
from quadsim._util.outputs import claim_file
from quadsim.sim.result import MOTOR_NAMES, QUATERNION_NAMES

#: Default file name of a report, written into the folder reported on.
REPORT_FILE = "report.html"
#: Files of a run's folder that the report reads (only the first is required).
TRAJECTORY_FILE = "trajectory.csv"
RUN_FILE = "run.json"
METRICS_FILE = "metrics.json"
#: Most points of one trace on the page (see the module's docstring).
MAX_POINTS = 5000
#: Most frames of the 3D animation.
MAX_FRAMES = 200
#: Marks the pages quadsim writes: ``--out`` replaces such a file, and no other.
GENERATOR = "quadsim report"
_GENERATOR_TAG = f'<meta name="generator" content="{GENERATOR}">'
#: Bytes read from an existing ``--out`` file to recognise one of our pages.
_HEAD_BYTES = 4096
#: The plotly template every figure uses (light, no coloured background).
TEMPLATE = "plotly_white"
#: Options of every plot: no plotly logo, resizing with the window.
PLOT_CONFIG = {"displaylogo": False, "responsive": True}
#: Height (px) of one row of the time series.
ROW_HEIGHT = 230
#: Height (px) of the 3D plot.
PATH_HEIGHT = 620
#: Id of the time series' plot, which the 3D plot's animation moves a time cursor on.
TIME_SERIES_ID = "quadsim-time-series"
PATH_ID = "quadsim-path"
#: Shortest and longest time one animation frame is shown (ms): real time within these.
FRAME_MS = (30.0, 100.0)


class MissingViewExtraError(ValueError):
    """A report was asked for without plotly installed; the text says what to install."""


def require_view_extra() -> None:
    """Raise :class:`MissingViewExtraError` unless plotly can be imported."""
    try:
        importlib.import_module("plotly")
    except ImportError:
        raise MissingViewExtraError(
            "reports need plotly (the view extra): pip install 'quadsim[view]'"
        ) from None


# --- Reading a run's folder --------------------------------------------------------------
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


def read_trajectory(path: str | os.PathLike) -> Trajectory:
    """Read a ``trajectory.csv`` as quadsim writes it: a header row, then numbers.

    Raises
    ------
    ValueError
        Naming the file, when it is empty, its header repeats a name or lacks
        ``t``, ``x``, ``y`` or ``z``, a row is not numbers, or it has no sample.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as handle:
            header = handle.readline().strip()
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if not header:
        raise ValueError(f"{path}: empty file, no header row")
    columns = tuple(name.strip() for name in header.split(","))
    if len(set(columns)) != len(columns):
        raise ValueError(f"{path}: the header row names a column twice")
    missing = [name for name in ("t", "x", "y", "z") if name not in columns]
    if missing:
        raise ValueError(f"{path}: no column {missing[0]!r} in the header row")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    except ValueError as error:
        raise ValueError(f"{path}: not a table of numbers ({error})") from None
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
        Naming the file, when it is not a JSON object.
    """
    if not path.is_file():
        return None
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeError, ValueError) as error:
        raise ValueError(f"{path}: not JSON ({error})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a JSON object")
    return document


@dataclass(frozen=True)
class RunFolder:
    """What a report shows of a run's folder.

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


def is_run_folder(folder: str | os.PathLike) -> bool:
    """True if ``folder`` holds a ``trajectory.csv``."""
    return (Path(folder) / TRAJECTORY_FILE).is_file()


def read_run_folder(folder: str | os.PathLike) -> RunFolder:
    """Read the files of a run's folder that a report shows.

    Raises
    ------
    ValueError
        For a missing or malformed ``trajectory.csv``, or a ``run.json`` or
        ``metrics.json`` that is not a JSON object.
    """
    folder = Path(folder)
    if not is_run_folder(folder):
        raise ValueError(f"{folder}: no {TRAJECTORY_FILE}")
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


# --- Decimation ------------------------------------------------------------------------
def min_max_indices(values: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` samples of ``values`` that keep its shape.

    The first and last samples, and in each of ``(max_points - 2) // 2`` equal
    buckets of the samples between them the smallest and the largest value
    (NaN ignored), in increasing order. All indices when there are few enough.

    Parameters
    ----------
    values : numpy.ndarray
        Shape (n,).
    max_points : int
        At least 4.
    """
    n = values.shape[0]
    if n <= max_points:
        return np.arange(n)
    buckets = (max_points - 2) // 2
    inner = values[1:-1]
    size = -(-inner.shape[0] // buckets)
    # Pad to whole buckets with the last value; argmin/argmax then work on a 2-D view.
    padded = np.concatenate((inner, np.full(size * buckets - inner.shape[0], inner[-1])))
    blocks = padded.reshape(buckets, size)
    offsets = np.arange(buckets) * size
    low = np.where(np.isnan(blocks), np.inf, blocks).argmin(axis=1) + offsets
    high = np.where(np.isnan(blocks), -np.inf, blocks).argmax(axis=1) + offsets
    picked = np.concatenate(([0], np.minimum(np.concatenate((low, high)) + 1, n - 2), [n - 1]))
    return np.unique(picked)


def run_ends(values: np.ndarray) -> np.ndarray:
    """Indices of the first and last sample of every run of equal values, in order.

    A line through them is the line through every sample (linear between
    samples, flat along a run), so dropping the rest loses nothing: a setpoint
    that steps once keeps four samples, a column of zeros two.
    """
    n = values.shape[0]
    if n <= 2:
        return np.arange(n)
    same = values[1:] == values[:-1]  # NaN is never equal: NaN samples are all kept
    keep = np.ones(n, dtype=bool)
    keep[1:-1] = ~(same[:-1] & same[1:])
    return np.flatnonzero(keep)


def decimation_indices(values: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """The samples a time series keeps on the page: :func:`run_ends`, then, if more than
    ``max_points`` remain, :func:`min_max_indices` of those."""
    kept = run_ends(values)
    if kept.shape[0] > max_points:
        kept = kept[min_max_indices(values[kept], max_points)]
    return kept


def _display(values: np.ndarray) -> np.ndarray:
    """``values`` as float32 for the page: 7 significant digits, more than a plot or its
    hover text (6 digits) shows, in half the bytes of float64 (plotly writes them base64)."""
    return np.asarray(values, dtype=np.float32)


def even_indices(n: int, count: int) -> np.ndarray:
    """At most ``count`` indices of ``range(n)`` evenly spaced, first and last included."""
    if n <= count:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, count)).astype(np.int64))


# --- Attitude ----------------------------------------------------------------------------
def body_to_earth(trajectory: Trajectory, rows: np.ndarray) -> np.ndarray | None:
    """Rotation matrices body -> Earth at ``rows``, shape (len(rows), 3, 3), or None.

    From the quaternion columns (scalar first, body to Earth) when the file has
    them, else from the Euler angles (yaw, pitch, roll: R = Rz(ψ) Ry(θ) Rx(φ),
    the transpose of the seed's R_e^b), else None.
    """
    if all(name in trajectory for name in QUATERNION_NAMES):
        w, x, y, z = (trajectory[name][rows] for name in QUATERNION_NAMES)
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        norm[norm == 0.0] = 1.0
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        return np.stack(
            (
                np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), -1),
                np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), -1),
                np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), -1),
            ),
            axis=1,
        )
    if all(name in trajectory for name in ("phi", "theta", "psi")):
        phi, theta, psi = (trajectory[name][rows] for name in ("phi", "theta", "psi"))
        cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                                  np.cos(psi), np.sin(psi))  # fmt: skip
        return np.stack(
            (
                np.stack((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf), -1),
                np.stack((sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf), -1),
                np.stack((-st, ct * sf, ct * cf), -1),
            ),
            axis=1,
        )
    return None


# --- Figures -----------------------------------------------------------------------------
def _cube_ranges(points: np.ndarray, margin: float) -> list[list[float]]:
    """Equal ranges about each axis' middle that hold ``points`` (n, 3) and ``margin``.

    Equal ranges keep the path's true proportions; a path along one axis (the
    seed's climb) would otherwise be stretched into a cube.
    """
    finite = points[np.isfinite(points).all(axis=1)]
    if not finite.size:
        finite = np.zeros((1, 3))
    low, high = finite.min(axis=0), finite.max(axis=0)
    half = max(float((high - low).max()) / 2.0 + margin, 0.25)
    middle = (low + high) / 2.0
    return [[float(m - half), float(m + half)] for m in middle]


def _vehicle(centre: np.ndarray, rotation: np.ndarray | None, arm: float) -> tuple:
    """Line coordinates of the vehicle's cross (None-separated) and of its nose.

    The cross is the body's x and y axes, ``arm`` (m) each way, with a short
    stub along body z; the nose is the arm along body +x, drawn apart so the
    heading shows.
    """
    if rotation is None:
        return ([[float(v)] for v in centre], [[float(v)] for v in centre])
    ex, ey, ez = (rotation[:, i] * arm for i in range(3))
    ends = (centre - ex, centre, None, centre + ey, centre - ey, None, centre, centre + 0.5 * ez)
    cross = [[None if p is None else float(p[axis]) for p in ends] for axis in range(3)]
    nose = [[float(centre[axis]), float(centre[axis] + ex[axis])] for axis in range(3)]
    return cross, nose


def path_figure(trajectory: Trajectory, title: str = "") -> tuple[dict, np.ndarray]:
    """The 3D path coloured by time, with the vehicle animated along it.

    Play and pause buttons and a time slider step through at most
    :data:`MAX_FRAMES` frames; each frame moves the vehicle's cross (body x and
    y axes, the nose red, drawn at a scale of the path's size, not the
    vehicle's) and its centre. Frames play at real time within
    :data:`FRAME_MS` per frame.

    Returns
    -------
    figure : dict
        The plotly figure as a dict: its data and layout validated by plotly,
        its frames added as plain lists afterwards (200 frames of validated
        plotly objects take about a second to build; these take milliseconds).
    frame_times : numpy.ndarray
        The time of each frame (s).
    """
    import plotly.graph_objects as go

    t = trajectory["t"]
    points = np.column_stack([trajectory[name] for name in ("x", "y", "z")])
    ranges = _cube_ranges(points, 0.0)
    arm = 0.06 * (ranges[0][1] - ranges[0][0])
    # Fixed ranges, the vehicle's cross included: plotly would rescale the scene every frame.
    ranges = _cube_ranges(points, arm)
    shown = even_indices(len(t), MAX_POINTS)
    frames_at = even_indices(len(t), MAX_FRAMES)
    rotations = body_to_earth(trajectory, frames_at)

    def vehicle(k: int) -> list[dict]:
        centre = points[frames_at[k]]
        cross, nose = _vehicle(centre, None if rotations is None else rotations[k], arm)
        marker = [[float(v)] for v in centre]
        return [dict(zip("xyz", coordinates, strict=True)) for coordinates in (cross, nose, marker)]

    first = vehicle(0)
    path = go.Scatter3d(
        x=_display(points[shown, 0]), y=_display(points[shown, 1]), z=_display(points[shown, 2]),
        # No legend entry: plotly.js cannot draw one for a line coloured by an array (it
        # warns on the console); the colour bar names it.
        mode="lines", name="path", showlegend=False,
        line={"color": _display(t[shown]), "colorscale": "Viridis", "width": 4,
              "colorbar": {"title": {"text": "t (s)"}, "thickness": 14, "x": 1.0}},
        customdata=_display(t[shown]),
        hovertemplate="t = %{customdata:.3f} s<br>x = %{x:.4g} m<br>y = %{y:.4g} m"
        "<br>z = %{z:.4g} m<extra></extra>",
    )  # fmt: skip
    ends = go.Scatter3d(
        x=points[[0, -1], 0], y=points[[0, -1], 1], z=points[[0, -1], 2], mode="markers+text",
        text=["start", "end"], textposition="top center", name="start, end",
        marker={"size": 3, "color": "#555555"}, hoverinfo="skip",
    )  # fmt: skip
    moving = [
        go.Scatter3d(**first[0], mode="lines", line={"color": "#333333", "width": 6},
                     name="vehicle", hoverinfo="skip"),
        go.Scatter3d(**first[1], mode="lines", line={"color": "#d62728", "width": 8},
                     name="nose (body +x)", hoverinfo="skip"),
        go.Scatter3d(**first[2], mode="markers", marker={"size": 4, "color": "#d62728"},
                     showlegend=False, hoverinfo="skip"),
    ]  # fmt: skip
    names = [str(k) for k in range(len(frames_at))]
    frame_seconds = (t[-1] - t[0]) / max(len(frames_at) - 1, 1)
    frame_ms = float(np.clip(1000.0 * frame_seconds, *FRAME_MS))
    figure = go.Figure(data=[path, ends, *moving])
    play = {"frame": {"duration": frame_ms, "redraw": True}, "fromcurrent": True,
            "transition": {"duration": 0}, "mode": "immediate"}  # fmt: skip
    pause = {"frame": {"duration": 0, "redraw": False}, "mode": "immediate",
             "transition": {"duration": 0}}  # fmt: skip
    speed = frame_seconds * 1000.0 / frame_ms
    figure.update_layout(
        template=TEMPLATE,
        title={"text": title},
        height=PATH_HEIGHT,
        margin={"l": 0, "r": 0, "t": 40 if title else 10, "b": 0},
        legend={"x": 0.0, "y": 1.0},
        scene={
            "xaxis": {"title": {"text": "x (m)"}, "range": ranges[0]},
            "yaxis": {"title": {"text": "y (m)"}, "range": ranges[1]},
            "zaxis": {"title": {"text": "z (m), up"}, "range": ranges[2]},
            "aspectmode": "cube",
        },
        updatemenus=[{
            "type": "buttons", "direction": "left", "x": 0.0, "y": 0.0, "xanchor": "left",
            "yanchor": "top", "pad": {"t": 10, "r": 10}, "showactive": False,
            "buttons": [
                {"label": "▶ Play", "method": "animate", "args": [None, play]},
                {"label": "❚❚ Pause", "method": "animate", "args": [[None], pause]},
            ],
        }],
        sliders=[{
            "active": 0, "x": 0.16, "len": 0.84, "y": 0.0, "yanchor": "top",
            "pad": {"t": 10, "b": 10}, "ticklen": 0, "minorticklen": 0,
            # 200 tick labels would overlap: only the current value is written.
            "font": {"color": "rgba(0,0,0,0)"},
            "currentvalue": {"prefix": "t = ", "suffix": " s", "font": {"size": 13},
                             "xanchor": "left"},
            "steps": [
                {"label": f"{t[row]:.3f}", "method": "animate",
                 "args": [[names[k]], {"frame": {"duration": 0, "redraw": True},
                                       "mode": "immediate", "transition": {"duration": 0}}]}
                for k, row in enumerate(frames_at)
            ],
        }],
        annotations=[{
            "text": f"{len(frames_at)} frames, {speed:.2g}x real time",
            "showarrow": False, "xref": "paper", "yref": "paper", "x": 1.0, "y": 0.0,
            "xanchor": "right", "yanchor": "bottom", "font": {"size": 11, "color": "#666"},
        }],
    )  # fmt: skip
    document = figure.to_dict()
    # A frame restyles the vehicle's three traces (2, 3, 4) with new coordinates only.
    document["frames"] = [
        {"name": names[k], "traces": [2, 3, 4], "data": vehicle(k)} for k in range(len(frames_at))
    ]
    return document, t[frames_at]


@dataclass(frozen=True)
class Row:
    """One row of the time series: its label with unit, and columns (dashed ones last)."""

    label: str
    columns: tuple[str, ...]
    dashed: tuple[str, ...] = ()


#: The rows of the time series, in page order; a row is drawn when a column of it exists.
ROWS = (
    Row("position (m)", ("x", "y", "z"), ("z_des",)),
    Row("velocity (m/s)", ("vx", "vy", "vz")),
    Row("Euler angles (rad)", ("phi", "theta", "psi"), ("phi_des", "theta_des", "psi_des")),
    Row("body rates (rad/s)", ("p", "q", "r")),
    Row("thrust U1 (N)", ("U1",), ("U1_applied",)),
    Row("torques U2-U4 (N m)", ("U2", "U3", "U4"), ("U2_applied", "U3_applied", "U4_applied")),
    Row("rotor speeds (rad/s)", MOTOR_NAMES),
    Row("quaternion", QUATERNION_NAMES),
    Row("wind (m/s)", ("wind_x", "wind_y", "wind_z")),
    Row("allocation saturated (0/1)", ("saturated",)),
)
#: Columns never drawn: the squared rotor speeds repeat the rotor speeds (w = ±sqrt|w²|).
NOT_DRAWN = ("w1_sq", "w2_sq", "w3_sq", "w4_sq")
#: Rows drawn only when a value is not zero (the seed's model has no wind, never saturates).
ONLY_IF_NONZERO = ("wind (m/s)", "allocation saturated (0/1)")


def time_series_rows(trajectory: Trajectory, attitude: str | None) -> list[tuple[Row, list]]:
    """The rows to draw and their columns, solid then dashed.

    A dashed column (a setpoint, an applied input) is left out when it is all
    zeros beside a zero step (an open-loop flight's setpoints) or equal to its
    solid column (an ideal actuator applies what is commanded). The quaternion
    row is drawn for the quaternion body only (for the Euler-angle body it is
    derived from the angles). Columns of the file in no row get a last row.
    """
    drawn = []
    used = set(NOT_DRAWN) | {"t"}
    for row in ROWS:
        used.update(row.columns + row.dashed)
        columns = [name for name in row.columns if name in trajectory]
        if not columns or (row.label == "quaternion" and attitude != "quaternion"):
            continue
        if row.label in ONLY_IF_NONZERO and not any(np.any(trajectory[c] != 0) for c in columns):
            continue
        dashed = []
        for name in row.dashed:
            if name not in trajectory:
                continue
            values = trajectory[name]
            solid = name.removesuffix("_applied").removesuffix("_des")
            if name.endswith("_applied") and solid in trajectory:
                if np.array_equal(values, trajectory[solid], equal_nan=True):
                    continue
            elif not np.any(values != 0):
                continue
            dashed.append(name)
        drawn.append((row, columns + dashed))
    others = [name for name in trajectory.columns if name not in used]
    if others:
        drawn.append((Row("other columns", tuple(others)), others))
    return drawn


def time_series_figure(trajectory: Trajectory, attitude: str | None = None):
    """States, inputs and rotor speeds against time, one row per quantity.

    Every row shares one time axis (zooming or panning one zooms them all), and
    a vertical line marks the 3D animation's time. Each trace keeps at most
    :data:`MAX_POINTS` points (:func:`min_max_indices`).

    Returns
    -------
    plotly.graph_objects.Figure
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows = time_series_rows(trajectory, attitude)
    t = trajectory["t"]
    figure = make_subplots(
        rows=len(rows), cols=1, shared_xaxes=True, vertical_spacing=0.18 / len(rows),
        subplot_titles=[row.label for row, _ in rows],
    )  # fmt: skip
    palette = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")
    for number, (row, columns) in enumerate(rows, start=1):
        legend = "legend" if number == 1 else f"legend{number}"
        for index, name in enumerate(columns):
            dashed = name in row.dashed
            colour_of = row.columns.index(name.split("_")[0]) if dashed else index
            keep = decimation_indices(trajectory[name])
            figure.add_trace(
                go.Scatter(
                    x=_display(t[keep]), y=_display(trajectory[name][keep]), name=name,
                    mode="lines",
                    line={"color": palette[colour_of % len(palette)], "width": 1.5,
                          "dash": "dash" if dashed else "solid"},
                    legend=legend,
                    hovertemplate=f"{name} = %{{y:.6g}}<extra></extra>",
                ),
                row=number, col=1,
            )  # fmt: skip
        # Each row's legend beside the row: the domain is where make_subplots put it.
        domain = figure.layout[f"yaxis{'' if number == 1 else number}"].domain
        figure.layout[legend] = {"x": 1.01, "y": domain[1], "yanchor": "top",
                                 "xanchor": "left", "tracegroupgap": 2}  # fmt: skip
    figure.update_xaxes(showspikes=True, spikemode="across", spikethickness=1)
    figure.update_xaxes(title={"text": "t (s)"}, row=len(rows), col=1)
    figure.update_layout(
        template=TEMPLATE,
        height=ROW_HEIGHT * len(rows) + 80,
        margin={"l": 60, "r": 130, "t": 40, "b": 50},
        hovermode="x unified",
        # The 3D animation's time, moved by the page's script.
        shapes=[{"type": "line", "xref": "x", "yref": "paper", "x0": float(t[0]),
                 "x1": float(t[0]), "y0": 0, "y1": 1,
                 "line": {"color": "#d62728", "width": 1, "dash": "dot"}}],
    )  # fmt: skip
    return figure


# --- Tables -------------------------------------------------------------------------------
#: Units of the metrics' keys (``metrics.json``; the step ones are in the channel's unit).
METRIC_UNITS = {
    "t98": "s", "overshoot_pct": "%", "rise_time": "s", "settling_time": "s",
    "peak_time": "s", "rms": "m", "max": "m", "final": "m", "rms_axis": "m",
}  # fmt: skip


def format_number(value) -> str:
    """A number as a table shows it: 6 significant digits; None (JSON null) as n/a."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "n/a" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def value_cell(value) -> str:
    """A ``<td>``: the value shown rounded, its exact JSON in ``data-value`` and the tooltip."""
    exact = json.dumps(value)
    if isinstance(value, list) and all(not isinstance(v, dict | list) for v in value):
        shown = ", ".join(format_number(v) for v in value)
    elif isinstance(value, dict | list):
        shown = json.dumps(value)  # e.g. run.json's negative_rotor_speed_requests
    else:
        shown = format_number(value)
    exact = html.escape(exact, quote=True)
    return f'<td class="num" data-value="{exact}" title="{exact}">{html.escape(shown)}</td>'


def _leaves(document: Mapping, prefix: tuple = ()) -> list[tuple[tuple, object]]:
    """Every non-dict value of a nested JSON object with its path of keys."""
    found = []
    for key, value in document.items():
        if isinstance(value, Mapping):
            found.extend(_leaves(value, (*prefix, str(key))))
        else:
            found.append(((*prefix, str(key)), value))
    return found


def metrics_table(document: Mapping, units: Mapping[str, str] | None = None) -> str:
    """``metrics.json`` as an HTML table: a row per path to a group of values, a column per key.

    For the step metrics (preset -> channel -> metric) a row per preset and
    channel and a column per metric; for tracking (name -> tracking -> metric)
    one row. Each cell carries the exact value (:func:`value_cell`). ``units``
    maps a column's key to the unit its heading shows.
    """
    units = units or {}
    rows: dict[tuple, dict] = {}
    for path, value in _leaves(document):
        rows.setdefault(path[:-1], {})[path[-1]] = value
    keys: list[str] = []
    for values in rows.values():
        keys.extend(key for key in values if key not in keys)
    depth = max((len(path) for path in rows), default=0)
    head = "".join("<th></th>" for _ in range(depth))
    for key in keys:
        unit = units.get(key)
        head += f"<th>{html.escape(key)}{f' ({unit})' if unit else ''}</th>"
    body = []
    for path, values in rows.items():
        cells = "".join(f'<th scope="row">{html.escape(part)}</th>' for part in path)
        cells += "<td></td>" * (depth - len(path))
        cells += "".join(value_cell(values[key]) if key in values else "<td></td>" for key in keys)
        body.append(f"<tr>{cells}</tr>")
    return (
        f'<table class="metrics"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def key_value_table(mapping: Mapping, skip: Sequence[str] = ()) -> str:
    """A two-column table of a JSON object's values, nested keys joined with dots."""
    rows = []
    for path, value in _leaves({k: v for k, v in mapping.items() if k not in skip}):
        key = html.escape(".".join(path))
        if isinstance(value, str) or value is None:
            shown = html.escape("null" if value is None else value)
            rows.append(f'<tr><th scope="row">{key}</th><td>{shown}</td></tr>')
        else:
            rows.append(f'<tr><th scope="row">{key}</th>{value_cell(value)}</tr>')
    return f'<table class="keys"><tbody>{"".join(rows)}</tbody></table>'


def preformatted(text: str, caption: str) -> str:
    """A file's text in a ``<pre>``, under its name."""
    return (
        f'<p class="file">{html.escape(caption)}</p><pre class="source">{html.escape(text)}</pre>'
    )


# --- The page ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Section:
    """One section of a report: a heading, HTML, then plots.

    Attributes
    ----------
    title : str
        Its heading (plain text).
    body : str
        HTML before the plots (already escaped).
    figures : tuple
        plotly figures, each drawn in its own ``div`` (class ``plotly-graph-div``).
    ids : tuple of str
        The figures' element ids (default ``plot-<section>-<n>``).
    script : str
        JavaScript run once the section's last figure is drawn (plotly's ``then``).
    """

    title: str
    body: str = ""
    figures: tuple = ()
    ids: tuple = ()
    script: str = ""
    anchor: str = field(default="", compare=False)


_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1200px; padding: 0 20px 40px; color: #222; }
header { border-bottom: 1px solid #ddd; margin-bottom: 10px; }
h1 { font-size: 1.5em; margin: 18px 0 4px; }
h2 { font-size: 1.2em; margin: 26px 0 8px; border-bottom: 1px solid #eee; }
p.subtitle { color: #555; margin: 0 0 10px; }
nav a { margin-right: 14px; font-size: 0.9em; }
.status-success { color: #1a7f37; font-weight: 600; }
.status-failed { color: #b42318; font-weight: 600; }
table { border-collapse: collapse; font-size: 0.9em; margin: 6px 0 12px; }
th, td { border: 1px solid #ddd; padding: 3px 8px; text-align: left; }
thead th { background: #f5f5f5; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre.source { background: #f7f7f7; border: 1px solid #e5e5e5; padding: 8px 12px;
             overflow-x: auto; font-size: 0.85em; }
p.file, p.note { color: #555; font-size: 0.9em; margin: 4px 0; }
footer { color: #888; font-size: 0.8em; margin-top: 30px; }
"""


def plotly_js() -> str:
    """plotly.js, minified, as the installed plotly bundles it (about 4.8 MB)."""
    from plotly.offline import get_plotlyjs

    script = get_plotlyjs()
    # The bundle goes inside <script>: a "</script" in it would end the element early.
    if "</script" in script.lower():  # pragma: no cover - plotly escapes its own bundle
        raise ValueError("the installed plotly.js contains '</script'; it cannot be inlined")
    return script


def figure_html(figure, div_id: str, script: str = "") -> str:
    """The ``div`` and the script that draws ``figure`` into it (no plotly.js).

    ``figure`` is a plotly Figure, or a figure's dict (as :func:`path_figure`
    returns), which is not validated again.
    """
    import plotly.io as pio

    is_dict = isinstance(figure, dict)
    height = figure.get("layout", {}).get("height") if is_dict else figure.layout.height
    return pio.to_html(
        figure, include_plotlyjs=False, full_html=False, auto_play=False, div_id=div_id,
        config=PLOT_CONFIG, post_script=script or None, validate=not is_dict,
        default_height=f"{height}px" if height else "100%",
    )  # fmt: skip


#: Pause (or a slider step) interrupts the running animation, and plotly.js then rejects the
#: interrupted Plotly.animate call's promise with no reason, which nothing catches: the
#: browser would log "Uncaught (in promise) undefined" on every pause. Only such rejections
#: (reason undefined) are marked handled; any other error is still reported.
_QUIET_INTERRUPT = """
window.addEventListener("unhandledrejection", function (event) {
  if (event.reason === undefined) { event.preventDefault(); }
});
"""
#: Run as each plot is drawn: ``window.quadsimPlotsDrawn`` counts them, so a script (the
#: browser test) can wait until plotly has drawn every plot, not only the first SVG layers.
_DRAWN_SCRIPT = "\nwindow.quadsimPlotsDrawn = (window.quadsimPlotsDrawn || 0) + 1;\n"


def build_page(title: str, subtitle: str, sections: Sequence[Section]) -> str:
    """A whole HTML document: plotly.js inline, then each section with its plots.

    Parameters
    ----------
    title : str
        The page's title and heading (plain text).
    subtitle : str
        HTML under the heading (already escaped).
    sections : sequence of Section

    Returns
    -------
    str
        The document. It loads nothing: no ``src`` or ``href`` points outside it.
    """
    from quadsim import __version__

    anchors = [section.anchor or f"s{i}" for i, section in enumerate(sections)]
    nav = " ".join(
        f'<a href="#{a}">{html.escape(s.title)}</a>' for a, s in zip(anchors, sections, strict=True)
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        _GENERATOR_TAG,
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE}</style>",
        f"<script>{plotly_js()}</script>",
        f"<script>{_QUIET_INTERRUPT}</script>",
        "</head><body>",
        f'<header><h1>{html.escape(title)}</h1><p class="subtitle">{subtitle}</p>',
        f"<nav>{nav}</nav></header>",
    ]
    for anchor, section in zip(anchors, sections, strict=True):
        parts.append(f'<section id="{anchor}"><h2>{html.escape(section.title)}</h2>')
        parts.append(section.body)
        ids = section.ids or tuple(f"plot-{anchor}-{n}" for n in range(len(section.figures)))
        for n, (figure, div_id) in enumerate(zip(section.figures, ids, strict=True)):
            last = n == len(section.figures) - 1
            script = (section.script if last else "") + _DRAWN_SCRIPT
            parts.append(figure_html(figure, div_id, script))
        parts.append("</section>")
    parts.append(
        f"<footer>Written by quadsim {html.escape(__version__)} (quadsim report); "
        "plots by plotly, embedded: the page needs no network.</footer>"
    )
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _cursor_script(times: np.ndarray) -> str:
    """Moves the time series' cursor to the 3D animation's frame as it plays or is dragged."""
    values = json.dumps([float(v) for v in times])
    return f"""
var path = document.getElementById("{PATH_ID}");
var series = document.getElementById("{TIME_SERIES_ID}");
var times = {values};
function quadsimCursor(name) {{
  var t = times[parseInt(name, 10)];
  if (series && series.layout && t !== undefined) {{
    Plotly.relayout(series, {{"shapes[0].x0": t, "shapes[0].x1": t}});
  }}
}}
path.on("plotly_animatingframe", function (event) {{ quadsimCursor(event.name); }});
path.on("plotly_sliderchange", function (event) {{
  quadsimCursor(event.step.args[0][0]);
}});
"""


def _subtitle(folder: RunFolder) -> str:
    run = folder.run
    if run is None:
        return html.escape(f"{folder.path}: {len(folder.trajectory)} samples (no {RUN_FILE})")
    status = str(run.get("status", "?"))
    css = "status-success" if status == "success" else "status-failed"
    parts = [html.escape(str(run.get("description") or ""))]
    settings = ", ".join(
        f"{key} {run[key]}" for key in ("preset", "controller", "attitude", "integrator")
        if run.get(key) is not None
    )  # fmt: skip
    parts.append(html.escape(settings))
    parts.append(
        f'<span class="{css}">{html.escape(status)}</span>: '
        + html.escape(str(run.get("message", "")))
    )
    return "<br>".join(part for part in parts if part)


def run_sections(folder: RunFolder) -> list[Section]:
    """The sections of a run's report: path, time series, metrics, scenario."""
    trajectory, run = folder.trajectory, folder.run
    attitude = run.get("attitude") if run else None
    path, frame_times = path_figure(trajectory)
    t = trajectory["t"]
    shown = min(len(t), MAX_POINTS)
    sections = [
        Section(
            "3D path",
            '<p class="note">Earth frame, z up, equal scales. ▶ Play or drag the slider: the '
            "vehicle's cross shows its attitude (body x and y axes, nose red; drawn to the "
            "path's scale, not the vehicle's) and a dotted line marks the time in the plots "
            f"below. The path shows {shown} of {len(t)} samples.</p>",
            (path,),
            (PATH_ID,),
            anchor="path",
        ),
        Section(
            "Time series",
            '<p class="note">One time axis for all rows: drag to zoom, double-click to reset. '
            f"Each trace keeps at most {MAX_POINTS} of the {len(t)} samples (first, last, and "
            "each bucket's minimum and maximum); dashed: setpoints and applied inputs.</p>",
            (time_series_figure(trajectory, attitude),),
            (TIME_SERIES_ID,),
            script=_cursor_script(frame_times),
            anchor="series",
        ),
    ]
    if folder.metrics is not None:
        body = metrics_table(folder.metrics, METRIC_UNITS)
    else:
        body = f'<p class="note">No {METRICS_FILE} in this folder (an open-loop flight).</p>'
    sections.append(Section("Metrics", body, anchor="metrics"))
    scenario = []
    if run is not None:
        scenario.append(key_value_table(run, skip=("files",)))
    if folder.scenario_text is not None:
        scenario.append(preformatted(folder.scenario_text, str(folder.scenario_file)))
    elif folder.scenario_file:
        scenario.append(
            f'<p class="note">The scenario file {html.escape(folder.scenario_file)!s} that '
            f"{RUN_FILE} names was not found from the folder the report was written in.</p>"
        )
    else:
        scenario.append(f'<p class="note">No scenario file named (no {RUN_FILE}).</p>')
    sections.append(Section("Scenario", "".join(scenario), anchor="scenario"))
    return sections


def run_report(folder: str | os.PathLike) -> str:
    """The HTML page of a run's folder (``quadsim run`` or one preset of ``quadsim reproduce``).

    Parameters
    ----------
    folder : path-like
        Holds ``trajectory.csv``; ``run.json`` and ``metrics.json`` are shown when there.

    Returns
    -------
    str
        A self-contained HTML document (:func:`build_page`).

    Raises
    ------
    ValueError
        For a folder without ``trajectory.csv`` or with a malformed file.
    """
    require_view_extra()
    run_folder = read_run_folder(folder)
    name = (run_folder.run or {}).get("name") or Path(folder).resolve().name
    return build_page(f"quadsim report: {name}", _subtitle(run_folder), run_sections(run_folder))


# --- Writing -------------------------------------------------------------------------------
def is_report_file(path: str | os.PathLike) -> bool:
    """True if ``path`` is a regular file that starts like a page :func:`build_page` wrote."""
    path = Path(path)
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with open(path, "rb") as handle:
            head = handle.read(_HEAD_BYTES)
    except OSError:
        return False
    return _GENERATOR_TAG.encode() in head


#: The file names a report may have.
SUFFIXES = (".html", ".htm")


def check_output(path: str | os.PathLike, name: str = "--out", force: bool = False) -> Path:
    """Check, writing nothing, that a report can be written at ``path``.

    The rule of every output (:func:`quadsim._util.outputs.claim_file`): ``path``
    is new or a report quadsim wrote (or, with ``force``, a regular file), and
    its name ends in ``.html`` or ``.htm``, the one format written.

    Raises
    ------
    ValueError
        Naming ``name`` and the path.
    """
    check_writable_file(path, name)
    if Path(path).suffix.lower() not in SUFFIXES:
        raise ValueError(
            f"{name} {os.fspath(path)!r}: a report is an HTML page: the file name must end in "
            f"{' or '.join(SUFFIXES)}"
        )
    return claim_file(path, is_report_file, command="report", name=name, force=force)


def write_page(text: str, path: str | os.PathLike) -> Path:
    """Write ``text`` to ``path`` atomically (its folder created if needed); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as handle:
        handle.write(text)
    return path
