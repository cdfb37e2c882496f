"""CPU time of reading a scenario file: ``load_scenario`` and ``run_spec_from_dict``.

Two files: ``scenarios/seed.toml`` and a large one written here (PID on every
channel, sensor noise on every state, 200 wind gusts and 200 wind steps). For each,
the whole load (read, parse, check, build the flight's arrays) and the check alone
from the parsed dict (what a sweep's flights go through). Nothing is flown.

Usage::

    python benchmarks/bench_scenario_load.py [--repeats R] [--number N]

Prints the median and the minimum over R repeats of N calls, in CPU time
(``time.process_time``, so that other processes on a busy machine count less);
asserts nothing. To compare two versions, run it under each, interleaved.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import timeit
import tomllib
from pathlib import Path

from quadsim.io.scenario_file import load_scenario, run_spec_from_dict

SEED = Path(__file__).resolve().parent.parent / "scenarios" / "seed.toml"
STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")


def large_scenario(folder: Path, events: int = 200) -> Path:
    """A scenario with many tables and keys: PID, sensors, ``events`` gusts and steps."""
    lines = ["[controller]", 'type = "pid"', "[aerodynamics]", "linear_drag = [0.1, 0.1, 0.1]"]
    lines += ["[sensors]", "seed = 3", "[sensors.noise]", *(f"{s} = 0.01" for s in STATES)]
    lines += ["[sensors.bias]", "z = 0.01"]
    for channel in ("altitude", "roll", "pitch", "yaw"):
        lines += [f"[controller.pid.{channel}]", "kp = 1.0", "kd = 0.5", "ki = 0.1"]
        lines += ["output_min = -50", "output_max = 50"]
    for i in range(events):
        lines += ["[[wind.gust]]", f"start = {i * 0.01}", "duration = 0.5"]
        lines += ["amplitude = [0.1, 0, 0]"]
        lines += ["[[wind.step]]", f"time = {i * 0.01}", "velocity = [0.01, 0, 0]"]
    path = folder / "large.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=41)
    parser.add_argument("--number", type=int, default=10)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        for path in (SEED, large_scenario(Path(folder))):
            load_scenario(path)  # imports and caches warm
            data = tomllib.loads(path.read_text())
            for label, call in (
                ("load_scenario", lambda p=path: load_scenario(p)),
                ("run_spec_from_dict", lambda d=data: run_spec_from_dict(d)),
            ):
                timer = timeit.Timer(call, timer=time.process_time)
                runs = [t / args.number for t in timer.repeat(args.repeats, args.number)]
                print(
                    f"{path.name:12s} {label:20s} median {statistics.median(runs) * 1e3:7.3f} ms"
                    f"  min {min(runs) * 1e3:7.3f} ms"
                )


if __name__ == "__main__":
    main()
