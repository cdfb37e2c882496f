"""Draw docs/figures/estimation/*.png and print the numbers docs/estimation.md quotes.

The flight and sensors of tests/estimation_flight.py (the ones the consistency test checks):

- ``eskf_estimate.png``: one run with GPS, barometer and magnetometer: the errors of the
  position, the yaw and the accelerometer bias with the filter's ±3σ;
- ``eskf_nees.png``: the NEES averaged over 200 runs at each IMU sample, for motion capture
  and for GPS + barometer + magnetometer, inside its 95 % chi-square band.

Usage::

    python docs/estimation_figure.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import estimation_flight as flight_data  # noqa: E402  (the tests' flight, not a copy)
from quadsim.analysis.consistency import chi_square_band, nees  # noqa: E402

OUT = ROOT / "docs" / "figures" / "estimation"
RUNS = 200


def estimate_figure(truth) -> Figure:
    errors, covariances = flight_data.simulate_run(
        truth, flight_data.GPS_BARO_MAG, np.random.default_rng(4)
    )
    sigma = np.sqrt(np.diagonal(covariances, axis1=1, axis2=2))
    figure = Figure(figsize=(9.0, 6.0), dpi=100)
    axes = figure.subplots(3, 1, sharex=True)
    rows = (
        (0, "δp_x (m)", 1.0),
        (8, "δθ_z, yaw (mrad)", 1e3),
        (11, "δb_a,z (mm/s²)", 1e3),
    )
    for ax, (index, label, scale) in zip(axes, rows, strict=True):
        ax.plot(truth.t, scale * errors[:, index], lw=0.8, label="truth - estimate")
        ax.fill_between(truth.t, -3 * scale * sigma[:, index], 3 * scale * sigma[:, index],
                        color="C1", alpha=0.25, label=r"$\pm 3\sigma$ of the filter")  # fmt: skip
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("t (s)")
    figure.suptitle(
        "ESKF, IMU 500 Hz, GPS 10 Hz, barometer and magnetometer 50 Hz: one run;\n"
        "errors (truth - estimate) and $\\pm 3\\sigma$"
    )
    figure.tight_layout()
    return figure


def nees_figure(truth) -> Figure:
    figure = Figure(figsize=(9.0, 3.8), dpi=100)
    ax = figure.subplots()
    low, high = chi_square_band(15, RUNS)
    for config in (flight_data.MOCAP, flight_data.GPS_BARO_MAG):
        rng = np.random.default_rng(2026)
        total = np.zeros(truth.t.size)
        for _ in range(RUNS):
            errors, covariances = flight_data.simulate_run(truth, config, rng)
            total += nees(errors, covariances)
        average = total / RUNS
        inside = np.mean((average > low) & (average < high))
        print(f"{config.name}: average NEES over {RUNS} runs, mean over time "
              f"{average.mean():.2f}, {100 * inside:.1f} % of the samples inside "
              f"[{low:.2f}, {high:.2f}]")  # fmt: skip
        ax.plot(truth.t, average, lw=0.8, label=f"{config.name}")
    ax.axhspan(low, high, color="0.85", label=f"95 % band, {RUNS} runs, 15 states")
    ax.axhline(15.0, color="0.4", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("average NEES")
    ax.set_ylim(12.0, 18.0)
    ax.legend(loc="upper right")
    figure.tight_layout()
    return figure


def main() -> None:
    truth = flight_data.truth()
    OUT.mkdir(parents=True, exist_ok=True)
    for name, figure in (("eskf_estimate.png", estimate_figure(truth)),
                         ("eskf_nees.png", nees_figure(truth))):  # fmt: skip
        figure.savefig(OUT / name)
        print(f"wrote {(OUT / name).relative_to(ROOT)}")


if __name__ == "__main__":
    main()
