"""Throughput of the batched loops, in vehicle-steps per second, against two baselines.

Measured in the same run, on the same flights (the seed's manoeuvre with the
script preset, each vehicle with its own mass, 1 ms steps):

* the compiled batched loop (:mod:`quadsim.engine.batch_kernel`) on all cores, for
  the seed's model (Euler angles, PD, explicit Euler) and for the quaternion
  body with RK4, each in float64 and in float32 (``precision``, in alternating rounds),
  and for the seed's model on one thread (how far it scales);
* plain Python: one step of the seed's model written here (:func:`seed_step`)
  as a loop over time and vehicles in the interpreter, on the first vehicles;
* NumPy: the same step for all vehicles at once as array expressions, the
  time loop in Python;
* end to end: :func:`quadsim.sim.batch.fly_batch` of the same flights read by the
  scenario loader (``scenarios/seed.toml``, each with its own ``vehicle.mass``),
  packing, grouping and metrics included, against its compiled loop on inputs
  packed beforehand, the two timed in alternation (issue 26: at least 90 %).

Both baselines are checked against the compiled loop's end states. (The
compiled loop itself run by the interpreter, ``NUMBA_DISABLE_JIT=1``, is no
fair baseline: its fused multiply-adds are computed exactly with rationals.)

Usage::

    python benchmarks/bench_batch.py [--vehicles N] [--seconds S] [--repeats R]

Prints medians and ratios; asserts nothing. Targets (issue 5): 2e8
vehicle-steps/s for the seed's model, 5e7 for the quaternion body with RK4,
on this 2-core machine.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
import tomllib
from pathlib import Path

import numpy as np

SEED_TARGET = 2e8
QUATERNION_RK4_TARGET = 5e7
#: The share of its compiled loop's rate that fly_batch reaches end to end (issue 26).
END_TO_END_TARGET = 0.9
#: Vehicles the plain-Python baseline flies (it is slow).
PYTHON_VEHICLES = 8
SEED_FILE = Path(__file__).resolve().parent.parent / "scenarios" / "seed.toml"


def flights(vehicles: int, seconds: float, attitude: str = "euler", integrator: str = "euler"):
    """``vehicles`` seed-model flights of ``seconds`` s with masses spread over +-20 %."""
    import dataclasses

    import quadsim
    from quadsim.sim.options import ModelOptions

    chosen = quadsim.preset("script")
    seed = quadsim.StepScenario.seed()
    # Short runs (the interpreted baseline) step at half time so that they are closed-loop.
    scenario = dataclasses.replace(
        seed, duration=seconds, step_time=min(seed.step_time, seconds / 2)
    )
    options = ModelOptions(attitude=attitude, integrator=integrator)
    masses = np.linspace(0.8, 1.2, vehicles) * chosen.vehicle.mass
    return [
        (dataclasses.replace(chosen, vehicle=dataclasses.replace(chosen.vehicle, mass=m)),
         scenario, options)
        for m in masses
    ]  # fmt: skip


def inputs_of(runs):
    """The packed inputs of a list of flights that fly as one group."""
    from quadsim.sim.batch import BatchInputs
    from quadsim.sim.flight_arrays import flight_arrays

    return BatchInputs.from_flights([(flight_arrays(*run), run[1]) for run in runs])


def time_compiled(inputs, repeats: int) -> float:
    """Median vehicle-steps per second of the compiled batched loop."""
    return time_precisions(inputs, repeats, ("float64",))[0]


def time_precisions(inputs, repeats: int, precisions=("float64", "float32")) -> list[float]:
    """:func:`time_compiled` in each of ``precisions``, timed in alternating rounds (one run
    of each per round), so that a change of the machine's load shifts them alike."""
    for precision in precisions:
        inputs.fly(precision=precision)  # compile or load from the cache
    times = [[] for _ in precisions]
    for _ in range(repeats):
        for precision, spent in zip(precisions, times, strict=True):
            start = time.perf_counter()
            inputs.fly(precision=precision)
            spent.append(time.perf_counter() - start)
    return [inputs.size * (inputs.n - 1) / statistics.median(spent) for spent in times]


