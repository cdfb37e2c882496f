"""Draw docs/flight-logs.md's replay figure and print its numbers: quadsim's ESKF on a log's
readings against the autopilot's own estimate.

Replays ``tests/data/ulog/sample_px4_events.ulg`` (PX4's simulation taking off; pyulog's test
file, BSD 3-clause) with :func:`quadsim.logs.estimate_replay.replay_eskf`, with the log's own
EKF2 tuning, and draws the attitude error in degrees and the position error in metres against
PX4's EKF2, the airborne part shaded.

Usage::

    python docs/estimate_replay_figure.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim.logs.estimate_replay import replay_eskf
from quadsim.logs.ulog import read_ulog

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "ulog" / "sample_px4_events.ulg"
OUT = ROOT / "docs" / "figures" / "flight-logs"


def main() -> None:
    replay = replay_eskf(read_ulog(LOG))
    print(replay.summary())
    figure = Figure(figsize=(8.0, 5.5), layout="constrained")
    attitude, position = figure.subplots(2, 1, sharex=True)
    attitude.plot(replay.t, replay.attitude_error, color="black", linewidth=0.8)
    attitude.set_ylabel("attitude error (°)")
    attitude.set_title("quadsim's ESKF on the log's IMU, GPS, barometer and magnetometer, "
                       "against PX4's EKF2", fontsize=10)  # fmt: skip
    for i, axis in enumerate("xyz"):
        position.plot(replay.t, replay.position_error[:, i], label=axis, linewidth=0.8)
    position.set_ylabel("position error (m)")
    position.set_xlabel("t (s from the log's start)")
    position.legend(loc="upper left", ncol=3)
    airborne = replay.t[replay.airborne]
    for axes in (attitude, position):
        if airborne.size:
            axes.axvspan(airborne[0], airborne[-1], color="0.92", label="_airborne")
        axes.grid(True, alpha=0.3)
    OUT.mkdir(parents=True, exist_ok=True)
    figure.savefig(OUT / "eskf_replay.png", dpi=110)
    np.set_printoptions(precision=3)


if __name__ == "__main__":
    main()
