"""The figure of a flight on an estimator: its errors against the truth, their ±2σ, the NEES.

``quadsim run`` writes it as ``estimate.png`` when the scenario flies on an estimator
(``[estimator]``). Built on :class:`matplotlib.figure.Figure` directly, like
:mod:`quadsim.report.figures`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from quadsim.analysis.consistency import chi_square_band, navigation_errors, nees, scored_errors
from quadsim.sim.result import SimulationResult

#: Each error panel: its title, unit, first error column and the factor from SI to that unit.
PANELS = (
    ("position error", "m", 0, 1.0),
    ("velocity error", "m/s", 3, 1.0),
    ("attitude error", "deg", 6, 180.0 / np.pi),
)
AXIS_COLOURS = ("#0072BD", "#D95319", "#EDB120")


def estimate_figure(result: SimulationResult, title: str = "") -> Figure:
    """A panel of errors (truth - estimate, per axis, with the filter's ±2σ dashed where it has
    a covariance) for each of position, velocity and attitude the estimator estimates (an
    attitude filter: the attitude alone), and one of the NEES of the errors it has a
    covariance of against its 95 % chi-square band (none for Mahony's filter).

    Raises
    ------
    ValueError
        If the flight flew on the truth (it has no estimate).
    """
    if result.estimate is None:
        raise ValueError("the flight flew on the truth: it has no estimate to draw")
    t = result.estimate["t"]
    error, P = navigation_errors(result.estimate)
    panels = [panel for panel in PANELS if np.isfinite(error[:, panel[2]]).any()]
    scored = scored_errors(P)
    rows = len(panels) + (1 if scored.size else 0)
    figure = Figure(figsize=(8.0, 2.25 * rows), dpi=100, layout="constrained")
    axes = np.atleast_1d(figure.subplots(rows, 1, sharex=True))
    for ax, (name, unit, first, scale) in zip(axes, panels, strict=False):
        for i, axis in enumerate("xyz"):
            column = first + i
            sigma = 2.0 * np.sqrt(P[:, column, column]) * scale
            colour = AXIS_COLOURS[i]
            ax.plot(t, error[:, column] * scale, color=colour, linewidth=0.8, label=axis)
            if np.isfinite(sigma).any():
                ax.plot(t, sigma, "--", color=colour, linewidth=0.6)
                ax.plot(t, -sigma, "--", color=colour, linewidth=0.6)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    if scored.size:
        low, high = chi_square_band(scored.size, 1)
        score = nees(error[:, scored], P[:, scored[:, None], scored])
        ax = axes[-1]
        ax.semilogy(t, score, color="black", linewidth=0.6, label="NEES")
        ax.axhspan(low, high, color="#77AC30", alpha=0.25,
                   label=f"95 % band, {scored.size} d.o.f.")  # fmt: skip
        ax.axhline(scored.size, color="#77AC30", linewidth=0.8)
        ax.set_ylabel("NEES (-)")
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    if title:
        figure.suptitle(title)
    return figure