def loaded_runs(vehicles: int, seconds: float) -> list:
    """The flights of :func:`flights` as the scenario loader gives them: RunSpecs of
    ``scenarios/seed.toml`` with ``vehicle.mass`` and ``simulation.duration`` set."""
    import quadsim
    from quadsim.io.scenario_file import run_spec_from_dict

    data = tomllib.loads(SEED_FILE.read_text())
    data["simulation"]["duration"] = seconds
    data["setpoints"]["step_time"] = min(data["setpoints"]["step_time"], seconds / 2)
    masses = np.linspace(0.8, 1.2, vehicles) * quadsim.preset("script").vehicle.mass
    return [
        run_spec_from_dict({**data, "vehicle": {**data["vehicle"], "mass": float(m)}})
        for m in masses
    ]


def time_end_to_end(runs, repeats: int) -> tuple[float, float]:
    """Median vehicle-steps per second of ``fly_batch(runs)`` and of its compiled loop
    (:meth:`BatchInputs.fly` on the same flights packed beforehand), timed in turn so
    that both see the same load of a shared machine."""
    from quadsim.sim.batch import fly_batch

    inputs = inputs_of([(run.preset, run.scenario, run.options) for run in runs])
    fly_batch(runs)  # compile or load from the cache
    inputs.fly()
    whole, loop = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        fly_batch(runs)
        whole.append(time.perf_counter() - start)
        start = time.perf_counter()
        inputs.fly()
        loop.append(time.perf_counter() - start)
    steps = inputs.size * (inputs.n - 1)
    return steps / statistics.median(whole), steps / statistics.median(loop)


def seed_step(x, previous, first, setpoint, mass, constants, lib):
    """One explicit-Euler step of the seed's model under its PD (the script's thrust law).

    ``x`` and ``previous`` are lists of the 12 state components, each a float
    (the plain-Python loop, ``lib=math``) or an array over vehicles (NumPy,
    ``lib=numpy``): the same arithmetic serves both baselines.
    """
    g, ix, iy, iz, h, gains = constants
    z, phi, theta, psi = x[2], x[6], x[7], x[8]
    rates = [0.0 * v for v in (z, phi, theta, psi)] if first else [
        (now - before) / h for now, before in zip((z, phi, theta, psi),
                                                   (previous[2], previous[6], previous[7],
                                                    previous[8]), strict=True)
    ]  # fmt: skip
    e_z, e_phi, e_theta, e_psi = (s - v for s, v in zip(setpoint, (z, phi, theta, psi),
                                                        strict=True))  # fmt: skip
    sphi, cphi, sth, cth = lib.sin(phi), lib.cos(phi), lib.sin(theta), lib.cos(theta)
    spsi, cpsi = lib.sin(psi), lib.cos(psi)
    u1 = mass * (g + gains.kp_z * e_z - gains.kd_z * rates[0]) / (cphi * cth)
    u2 = gains.kp_phi * e_phi - gains.kd_phi * rates[1]
    u3 = gains.kp_theta * e_theta - gains.kd_theta * rates[2]
    u4 = gains.kp_psi * e_psi - gains.kd_psi * rates[3]
    p, q, r = x[9], x[10], x[11]
    derivative = (
        x[3], x[4], x[5],
        (sth * cphi * cpsi + spsi * sphi) * u1 / mass,
        (spsi * sth * cphi - cpsi * sphi) * u1 / mass,
        cphi * cth * u1 / mass - g,
        p + sphi * sth / cth * q + cphi * sth / cth * r,
        cphi * q - sphi * r,
        sphi / cth * q + cphi / cth * r,
        (u2 + q * r * (iy - iz)) / ix, (u3 + r * p * (iz - ix)) / iy,
        (u4 + p * q * (ix - iy)) / iz,
    )  # fmt: skip
    return [v + h * d for v, d in zip(x, derivative, strict=True)]


def _seed_constants(runs):
    """(constants, masses, step sample, setpoint) of the benchmark's flights."""
    chosen, scenario, _ = runs[0]
    vehicle = chosen.vehicle
    constants = (vehicle.g, vehicle.Ix, vehicle.Iy, vehicle.Iz, scenario.dt, chosen.gains)
    masses = np.array([run[0].vehicle.mass for run in runs])
    return constants, masses, scenario.step_index, tuple(scenario.amplitudes)


def numpy_seed_steps(runs, steps: int) -> tuple[float, np.ndarray]:
    """Vehicle-steps per second of the seed's step as NumPy array code, and the end states."""
    constants, masses, k0, amplitudes = _seed_constants(runs)
    x = [np.zeros(len(runs)) for _ in range(12)]
    previous = x
    start = time.perf_counter()
    for k in range(steps):
        setpoint = amplitudes if k >= k0 else (0.0, 0.0, 0.0, 0.0)
        x, previous = seed_step(x, previous, k == 0, setpoint, masses, constants, np), x
    elapsed = time.perf_counter() - start
    return len(runs) * steps / elapsed, np.array(x)


