"""The plotly figures of ``quadsim report``'s page of a run: the 3D path and the time series.

plotly is imported only inside the functions that build figures (the ``view``
extra; :func:`quadsim.report.html.require_view_extra` says what to install).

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
from dataclasses import dataclass

import numpy as np

from quadsim.io.run_folder import Trajectory, body_to_earth
from quadsim.sim.result import MOTOR_NAMES, QUATERNION_NAMES

#: Most points of one trace on the page (see the module's docstring).
MAX_POINTS = 5000
#: Most frames of the 3D animation.
MAX_FRAMES = 200
#: The plotly template every figure uses (light, no coloured background).
TEMPLATE = "plotly_white"
#: Height (px) of one row of the time series.
ROW_HEIGHT = 230
#: Height (px) of the 3D plot.
PATH_HEIGHT = 620
#: Shortest and longest time one animation frame is shown (ms): real time within these.
FRAME_MS = (30.0, 100.0)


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
    rotations = body_to_earth(*trajectory.attitude(frames_at))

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


@dataclass(frozen=True)
class Overlay:
    """A second run to draw over the first's time series (``quadsim report --overlay``).

    Attributes
    ----------
    trajectory : Trajectory
        The second run's.
    labels : tuple of str
        The first's and the second's (:func:`quadsim.report.overlay.run_labels`).
    """

    trajectory: Trajectory
    labels: tuple[str, str]

    def legend_label(self) -> str:
        """The second's label, cut to :data:`LEGEND_LABEL_CHARS` for a legend entry."""
        label = self.labels[1]
        if len(label) <= LEGEND_LABEL_CHARS:
            return label
        return label[: LEGEND_LABEL_CHARS - 1] + "…"


#: The longest run label a legend entry shows (characters); the hover text has it all.
LEGEND_LABEL_CHARS = 24
#: The colours of a row's columns, in order: plotly's blue, orange and green, then purple
#: (its red would look like the time cursor's).
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")


def _overlay_traces(go, overlay: Overlay, row: Row, columns: list, span: tuple, legend: str):
    """The second run's traces of one row: its solid columns the first has, dotted, in the
    colours of the first's, its samples inside the first's time span only."""
    other = overlay.trajectory
    t = other["t"]
    # plotly reads tags in text, and %{...} in a hover template: a run's name may hold any.
    label = html.escape(overlay.labels[1]).replace("%", "&#37;")
    inside = np.flatnonzero((t >= span[0]) & (t <= span[1]))
    traces = []
    for index, name in enumerate(columns):
        if name in row.dashed or name not in other or not inside.size:
            continue
        values = other[name][inside]
        keep = decimation_indices(values)
        traces.append(
            go.Scatter(
                x=_display(t[inside][keep]), y=_display(values[keep]),
                name=html.escape(f"{name}, {overlay.legend_label()}"), mode="lines",
                line={"color": PALETTE[index % len(PALETTE)], "width": 1.5, "dash": "dot"},
                legend=legend,
                hovertemplate=f"{name} = %{{y:.6g}} ({label})<extra></extra>",
            )
        )  # fmt: skip
    return traces


def time_series_figure(
    trajectory: Trajectory, attitude: str | None = None, overlay: Overlay | None = None
):
    """States, inputs and rotor speeds against time, one row per quantity.

    Every row shares one time axis (zooming or panning one zooms them all), and
    a vertical line marks the 3D animation's time. Each trace keeps at most
    :data:`MAX_POINTS` points (:func:`min_max_indices`).

    Parameters
    ----------
    trajectory : Trajectory
        The run's; its rows and time span make the figure.
    attitude : str, optional
        The run's attitude body (``run.json``'s ``attitude``).
    overlay : Overlay, optional
        A second run, whose columns of the rows drawn are drawn dotted over the first's,
        inside the first's time span; the figure's title names both.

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
                    line={"color": PALETTE[colour_of % len(PALETTE)], "width": 1.5,
                          "dash": "dash" if dashed else "solid"},
                    legend=legend,
                    hovertemplate=f"{name} = %{{y:.6g}}<extra></extra>",
                ),
                row=number, col=1,
            )  # fmt: skip
        if overlay is not None:
            span = (float(t[0]), float(t[-1]))
            for trace in _overlay_traces(go, overlay, row, columns, span, legend):
                figure.add_trace(trace, row=number, col=1)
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
    if overlay is not None:
        first, second = overlay.labels
        # The legends beside the rows name the second run: room for its label (about 7 px
        # a character), and a title above them saying which run is which.
        figure.update_layout(
            margin={"r": 130 + 7 * LEGEND_LABEL_CHARS, "t": 60},
            # plotly reads tags in text (a run's name may hold any): escaped, it shows them.
            title={"text": html.escape(f"solid: {first}; dotted: {second}"),
                   "font": {"size": 13}},
        )  # fmt: skip
    return figure
