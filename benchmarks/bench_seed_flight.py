"""Time the seed's 10 s flight: the compiled loop against the same code interpreted.

The baseline is not a second implementation: it is the very same kernel and
equation functions run by the Python interpreter (numba's ``NUMBA_DISABLE_JIT=1``
in a child process), so the ratio measures compilation alone. Also times
``quadsim reproduce`` end to end on a warm cache.

Usage::

    python benchmarks/bench_seed_flight.py [--repeats N]

Prints medians; asserts nothing. Targets (issue 2): under 1 ms per compiled
10 s flight, ``quadsim reproduce`` under 3 s on a warm cache.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

KERNEL_TARGET_S = 1e-3
REPRODUCE_TARGET_S = 3.0


def time_kernel(repeats: int) -> dict:
    """Median wall time of the kernel alone and of simulate(), over ``repeats`` flights."""
    import quadsim
    from quadsim.sim.flight_arrays import kernel_arguments
    from quadsim.sim.options import ModelOptions

    chosen = quadsim.preset("script")
    scenario = quadsim.StepScenario.seed()
    call = kernel_arguments(chosen, scenario, ModelOptions())
    n = scenario.n_samples
    call.run()  # compile or load from the cache
    kernel, end_to_end = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        call.run()
        kernel.append(time.perf_counter() - start)
        start = time.perf_counter()
        quadsim.simulate(chosen, scenario)
        end_to_end.append(time.perf_counter() - start)
    return {
        "steps": n - 1,
        "kernel_s": statistics.median(kernel),
        "simulate_s": statistics.median(end_to_end),
    }


def time_interpreted(repeats: int) -> dict:
    """The same measurement in a child process with the JIT disabled."""
    child = subprocess.run(
        [sys.executable, __file__, "--child", "--repeats", str(repeats)],
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(child.stdout)


def time_reproduce() -> float:
    """Wall time of ``quadsim reproduce`` (both presets), second of two runs."""
    with tempfile.TemporaryDirectory() as out:
        command = [sys.executable, "-m", "quadsim", "reproduce", "--out", out]
        subprocess.run(command, check=True, capture_output=True)  # warm the cache
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="flights timed (default 50)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(time_kernel(max(3, args.repeats // 10))))
        return

    compiled = time_kernel(args.repeats)
    interpreted = time_interpreted(args.repeats)
    reproduce_s = time_reproduce()
    steps = compiled["steps"]
    print(f"seed manoeuvre: {steps} explicit-Euler steps (10 s at 1 ms); {os.cpu_count()} cores")
    print(f"{'':28} {'per flight':>12} {'steps/s':>12}")
    rows = (
        ("compiled kernel", compiled["kernel_s"]),
        ("compiled simulate()", compiled["simulate_s"]),
        ("interpreted kernel", interpreted["kernel_s"]),
        ("interpreted simulate()", interpreted["simulate_s"]),
    )
    for label, seconds in rows:
        print(f"{label:28} {seconds * 1e3:>9.3f} ms {steps / seconds:>12.3e}")
    print(f"speed-up of the compiled kernel: {interpreted['kernel_s'] / compiled['kernel_s']:.0f}x")
    met = "met" if compiled["kernel_s"] < KERNEL_TARGET_S else "NOT met"
    print(f"target: compiled flight < {KERNEL_TARGET_S * 1e3:.0f} ms: {met}")
    met = "met" if reproduce_s < REPRODUCE_TARGET_S else "NOT met"
    print(
        f"quadsim reproduce (both presets, warm cache): {reproduce_s:.2f} s; "
        f"target < {REPRODUCE_TARGET_S:.0f} s: {met}"
    )


if __name__ == "__main__":
    main()
