"""The figure of an Allan deviation with its fitted noise terms (``quadsim allan --out``).

Built on :class:`matplotlib.figure.Figure` directly, as every figure of the package, and
written atomically by :func:`quadsim.report.reproduce.save_figure` with :data:`MARK` in
its metadata, which lets a later ``--out`` recognise the file as one it wrote.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim._util.outputs import file_with_marker
from quadsim.analysis.allan import (
    BIAS_FLOOR,
    NOISE_DENSITY_TAU,
    RANDOM_WALK_TAU,
    AllanDeviation,
    NoiseFit,
)
from quadsim.report.figures import FIGURE_DPI
from quadsim.report.reproduce import save_figure

#: The figure's "Software" metadata: a file holding it is one quadsim allan wrote.
MARK = "quadsim allan"
FIGURE_SIZE_IN = (6.4, 4.8)


def allan_figure(
    result: AllanDeviation, fit: NoiseFit, *, unit: str = "u", title: str = ""
) -> Figure:
    """The deviation on log-log axes with the fitted lines of slope -1/2 and +1/2 (solid over
    the range each was fitted on, dashed beyond), their readings at tau = 1 s and 3 s, and
    the bias floor ``0.664 B``.

    Parameters
    ----------
    result : AllanDeviation
        A 1-D deviation.
    fit : NoiseFit
        Its fitted terms (:func:`quadsim.analysis.allan.fit_noise`).
    unit : str
        The record's unit, for the axis label.
    title : str
        The figure's title.
    """
    figure = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI)
    figure.subplots_adjust(left=0.13, right=0.96, bottom=0.11, top=0.91)
    ax = figure.add_subplot()
    tau = result.tau
    adev = result.adev
    ax.errorbar(
        tau, adev, yerr=adev * result.error, fmt="o", markersize=3, color="black",
        elinewidth=0.6, label="overlapping Allan deviation",
    )  # fmt: skip
    lines = (
        (fit.noise_density, -0.5, NOISE_DENSITY_TAU, "#0072BD", "N = {:.3g} {}/sqrt(Hz)"),
        (fit.random_walk, 0.5, RANDOM_WALK_TAU, "#D95319", "K = {:.3g} {}*sqrt(Hz)"),
    )
    for term, slope, at, colour, label in lines:
        if term.value is None:
            continue
        # value * (tau / at)^slope is N / sqrt(tau) with at = 1 s, K sqrt(tau / 3) with 3 s.
        ax.plot(tau, term.value * (tau / at) ** slope, "--", color=colour, linewidth=0.8)
        inside = (tau >= term.taus[0]) & (tau <= term.taus[1])
        ax.plot(
            tau[inside], term.value * (tau[inside] / at) ** slope, "-", color=colour,
            linewidth=2.0, label=label.format(term.value, unit),
        )  # fmt: skip
        ax.plot([at], [term.value], "s", color=colour)
    bias = fit.bias_instability
    if bias.value is not None:
        floor = BIAS_FLOOR * bias.value
        ax.axhline(floor, color="#77AC30", linestyle=":", linewidth=1.2)
        ax.plot(
            [bias.taus[0]], [floor], "v", color="#77AC30", markersize=8,
            label=f"floor 0.664 B, B = {bias.value:.3g} {unit}",
        )  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    finite = adev[np.isfinite(adev) & (adev > 0)]
    if finite.size:
        ax.set_ylim(finite.min() / 3.0, finite.max() * 3.0)
    ax.set_xlabel("cluster time tau (s)")
    ax.set_ylabel(f"Allan deviation ({unit})")
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=10)
    return figure


def is_allan_figure(path: Path) -> bool:
    """True if the file at ``path`` is a PNG that :func:`write_allan_figure` wrote."""
    return file_with_marker(MARK.encode())(path)


def write_allan_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to the PNG file ``path`` atomically, with :data:`MARK` in its
    metadata; return the path."""
    return save_figure(figure, path, "png", metadata={"Software": MARK})
