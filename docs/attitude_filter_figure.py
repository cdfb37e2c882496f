"""Draw docs/estimation.md's figure of the attitude filters in flight and print its numbers.

The Crazyflie example on its estimate (``scenarios/crazyflie2_eskf_mocap.toml``) with a
magnetometer added, flown from a hover into a 1 m move along x and back to a hover, once on
each estimator: the ESKF, Mahony's filter and the MEKF. ``attitude_filters.png`` shows the
true pitch and each estimator's pitch error; the table gives each one's attitude error RMS
in the hover before the move and during it, and the MEKF's mean NEES of its three attitude
errors (its 95 % band for one sample is [0.22, 9.35]).

Usage::

    python docs/attitude_filter_figure.py
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim import load_scenario
from quadsim.analysis.consistency import navigation_errors, nees
from quadsim.control.estimation.config import Estimator
from quadsim.control.trajectories import Waypoints
from quadsim.physics.sensor_config import Magnetometer

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "estimation"
#: Hover to 3 s, a step of 1 m along x then (the move lasts about 2 s), hover to 8 s.
MOVE = (3.0, 5.0)
DURATION = 8.0
ESTIMATORS = ("eskf", "mahony", "mekf")


def flight(estimator: str):
    """The example's flight on ``estimator``, with the move and a magnetometer."""
    spec = load_scenario(ROOT / "scenarios" / "crazyflie2_eskf_mocap.toml")
    options = spec.options
    # A step to 1 m at 3 s: the cascade controller tilts the vehicle to get there.
    trajectory = Waypoints(
        times=(0.0, MOVE[0], DURATION), points=((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 0.0, 1.0))
    )
    sensors = dataclasses.replace(options.sensors, magnetometer=Magnetometer(rate=100.0, noise=0.3))
    chosen = dataclasses.replace(options.estimator, type=estimator)
    scenario = dataclasses.replace(spec.scenario, duration=DURATION)
    options = dataclasses.replace(options, trajectory=trajectory, sensors=sensors, estimator=chosen)
    return dataclasses.replace(spec, scenario=scenario, options=options).simulate()


def main() -> None:
    assert Estimator(type="mekf").type == "mekf"
    figure = Figure(figsize=(8.0, 6.0), layout="constrained")
    true_axes, error_axes = figure.subplots(2, 1, sharex=True)
    print("| estimator | attitude error RMS, hover (0.5 - 3 s) | during the move (3 - 5 s) | "
          "MEKF NEES mean (3 errors) |")  # fmt: skip
    print("|---|---|---|---|")
    for name in ESTIMATORS:
        result = flight(name)
        est = result.estimate
        t = est["t"]
        error, P = navigation_errors(est)
        angle = np.degrees(np.linalg.norm(error[:, 6:9], axis=1))
        hover = (t >= 0.5) & (t < MOVE[0])
        move = (t >= MOVE[0]) & (t < MOVE[1])
        rms = [math.sqrt(float(np.mean(angle[part] ** 2))) for part in (hover, move)]
        score = ""
        if name == "mekf":
            score = f"{np.mean(nees(error[t >= 0.5, 6:9], P[t >= 0.5, 6:9, 6:9])):.3g}"
        print(f"| {name} | {rms[0]:.3f}° | {rms[1]:.3f}° | {score} |")
        error_axes.plot(t, np.degrees(error[:, 7]), label=name, linewidth=1.0)
        if name == "eskf":
            true_axes.plot(result.t, np.degrees(result["theta"]), color="black", linewidth=1.0)
    true_axes.set_ylabel("true pitch θ (°)")
    true_axes.set_title("A 1 m move along x from 3 to 5 s: the tilt the vehicle flies")
    error_axes.set_ylabel("pitch error (°)")
    error_axes.set_xlabel("t (s)")
    error_axes.set_title("Each estimator's pitch error (truth - estimate)")
    error_axes.legend()
    for axes in (true_axes, error_axes):
        axes.axvspan(*MOVE, color="0.92")
        axes.grid(True, alpha=0.3)
    OUT.mkdir(parents=True, exist_ok=True)
    figure.savefig(OUT / "attitude_filters.png", dpi=110)


if __name__ == "__main__":
    main()
