"""A second run drawn over the first in ``quadsim report DIR --overlay OTHER``, and how far apart.

Any two run folders: a simulated flight over a logged one (the usual use: how close is
the model to the aircraft?), a log over a simulation, two simulations or two logs. The
first folder's page is drawn as always; the second's columns that the first's time series
shows are drawn over it, dotted, on the first's time axis (both files' ``t`` count from
their own start: a scenario meant to be compared with a log is flown on the log's clock),
and a table gives each channel's difference.

The difference of a channel is taken at the first run's samples, over the span both runs
cover (the *common span*): the second's values are interpolated linearly onto the first's
clock there, and never extrapolated. A sample where either value is NaN (a gap of a log,
a sensor that did not sample) is left out. Angles are compared as angles: the second's
Euler angles are unwrapped before they are interpolated and each difference is wrapped
into [-pi, pi); the second's quaternion takes the sign of the first's at each sample
(q and -q are one attitude) before the components are compared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.io.run_folder import ANGLE_NAMES, RunFolder, Trajectory
from quadsim.report.page_plots import Row, time_series_rows
from quadsim.sim.result import QUATERNION_NAMES


def run_label(folder: RunFolder) -> str:
    """What a run is called beside another: its kind and its name.

    The kind is ``run.json``'s ``kind`` (``"flight log"`` for an imported log), else
    ``"simulation"`` for a folder ``quadsim run`` wrote, else ``"run"`` (a folder with no
    ``run.json``, as ``quadsim reproduce`` writes per preset).
    """
    run = folder.run
    if run is None:
        kind = "run"
    else:
        kind = run.get("kind") if isinstance(run.get("kind"), str) else "simulation"
    return f"{kind} {folder.name}"


def run_labels(first: RunFolder, second: RunFolder) -> tuple[str, str]:
    """:func:`run_label` of both; the folders' paths when the labels would be the same."""
    labels = (run_label(first), run_label(second))
    if labels[0] == labels[1]:
        return (f"{labels[0]} ({first.path})", f"{labels[1]} ({second.path})")
    return labels


def unit_of(row: Row) -> str:
    """The unit a row's label gives in parentheses (``"position (m)"``: m); none: ``""``."""
    label = row.label
    if label.endswith(")") and "(" in label:
        return label[label.rindex("(") + 1 : -1]
    return ""


def overlay_columns(
    first: Trajectory, second: Trajectory, attitude: str | None
) -> list[tuple[Row, list[str]]]:
    """The rows of the first run's time series and, in each, the solid columns both runs have.

    Setpoints and applied inputs (a row's dashed columns) are the first run's own and are
    not compared. Rows where the second run has none of the columns are left out.
    """
    drawn = []
    for row, columns in time_series_rows(first, attitude):
        shared = [name for name in columns if name not in row.dashed and name in second]
        if shared:
            drawn.append((row, shared))
    return drawn


@dataclass(frozen=True)
class ChannelDifference:
    """The second run's channel minus the first's over their common span.

    Attributes
    ----------
    channel : str
        The column's name.
    unit : str
        Its unit (the row's), ``""`` for a quaternion's components.
    rms : float
        Root mean square of the difference, in ``unit``; NaN when no sample compares.
    largest : float
        The largest absolute difference, in ``unit``; NaN when no sample compares.
    samples : int
        The first run's samples compared (both values finite).
    """

    channel: str
    unit: str
    rms: float
    largest: float
    samples: int


@dataclass(frozen=True)
class RunComparison:
    """Two runs side by side (:func:`compare_runs`).

    Attributes
    ----------
    labels : tuple of str
        The first's and the second's :func:`run_labels`.
    start, end : float
        The common span (s, on both runs' clocks).
    span_samples : int
        The first run's samples inside it.
    channels : tuple of ChannelDifference
        In the time series' order.
    """

    labels: tuple[str, str]
    start: float
    end: float
    span_samples: int
    channels: tuple[ChannelDifference, ...]

    def difference(self, channel: str) -> ChannelDifference:
        """The row of ``channel``; KeyError if it was not compared."""
        for entry in self.channels:
            if entry.channel == channel:
                return entry
        raise KeyError(channel)