def python_seed_steps(runs, steps: int) -> tuple[float, np.ndarray]:
    """Vehicle-steps per second of the same step as a plain-Python loop, and the end states."""
    constants, masses, k0, amplitudes = _seed_constants(runs)
    ends = []
    start = time.perf_counter()
    for mass in masses:
        x = [0.0] * 12
        previous = x
        for k in range(steps):
            setpoint = amplitudes if k >= k0 else (0.0, 0.0, 0.0, 0.0)
            x, previous = seed_step(x, previous, k == 0, setpoint, mass, constants, math), x
        ends.append(x)
    elapsed = time.perf_counter() - start
    return len(runs) * steps / elapsed, np.array(ends).T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()

    import numba

    runs = flights(args.vehicles, args.seconds)
    seed, seed_single = time_precisions(inputs_of(runs), args.repeats)
    # The same on one thread: how far the cores scale (on a shared machine, less when
    # another tenant takes part of a core).
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    seed_one_thread = time_compiled(inputs_of(runs), args.repeats)
    numba.set_num_threads(threads)
    quaternion, quaternion_single = time_precisions(
        inputs_of(flights(args.vehicles, args.seconds, "quaternion", "rk4")), args.repeats
    )
    steps = round(args.seconds / 1e-3)
    numpy_rate, numpy_end = numpy_seed_steps(runs, steps)
    python_rate, python_end = python_seed_steps(runs[:PYTHON_VEHICLES], steps)
    end_to_end, loop = time_end_to_end(loaded_runs(args.vehicles, args.seconds), args.repeats)
    inputs = inputs_of(runs)
    record = inputs.fly(record_every=inputs.n - 1).record
    numpy_agreement = np.max(np.abs(record[-1] - numpy_end))
    python_agreement = np.max(np.abs(record[-1][:, :PYTHON_VEHICLES] - python_end))

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.config.NUMBA_NUM_THREADS} threads; {args.vehicles} vehicles x "
          f"{args.seconds:g} s at 1 ms, medians of {args.repeats}")  # fmt: skip
    print(
        f"seed model, compiled batch:        {seed:10.3g} vehicle-steps/s "
        f"(target {SEED_TARGET:.0e}: {'met' if seed >= SEED_TARGET else 'NOT met'})"
    )
    print(
        f"seed model, compiled, float32:     {seed_single:10.3g} vehicle-steps/s "
        f"-> {seed_single / seed:.2f}x float64's (same run, in turn)"
    )
    print(
        f"seed model, compiled, 1 thread:    {seed_one_thread:10.3g} vehicle-steps/s "
        f"-> {threads} threads are {seed / seed_one_thread:.2f}x faster"
    )
    print(
        f"quaternion + RK4, compiled batch:  {quaternion:10.3g} vehicle-steps/s "
        f"(target {QUATERNION_RK4_TARGET:.0e}: "
        f"{'met' if quaternion >= QUATERNION_RK4_TARGET else 'NOT met'})"
    )
    print(
        f"quaternion + RK4, float32:         {quaternion_single:10.3g} vehicle-steps/s "
        f"-> {quaternion_single / quaternion:.2f}x float64's (same run, in turn)"
    )
    print(
        f"seed model, NumPy arrays:          {numpy_rate:10.3g} vehicle-steps/s "
        f"-> compiled is {seed / numpy_rate:.0f}x faster "
        f"(end states agree to {numpy_agreement:.1e})"
    )
    print(
        f"seed model, plain Python loop:     {python_rate:10.3g} vehicle-steps/s "
        f"-> compiled is {seed / python_rate:.0f}x faster "
        f"(end states of {PYTHON_VEHICLES} vehicles agree to {python_agreement:.1e})"
    )
    print(
        f"seed model, fly_batch end to end:  {end_to_end:10.3g} vehicle-steps/s "
        f"against its loop's {loop:.3g} (same run, in turn): {end_to_end / loop:.2f} "
        f"(target {END_TO_END_TARGET:.2f}: "
        f"{'met' if end_to_end >= END_TO_END_TARGET * loop else 'NOT met'})"
    )


if __name__ == "__main__":
    main()
