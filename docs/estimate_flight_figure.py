"""Draw the figures of docs/estimation.md's "Flying on the estimate" and print its numbers.

- ``crazyflie2_eskf_mocap.png`` and ``x500_eskf_gps.png``: the example scenarios' flights,
  drawn by the run folder's own figure (quadsim.report.estimate_figure);
- ``x500_eskf_gps_white.png``: the x500's flight with its GPS's wandering error replaced by
  white noise of the same size, which the filter's model assumes;
- ``loop_nees.png``: the NEES of the Crazyflie's flight averaged over 100 seeds at each IMU
  sample, against its 95 % chi-square band.

Usage::

    python docs/estimate_flight_figure.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim import load_scenario
from quadsim.analysis.consistency import (
    chi_square_band,
    estimation_metrics,
    navigation_errors,
    nees,
)
from quadsim.analysis.tracking import tracking_errors
from quadsim.report.estimate_figure import estimate_figure

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "estimation"
RUNS = 100


def white_gps(spec):
    """``spec`` with its GPS's wandering error made white noise of the same size."""
    gps = spec.options.sensors.gps
    white = dataclasses.replace(
        gps, position_noise=gps.position_error, position_error=(0.0, 0.0, 0.0)
    )
    sensors = dataclasses.replace(spec.options.sensors, gps=white)
    return dataclasses.replace(spec, options=dataclasses.replace(spec.options, sensors=sensors))


def hover(name: str, variant=None, label: str = "") -> None:
    """Fly the example ``name`` (changed by ``variant``), save its figure as
    ``name + label``, print its hover and estimation errors."""
    spec = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    if variant is not None:
        spec = variant(spec)
    name += label
    result = spec.simulate()
    figure = estimate_figure(result, f"{name}: the estimate against the truth")
    figure.savefig(OUT / f"{name}.png")
    reference = spec.options.trajectory.reference_table(result.t)
    track = tracking_errors(result.t, result.states[:, :3], reference)
    est = estimation_metrics(result.estimate)
    print(
        f"{name}: hover error rms {track.rms:.4g} m (per axis "
        f"{', '.join(f'{v:.3g}' for v in track.rms_axis)}), max {track.max:.4g} m; estimate "
        f"error rms position {est.position_rms:.3g} m, velocity {est.velocity_rms:.3g} m/s, "
        f"attitude {np.degrees(est.attitude_rms):.3g} deg; NEES mean {est.nees_mean:.3g}, "
        f"{100 * est.inside:.1f} % of samples in [{est.nees_band[0]:.3g}, {est.nees_band[1]:.3g}]"
    )


def monte_carlo(name: str) -> None:
    """The average NEES of ``name`` over RUNS sensor seeds, per IMU sample."""
    spec = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scores = []
    for seed in range(RUNS):
        sensors = dataclasses.replace(spec.options.sensors, seed=100 + seed)
        run = dataclasses.replace(spec, options=dataclasses.replace(spec.options, sensors=sensors))
        result = run.simulate()
        error, P = navigation_errors(result.estimate)
        scores.append(nees(error, P))
        t = result.estimate["t"]
    average = np.mean(scores, axis=0)
    low, high = chi_square_band(9, RUNS)
    inside = np.mean((average >= low) & (average <= high))
    print(
        f"{name}: NEES averaged over {RUNS} seeds: mean {average.mean():.3g}, "
        f"{100 * inside:.1f} % of IMU samples inside [{low:.3g}, {high:.3g}]"
    )
    figure = Figure(figsize=(8.0, 3.2), dpi=100, layout="constrained")
    ax = figure.subplots()
    ax.plot(t, average, color="black", linewidth=0.6, label=f"average NEES, {RUNS} flights")
    ax.axhspan(low, high, color="#77AC30", alpha=0.25, label="95 % band")
    ax.axhline(9.0, color="#77AC30", linewidth=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("NEES (-)")
    ax.set_title(f"{name}: the filter in the loop knows its error")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, alpha=0.3)
    figure.savefig(OUT / "loop_nees.png")


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    hover("crazyflie2_eskf_mocap")
    hover("x500_eskf_gps")
    hover("x500_eskf_gps", white_gps, "_white")
    monte_carlo("crazyflie2_eskf_mocap")
