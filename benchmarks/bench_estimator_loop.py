"""Batched throughput flying on the ESKF's estimate against flying on the truth, in one run.

The same batch of Crazyflie hovers (``scenarios/crazyflie2_eskf_mocap.toml``: the cascade
controller at 500 Hz, the rotors' lag, 1 kHz plant) is flown twice through
:func:`quadsim.sim.batch.fly_batch`: on the truth (no sensors, no estimator) and on the
estimate (IMU at 500 Hz with the ESKF predicting at every IMU sample, motion capture at
100 Hz correcting). After a warm-up (the compile is not timed) the two are timed in turn,
``--repeats`` pairs; it prints the median simulated seconds per wall-clock second over all
vehicles and the median of the pairs' ratios estimate / truth. The issue's target: the
estimate keeps at least a quarter of the truth-fed throughput.

Usage::

    python benchmarks/bench_estimator_loop.py [--vehicles N] [--repeats R] [--threads T]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

from quadsim import load_scenario
from quadsim.control.estimation.config import Estimator
from quadsim.sim.batch import fly_batch
from quadsim.sim.options import Sensors

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "crazyflie2_eskf_mocap.toml"


def runs(vehicles: int, estimate: bool) -> list:
    """``vehicles`` copies of the example, seeds 0.., on the estimate or on the truth."""
    spec = load_scenario(SCENARIO)
    out = []
    for seed in range(vehicles):
        if estimate:
            sensors = dataclasses.replace(spec.options.sensors, seed=seed)
            options = dataclasses.replace(spec.options, sensors=sensors)
        else:
            options = dataclasses.replace(spec.options, sensors=Sensors(), estimator=Estimator())
        out.append(dataclasses.replace(spec, options=options))
    return out


def timed(batch: list, threads: int | None) -> float:
    """Wall-clock seconds of one batched flight of ``batch``."""
    start = time.perf_counter()
    result = fly_batch(batch, threads=threads)
    elapsed = time.perf_counter() - start
    assert (result.status == "success").all(), result.status
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicles", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    truth, estimate = runs(args.vehicles, False), runs(args.vehicles, True)
    for batch in (truth, estimate):  # compile and warm up
        timed(batch, args.threads)
    # Alternated, so that both see the same load; the ratio is the median of the pairs'.
    pairs = [(timed(truth, args.threads), timed(estimate, args.threads))
             for _ in range(args.repeats)]  # fmt: skip
    seconds = sum(spec.scenario.duration for spec in truth)
    on_truth = seconds / statistics.median(t for t, _ in pairs)
    on_estimate = seconds / statistics.median(e for _, e in pairs)
    ratio = statistics.median(t / e for t, e in pairs)
    print(f"{args.vehicles} vehicles x {truth[0].scenario.duration:g} s, median of "
          f"{args.repeats} alternated pairs")  # fmt: skip
    print(f"on the truth:    {on_truth:10.1f} simulated s per s")
    print(f"on the estimate: {on_estimate:10.1f} simulated s per s (IMU 500 Hz + ESKF + mocap)")
    print(f"ratio estimate / truth: {ratio:.3f} (target >= 0.25)")


if __name__ == "__main__":
    main()