def _increasing_times(folder: RunFolder) -> np.ndarray:
    t = folder.trajectory["t"]
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError(f"{folder.path}: trajectory.csv's times do not increase")
    return t


def common_span(first: RunFolder, second: RunFolder) -> tuple[float, float, np.ndarray]:
    """The span both runs cover and which of the first run's samples lie in it.

    Returns
    -------
    start, end : float
        s.
    inside : numpy.ndarray of bool
        Shape (n,) of the first run's samples.

    Raises
    ------
    ValueError
        In one line naming both spans: the runs share no sample time (one ends before
        the other starts, or the first has no sample in the second's span).
    """
    t1, t2 = _increasing_times(first), _increasing_times(second)
    start, end = max(t1[0], t2[0]), min(t1[-1], t2[-1])
    inside = (t1 >= start) & (t1 <= end)
    if end < start or not inside.any():
        raise ValueError(
            f"{first.path} (t = {t1[0]:g} to {t1[-1]:g} s) and {second.path} "
            f"(t = {t2[0]:g} to {t2[-1]:g} s) have no common span to compare"
        )
    return float(start), float(end), inside


def on_clock(second: Trajectory, name: str, t: np.ndarray) -> np.ndarray:
    """The second run's column ``name`` at the times ``t`` inside its span (s), linearly
    interpolated (NaN where a neighbouring sample is NaN); an Euler angle unwrapped first,
    so that a yaw through ±pi is not interpolated the long way round."""
    values = second[name].copy()
    if name in ANGLE_NAMES:
        finite = np.isfinite(values)
        values[finite] = np.unwrap(values[finite])
    return np.interp(t, second["t"], values)


def _wrapped(difference: np.ndarray) -> np.ndarray:
    """Angle differences (rad) into [-pi, pi)."""
    return (difference + np.pi) % (2.0 * np.pi) - np.pi


def compare_runs(first: RunFolder, second: RunFolder, attitude: str | None = None) -> RunComparison:
    """The difference, channel by channel, of the second run from the first.

    Parameters
    ----------
    first, second : RunFolder
        As :func:`quadsim.io.run_folder.read_run_folder` reads them.
    attitude : str, optional
        The first run's attitude body (``run.json``'s ``attitude``), which decides whether
        its page draws the quaternion (:func:`quadsim.report.page_plots.time_series_rows`).

    Returns
    -------
    RunComparison
        Over :func:`common_span`, at the first run's samples (see the module's docstring).

    Raises
    ------
    ValueError
        From :func:`common_span`, or for a trajectory whose times do not increase.
    """
    start, end, inside = common_span(first, second)
    t = first.trajectory["t"][inside]
    shared = overlay_columns(first.trajectory, second.trajectory, attitude)
    names = [name for _, columns in shared for name in columns]
    sign = np.ones_like(t)
    if all(name in names for name in QUATERNION_NAMES):
        q1 = np.column_stack([first.trajectory[name][inside] for name in QUATERNION_NAMES])
        q2 = np.column_stack([on_clock(second.trajectory, n, t) for n in QUATERNION_NAMES])
        sign = np.where(np.sum(q1 * q2, axis=1) < 0.0, -1.0, 1.0)
    channels = []
    for row, columns in shared:
        for name in columns:
            other = on_clock(second.trajectory, name, t)
            if name in QUATERNION_NAMES:
                other = other * sign
            difference = other - first.trajectory[name][inside]
            if name in ANGLE_NAMES:
                difference = _wrapped(difference)
            difference = difference[np.isfinite(difference)]
            count = int(difference.size)
            rms = float(np.sqrt(np.mean(difference**2))) if count else float("nan")
            largest = float(np.max(np.abs(difference))) if count else float("nan")
            channels.append(ChannelDifference(name, unit_of(row), rms, largest, count))
    return RunComparison(run_labels(first, second), start, end, int(inside.sum()), tuple(channels))
