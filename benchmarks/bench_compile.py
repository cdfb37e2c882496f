"""Cold compile time of each compiled variant the examples use (what a first run waits for).

Each variant of :data:`quadsim.warmup.ALL_VARIANTS` (and of ``ENVIRONMENT_VARIANTS``, the
environments' step, with the ``rl`` extra) is flown briefly in a fresh
interpreter whose compiled-code cache is an empty temporary folder
(``QUADSIM_CACHE_DIR``), so every variant compiles from nothing, as on a
user's first run. Printed: the seconds of each (median of ``--repeat`` runs),
the import time of the package measured the same way (the floor under every
figure), and the total.

Run:  .venv/bin/python benchmarks/bench_compile.py [--repeat N] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

_FLY_ONE = """
import sys, time
start = time.perf_counter()
from quadsim.warmup import ALL_VARIANTS, ENVIRONMENT_VARIANTS, warmup
imported = time.perf_counter() - start
if sys.argv[1] != "-":
    variant = next(v for v in ALL_VARIANTS + ENVIRONMENT_VARIANTS if v.name == sys.argv[1])
    warmup([variant])
print(imported, time.perf_counter() - start)
"""


def _cold(name: str) -> tuple[float, float]:
    """(import seconds, total seconds) of one variant in a fresh process and empty cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "QUADSIM_CACHE_DIR": cache}
        began = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", _FLY_ONE, name],
            env=env, capture_output=True, text=True, check=True,
        )  # fmt: skip
        wall = time.perf_counter() - began
    imported, _ = (float(v) for v in done.stdout.split())
    return imported, wall


def main() -> None:
    from quadsim.warmup import ALL_VARIANTS, ENVIRONMENT_VARIANTS, environments_available

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs per variant (median)")
    parser.add_argument("--only", nargs="*", default=None, help="variant names to measure")
    args = parser.parse_args()
    # The environments' step too where Gymnasium (the rl extra) is installed.
    variants = ALL_VARIANTS + (ENVIRONMENT_VARIANTS if environments_available() else ())
    names = [v.name for v in variants if args.only is None or v.name in args.only]
    floor = statistics.median(_cold("-")[1] for _ in range(args.repeat))
    print(f"{'variant':<30} {'cold run (s)':>13} {'compiling (s)':>14}")
    print(f"{'(import quadsim only)':<30} {floor:>13.1f} {0.0:>14.1f}")
    total = 0.0
    for name in names:
        wall = statistics.median(_cold(name)[1] for _ in range(args.repeat))
        total += wall - floor
        print(f"{name:<30} {wall:>13.1f} {wall - floor:>14.1f}", flush=True)
    print(f"{'all ' + str(len(names)) + ' variants':<30} {'':>13} {total:>14.1f}")
    print(f"processor: {os.cpu_count()} logical cores; python {sys.version.split()[0]}")


if __name__ == "__main__":
    main()
