"""Draw docs/flight-logs.md's overlay figure: quadsim's x500 flown on a PX4 log's setpoints.

Imports ``tests/data/ulog/sample_px4_events.ulg`` (PX4's software-in-the-loop simulation
taking off and landing; pyulog's test file, BSD 3-clause) into a temporary run folder,
writes a scenario that flies the library's x500 on the log's own position setpoint (held
at the origin on the ground until the setpoint starts, then the setpoint every 0.1 s as a
``waypoints`` trajectory, on the log's clock), flies it into a second run folder, and
draws the simulation over the log: the altitude and its setpoint, the vertical velocity
and the tilt. It prints the RMS differences that ``quadsim report LOG --overlay SIM``
tabulates (:func:`quadsim.report.overlay.compare_runs`).

Usage::

    python docs/overlay_figure.py
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim.analysis.measure import fly
from quadsim.io.run_folder import read_run_folder
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.logs.importing import import_log
from quadsim.report.overlay import compare_runs
from quadsim.report.run_outputs import write_run

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "ulog" / "sample_px4_events.ulg"
OUT = ROOT / "docs" / "figures" / "flight-logs"
#: The period at which the log's setpoint becomes waypoints (s): PX4 logs it at about 10 Hz.
SETPOINT_PERIOD = 0.1
#: How the simulated flight is drawn: dotted, as quadsim report draws an overlay.
SIMULATED = {"linestyle": ":", "color": "#d62728", "linewidth": 1.8}


def _table(path: Path) -> dict:
    names = path.read_text().split("\n", 1)[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T
    return dict(zip(names, values, strict=True))


def setpoint_scenario(inputs: dict) -> dict:
    """A scenario flying the x500 on the log's position setpoint, on the log's clock.

    The waypoints are the setpoint every :data:`SETPOINT_PERIOD` where the log has one,
    each held until the next (a ``waypoints`` trajectory), after a first one at t = 0 on
    the ground below the first setpoint, where the vehicle starts and waits until the
    log's setpoint starts; the flight lasts as long as the log (or until it lands).
    """
    t = inputs["t"]
    setpoint = np.column_stack([inputs[name] for name in ("x_ref", "y_ref", "z_ref")])
    every = max(1, round(SETPOINT_PERIOD / float(np.median(np.diff(t)))))
    rows = np.flatnonzero(np.isfinite(setpoint).all(axis=1))[::every]
    rows = rows[t[rows] > 0.0]
    # On the ground below the first setpoint: a touchdown would end the flight.
    start = [*setpoint[rows[0], :2].tolist(), 0.0]
    times = [0.0, *(float(v) for v in t[rows])]
    points = [start, *(setpoint[k].tolist() for k in rows)]
    return {
        "name": "x500_on_log_setpoints",
        "description": "The x500 flown on sample_px4_events.ulg's position setpoint",
        "vehicle": {"preset": "x500"},
        "controller": {"type": "geometric"},
        "trajectory": {"type": "waypoints", "times": times, "points": points},
        "initial": {"position": [start[0], start[1], 0.0]},
        "simulation": {"duration": float(t[-1])},
    }


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        log_dir, sim_dir = Path(folder) / "sitl_takeoff", Path(folder) / "x500"
        log_dir.mkdir()
        import_log(LOG, log_dir)
        inputs = _table(log_dir / "inputs.csv")
        outcome = fly(run_spec_from_dict(setpoint_scenario(inputs), source="overlay_figure"))
        write_run(outcome, sim_dir)
        comparison = compare_runs(read_run_folder(log_dir), read_run_folder(sim_dir))
        log, sim = _table(log_dir / "trajectory.csv"), _table(sim_dir / "trajectory.csv")
    print(f"{outcome.result.status}: {outcome.result.message}")
    print(f"common span {comparison.start:.3f} to {comparison.end:.3f} s")
    for entry in comparison.channels:
        print(f"{entry.channel:>6} {entry.rms:10.4g} {entry.largest:10.4g} {entry.unit}")
    figure = Figure(figsize=(8.0, 7.5), layout="constrained")
    height, climb, tilt = figure.subplots(3, 1, sharex=True)
    height.plot(log["t"], log["z"], label="log: PX4's estimate")
    height.plot(inputs["t"], inputs["z_ref"], "--", color="#7f7f7f", label="log: setpoint")
    height.plot(sim["t"], sim["z"], label="quadsim x500", **SIMULATED)
    height.set_ylabel("altitude (m, up)")
    height.legend(loc="upper left")
    climb.plot(log["t"], log["vz"], label="log")
    climb.plot(sim["t"], sim["vz"], label="quadsim x500", **SIMULATED)
    climb.set_ylabel("vertical velocity (m/s)")
    climb.legend(loc="upper left")
    for data, style, name in ((log, {}, "log"), (sim, SIMULATED, "quadsim x500")):
        # The angle between the body's z axis and the vertical.
        cosine = np.clip(np.cos(data["phi"]) * np.cos(data["theta"]), -1.0, 1.0)
        tilt.plot(data["t"], np.degrees(np.arccos(cosine)), label=name, **style)
    tilt.set_ylabel("tilt (°)")
    tilt.set_xlabel("t (s from the log's start)")
    tilt.legend(loc="upper left")
    for axes in (height, climb, tilt):
        axes.grid(True, alpha=0.3)
    figure.suptitle("quadsim's x500 on the setpoints of PX4's simulated take-off (dotted)")
    OUT.mkdir(parents=True, exist_ok=True)
    figure.savefig(OUT / "overlay.png", dpi=110)


if __name__ == "__main__":
    main()
