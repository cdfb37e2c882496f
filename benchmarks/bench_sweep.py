"""Throughput of a sweep in this process, in flights per second, against the compiled loop alone.

A Monte Carlo sweep of the seed's manoeuvre (``scenarios/seed.toml``: 10 s at
1 ms, the script preset) over the vehicle's mass (+-20 %) and its roll and
pitch inertias (+-10 %: at -13 % the two would sum to less than the yaw inertia, which
no rigid body has and the spec's check refuses), cut into chunks. Measured in the same run:

* the sweep: :func:`quadsim.sweep.runner.run_sweep` in this process, from the spec to
  the written table (chunks, summary, no figures);
* its parts, on one chunk: building the flights' arrays from the spec as the
  sweep does (:func:`quadsim.sweep.vary.chunk_inputs`: the first flight built
  once, the values written into the stacked arrays), and, for comparison,
  through the scenario loader one flight at a time in Python (what every
  flight cost before); and flying them in the compiled batched loop alone
  (:meth:`quadsim.sim.batch.BatchInputs.fly`), the baseline: how close the
  sweep comes to the loop it drives.

Usage::

    python benchmarks/bench_sweep.py [--flights N] [--chunk-size C] [--repeats R]

Prints medians and ratios; asserts nothing.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from timing import median_seconds

SEED_SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "seed.toml"


def write_spec(folder: Path, flights: int, chunk_size: int) -> Path:
    """The benchmark's sweep spec, in ``folder``."""
    path = folder / "bench.toml"
    path.write_text(
        f"""name = "bench"
scenario = "{SEED_SCENARIO.as_posix()}"
chunk_size = {chunk_size}
[random]
samples = {flights}
seed = 5
"vehicle.mass" = {{ uniform = [-0.2, 0.2], relative = true }}
"vehicle.Ix" = {{ uniform = [-0.1, 0.1], relative = true }}
"vehicle.Iy" = {{ uniform = [-0.1, 0.1], relative = true }}
[plots]
figures = false
"""
    )
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=16384)
    parser.add_argument("--chunk-size", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    from quadsim.sim.batch import BatchInputs
    from quadsim.sim.flight_arrays import flight_arrays
    from quadsim.sweep.runner import run_chunk, run_sweep
    from quadsim.sweep.spec import flight_overrides, flight_run_spec, flight_values, load_sweep
    from quadsim.sweep.vary import chunk_inputs

    with tempfile.TemporaryDirectory() as folder:
        spec = load_sweep(write_spec(Path(folder), args.flights, args.chunk_size))
        run_chunk(spec, 0)  # compile or load the loops from the cache
        counter = iter(range(10**9))
        sweep = median_seconds(lambda: run_sweep(spec, Path(folder) / f"out{next(counter)}"),
                            args.repeats)  # fmt: skip

        start, stop = spec.chunk_bounds(0)
        values = flight_values(spec, start, stop)

        def build():
            return [flight_run_spec(spec, flight_overrides(spec, values, row), start + row)
                    for row in range(stop - start)]  # fmt: skip

        loader = median_seconds(build, args.repeats)
        varied = median_seconds(lambda: chunk_inputs(spec, start, stop, values), args.repeats)
        runs = build()
        inputs = BatchInputs.from_flights(
            [(flight_arrays(run.preset, run.scenario, run.options), run.scenario) for run in runs]
        )
        loop = median_seconds(inputs.fly, args.repeats)

    steps = inputs.n - 1
    chunk = stop - start
    sweep_rate = spec.n_flights / sweep
    loop_rate = chunk / loop
    print(f"{spec.n_flights} flights of {steps} steps in chunks of {chunk}, medians of "
          f"{args.repeats}")  # fmt: skip
    print(
        f"sweep in this process:      {sweep_rate:10.4g} flights/s "
        f"({sweep_rate * steps:.3g} vehicle-steps/s, {sweep:.2f} s in all)"
    )
    print(
        f"  building the flights:     {chunk / varied:10.4g} flights/s "
        f"({varied / chunk * 1e3:.4f} ms per flight, values written into the arrays)"
    )
    print(
        f"  (through the loader:      {chunk / loader:10.4g} flights/s, "
        f"{loader / chunk * 1e3:.3f} ms per flight)"
    )
    print(
        f"  compiled loop alone:      {loop_rate:10.4g} flights/s "
        f"({loop_rate * steps:.3g} vehicle-steps/s) -> the sweep runs at "
        f"{sweep_rate / loop_rate:.1%} of it"
    )


if __name__ == "__main__":
    main()
