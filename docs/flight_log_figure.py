"""Draw docs/flight-logs.md's figure: a PX4 log imported by ``quadsim log``.

Imports ``tests/data/ulog/sample_px4_events.ulg`` (PX4's simulation taking off; pyulog's
test file, BSD 3-clause) into a temporary run folder and draws, on the import's common clock,
the altitude and its setpoint, the attitude's Euler angles in quadsim's frames, and the four
motors' commands.

Usage::

    python docs/flight_log_figure.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim.logs.importing import import_log

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "ulog" / "sample_px4_events.ulg"
OUT = ROOT / "docs" / "figures" / "flight-logs"


def _table(path: Path) -> dict:
    names = path.read_text().split("\n", 1)[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T
    return dict(zip(names, values, strict=True))


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        import_log(LOG, folder)
        state = _table(Path(folder) / "trajectory.csv")
        inputs = _table(Path(folder) / "inputs.csv")
    figure = Figure(figsize=(8.0, 7.0), layout="constrained")
    height, angles, motors = figure.subplots(3, 1, sharex=True)
    height.plot(state["t"], state["z"], label="z (estimate)")
    height.plot(inputs["t"], inputs["z_ref"], "--", label="z setpoint")
    height.set_ylabel("altitude (m, up)")
    height.legend(loc="upper left")
    for name in ("phi", "theta", "psi"):
        angles.plot(state["t"], np.degrees(state[name]), label=name, linewidth=0.9)
    angles.set_ylabel("Euler angles (°)")
    angles.legend(loc="upper left", ncol=3)
    for i in range(4):
        motors.plot(inputs["t"], inputs[f"motor_{i}"], label=f"motor {i}", linewidth=0.8)
    motors.set_ylabel("motor command (0-1)")
    motors.set_xlabel("t (s from the log's start)")
    motors.legend(loc="upper left", ncol=4)
    for axes in (height, angles, motors):
        axes.grid(True, alpha=0.3)
    figure.suptitle("quadsim log sample_px4_events.ulg: PX4's simulation taking off")
    OUT.mkdir(parents=True, exist_ok=True)
    figure.savefig(OUT / "sitl_takeoff.png", dpi=110)


if __name__ == "__main__":
    main()
