"""Steps per second of the compiled loop for each body and integrator, and with full physics.

Every configuration flies the seed's 10 s manoeuvre (10 000 plant steps) in
one thread; the figure is the median over repeated flights of the compiled
flight (``KernelCall.run``: the loop and the log's completion), and each row
shows its ratio to the seed's own configuration measured in the same run.

Usage::

    python benchmarks/bench_model_options.py [--repeats N]

Prints figures; asserts nothing. Target (issue 3): RK4 with the quaternion
body, motor lag, drag and Dryden turbulence above 2e6 steps/s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

FULL_PHYSICS_TARGET = 2e6


def configurations():
    """(label, ModelOptions) pairs, the seed's first."""
    from quadsim.physics.wind import DrydenTurbulence, Wind
    from quadsim.sim.options import Actuator, Aerodynamics, ModelOptions

    rows = [("seed: euler body, explicit euler", ModelOptions())]
    for attitude in ("euler", "quaternion"):
        for integrator in ("euler", "semi-implicit", "rk4"):
            if (attitude, integrator) != ("euler", "euler"):
                label = f"{attitude} body, {integrator}"
                rows.append((label, ModelOptions(attitude=attitude, integrator=integrator)))
    full = ModelOptions(
        attitude="quaternion",
        integrator="rk4",
        actuator=Actuator(model="rotors", time_constant=0.02),
        aerodynamics=Aerodynamics(
            linear_drag=(0.1, 0.1, 0.15), quadratic_drag=(0.01, 0.01, 0.02),
            rotational_damping=(1e-3, 1e-3, 1e-3),
        ),
        wind=Wind(
            constant=(2.0, 0.0, 0.0),
            turbulence=DrydenTurbulence((1.0, 1.0, 0.5), (200.0, 200.0, 50.0), 10.0, seed=1),
        ),
        gyroscopic=True,
    )  # fmt: skip
    rows.append(("full: quaternion, rk4, lag, drag, Dryden, gyro", full))
    return rows


def median_flight_seconds(options, repeats: int) -> tuple[float, int]:
    import quadsim
    from quadsim.sim.flight_arrays import kernel_arguments

    chosen = quadsim.preset("script")
    scenario = quadsim.StepScenario.seed()
    call = kernel_arguments(chosen, scenario, options)
    call.run()  # compile or load from the cache
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call.run()
        times.append(time.perf_counter() - start)
    return statistics.median(times), scenario.n_samples - 1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30, help="flights timed each (default 30)")
    args = parser.parse_args()
    print(f"10 s seed manoeuvre at 1 kHz, one thread; {os.cpu_count()} cores on this machine")
    print(f"{'configuration':50} {'per flight':>11} {'steps/s':>10} {'vs seed':>8}")
    baseline = None
    full_rate = None
    for label, options in configurations():
        seconds, steps = median_flight_seconds(options, args.repeats)
        rate = steps / seconds
        baseline = baseline or rate
        full_rate = rate if label.startswith("full") else full_rate
        print(f"{label:50} {seconds * 1e3:8.3f} ms {rate:10.3e} {rate / baseline:8.2f}")
    met = "met" if full_rate > FULL_PHYSICS_TARGET else "NOT met"
    print(f"target: full physics > {FULL_PHYSICS_TARGET:.0e} steps/s: {met}")


if __name__ == "__main__":
    main()
