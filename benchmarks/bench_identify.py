"""Wall time of identifying a 10-minute flight log (issue 28: under a minute on this machine).

Flies the x500 for ``--minutes`` (default 10) on the cascade controller along a Lissajous knot
(its IMU at 200 Hz, its motors logged at 10 Hz), writes it as an imported log
(``tests/log_flights.py``), then times, median of ``--repeats``:

- reading the folder back (``read_logged_flight``: the baseline, its CSV parse);
- the identification alone (``identify``);
- the model replay on its held-out 30 % (``replay_model``, every 0.25 s, horizons to 1 s).

Usage::

    python benchmarks/bench_identify.py [--minutes M] [--repeats R]

Prints each median, the ratio to the baseline measured in the same run, and the log's
duration over the identification's time; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from log_flights import write_log_folder  # noqa: E402
from quadsim.logs.actuation import Actuation  # noqa: E402
from quadsim.logs.identify import identify  # noqa: E402
from quadsim.logs.logged_flight import read_logged_flight  # noqa: E402
from quadsim.logs.model_replay import replay_model  # noqa: E402
from quadsim.physics.vehicles import vehicle  # noqa: E402


def flight(minutes: float) -> dict:
    """The x500 along a Lissajous knot for ``minutes``, from the ground (the airborne rule is a
    height above the start)."""
    return {
        "vehicle": {"preset": "x500"},
        "controller": {"type": "cascade"},
        "trajectory": {
            "type": "lissajous",
            "semi_axes": [4.0, 3.0, 0.5],
            "harmonics": [3.0, 2.0, 1.0],
            "phase": [0.0, 0.0, 0.0],
            "period": 20.0,
            "center": [0.0, 0.0, 2.0],
            "ramp_time": 4.0,
        },
        "simulation": {"duration": 60.0 * minutes, "dt": 0.001},
        "sensors": {"seed": 3, "imu": {"rate": 200.0}},
    }


def median_time(call, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    x500 = vehicle("x500")
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log"
        start = time.perf_counter()
        write_log_folder(log, flight(args.minutes), motor_rate=10.0)
        print(
            f"flew and wrote a {args.minutes:g}-minute log in {time.perf_counter() - start:.1f} s"
        )
        read, logged = median_time(lambda: read_logged_flight(log), args.repeats)
        fit, found = median_time(lambda: identify(logged, x500), args.repeats)
        act = Actuation.of_vehicle(x500, logged.rotors, found.curve)
        replay_model(logged, "x500", act, within=found.held_out)  # compiles the stepper once
        replay, errors = median_time(
            lambda: replay_model(logged, "x500", act, within=found.held_out), args.repeats
        )
    samples = logged.t.size
    print(f"{samples} samples at {1 / logged.dt:.0f} Hz, {found.samples} fitted")
    print(f"read the folder (baseline): {read:8.3f} s")
    print(f"identify:                   {fit:8.3f} s  ({fit / read:.2f} x the read; "
          f"{60 * args.minutes / fit:.0f} x real time)")  # fmt: skip
    shown = f"replay ({errors.starts.size} windows):"
    print(f"{shown:28s}{replay:8.3f} s  ({replay / read:.2f} x the read)")
    for estimate in found.estimates.values():
        kind = "fitted" if estimate.determined else "kept"
        print(f"  {estimate.name}: {estimate.value:.5g} ({kind})")


if __name__ == "__main__":
    main()
