"""The model replay's figure (``quadsim identify --figure``): the prediction error by horizon.

Built on :class:`matplotlib.figure.Figure` directly, as every figure of the package, and
written atomically by :func:`quadsim.report.reproduce.save_figure` with :data:`MARK` in its
metadata, which lets a later ``--figure`` recognise the file as one it wrote.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from quadsim._util.outputs import file_with_marker
from quadsim.report.figures import FIGURE_DPI
from quadsim.report.reproduce import save_figure

MARK = "quadsim identify"
#: The errors drawn, with their axis labels (the names of quadsim.logs.model_replay.ERRORS).
PANELS = {
    "attitude": "attitude error (deg)",
    "rates": "body-rate error (rad/s)",
    "velocity": "velocity error (m/s)",
    "acceleration": "acceleration error (m/s²)",
}


def replay_error_figure(replays: dict, *, title: str = "") -> Figure:
    """The RMS prediction error by horizon of model replays.

    Parameters
    ----------
    replays : dict of str to ReplayErrors
        Each replay (:class:`quadsim.logs.model_replay.ReplayErrors`: ``horizons`` in s,
        ``rms()``, ``errors``) by its legend entry, drawn in that order.
    title : str
        The figure's title; default one naming the windows' number.
    """
    figure = Figure(figsize=(9.0, 6.0), dpi=FIGURE_DPI, layout="constrained")
    axes = figure.subplots(2, 2, sharex=True).ravel()
    markers = "osd^v<>"
    for k, (label, replay) in enumerate(replays.items()):
        rms = replay.rms()
        for ax, (name, ylabel) in zip(axes, PANELS.items(), strict=True):
            ax.plot(replay.horizons, rms[name], f"{markers[k % len(markers)]}-", label=label)
            ax.set_ylabel(ylabel)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("horizon (s)")
    axes[0].legend()
    windows = next(iter(replays.values())).errors["attitude"].shape[0]
    figure.suptitle(
        title or f"Model replay on the log: RMS prediction error over {windows} windows"
    )
    return figure


def is_replay_figure(path: Path) -> bool:
    """True if the file at ``path`` is a PNG that :func:`write_replay_figure` wrote."""
    return file_with_marker(MARK.encode())(path)


def write_replay_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to the PNG file ``path`` atomically, with :data:`MARK` in its
    metadata; return the path."""
    return save_figure(figure, path, "png", metadata={"Software": MARK})
