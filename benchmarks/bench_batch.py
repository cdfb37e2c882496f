"""Throughput of the batched loops, in vehicle-steps per second, against two baselines.

Measured in the same run, on the same flights (the seed's manoeuvre with the
script preset, each vehicle with its own mass, 1 ms steps):

* the compiled batched loop (:mod:`quadsim.batch_kernel`) on all cores, for
  the seed's model (Euler angles, PD, explicit Euler) and for the quaternion
  body with RK4;
* plain Python: the very same loop and equation functions run by the
  interpreter (``NUMBA_DISABLE_JIT=1`` in a child process), few vehicles and steps;
* NumPy: one step of the seed's model for all vehicles at once as array
  expressions (written here, checked against the compiled loop), the time
  loop in Python.

Usage::

    python benchmarks/bench_batch.py [--vehicles N] [--seconds S] [--repeats R]

Prints medians and ratios; asserts nothing. Targets (issue 5): 2e8
vehicle-steps/s for the seed's model, 5e7 for the quaternion body with RK4,
on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

SEED_TARGET = 2e8
QUATERNION_RK4_TARGET = 5e7


def flights(vehicles: int, seconds: float, attitude: str = "euler", integrator: str = "euler"):
    """``vehicles`` seed-model flights of ``seconds`` s with masses spread over +-20 %."""
    import dataclasses

    import quadsim
    from quadsim.model import ModelOptions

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
    from quadsim.batch import BatchInputs
    from quadsim.simulation import flight_arrays

    return BatchInputs.from_flights([(flight_arrays(*run), run[1]) for run in runs])


def time_compiled(inputs, repeats: int) -> float:
    """Median vehicle-steps per second of the compiled batched loop."""
    inputs.fly()  # compile or load from the cache
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        inputs.fly()
        times.append(time.perf_counter() - start)
    return inputs.size * (inputs.n - 1) / statistics.median(times)


def numpy_seed_steps(runs, steps: int) -> tuple[float, np.ndarray]:
    """Vehicle-steps per second of the seed's step as NumPy array code, and the end state."""
    from quadsim import layout

    chosen, scenario, _ = runs[0]
    gains = chosen.gains
    mass = np.array([run[0].vehicle.mass for run in runs])
    g, ix, iy, iz = (getattr(chosen.vehicle, name) for name in ("g", "Ix", "Iy", "Iz"))
    h = scenario.dt
    k0 = scenario.step_index
    target = np.array(scenario.amplitudes)[:, None]
    x = np.zeros((layout.N_STATE, len(runs)))
    previous = x.copy()
    start = time.perf_counter()
    for k in range(steps):
        z, phi, theta, psi = x[layout.Z], x[layout.PHI], x[layout.THETA], x[layout.PSI]
        rates = np.zeros((4, len(runs))) if k == 0 else (
            x[[layout.Z, layout.PHI, layout.THETA, layout.PSI]]
            - previous[[layout.Z, layout.PHI, layout.THETA, layout.PSI]]) / h  # fmt: skip
        setpoint = target if k >= k0 else np.zeros_like(target)
        error = setpoint - np.stack((z, phi, theta, psi))
        sphi, cphi, sth, cth, spsi, cpsi = (np.sin(phi), np.cos(phi), np.sin(theta),
                                            np.cos(theta), np.sin(psi), np.cos(psi))  # fmt: skip
        u1 = mass * (g + gains.kp_z * error[0] - gains.kd_z * rates[0]) / (cphi * cth)
        u2 = gains.kp_phi * error[1] - gains.kd_phi * rates[1]
        u3 = gains.kp_theta * error[2] - gains.kd_theta * rates[2]
        u4 = gains.kp_psi * error[3] - gains.kd_psi * rates[3]
        p, q, r = x[layout.P], x[layout.Q], x[layout.R]
        derivative = np.stack((
            x[layout.VX], x[layout.VY], x[layout.VZ],
            (sth * cphi * cpsi + spsi * sphi) * u1 / mass,
            (spsi * sth * cphi - cpsi * sphi) * u1 / mass,
            cphi * cth * u1 / mass - g,
            p + sphi * sth / cth * q + cphi * sth / cth * r,
            cphi * q - sphi * r,
            sphi / cth * q + cphi / cth * r,
            (u2 + q * r * (iy - iz)) / ix, (u3 + r * p * (iz - ix)) / iy,
            (u4 + p * q * (ix - iy)) / iz,
        ))  # fmt: skip
        previous = x
        x = x + h * derivative
    elapsed = time.perf_counter() - start
    return len(runs) * steps / elapsed, x


def time_interpreted(vehicles: int, steps: int) -> float:
    """Vehicle-steps per second of the batched loop interpreted (child process)."""
    child = subprocess.run(
        [sys.executable, __file__, "--child", "--vehicles", str(vehicles),
         "--seconds", str(steps * 1e-3)],
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, capture_output=True, text=True,
        check=True,
    )  # fmt: skip
    return json.loads(child.stdout)["rate"]


def child(vehicles: int, seconds: float) -> None:
    """Run by time_interpreted with the JIT off: one timed batch."""
    inputs = inputs_of(flights(vehicles, seconds))
    start = time.perf_counter()
    inputs.fly(block=8)
    elapsed = time.perf_counter() - start
    print(json.dumps({"rate": inputs.size * (inputs.n - 1) / elapsed}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.vehicles, args.seconds)
        return

    import numba

    runs = flights(args.vehicles, args.seconds)
    seed = time_compiled(inputs_of(runs), args.repeats)
    quaternion = time_compiled(
        inputs_of(flights(args.vehicles, args.seconds, "quaternion", "rk4")), args.repeats
    )
    numpy_rate, numpy_end = numpy_seed_steps(runs, round(args.seconds / 1e-3))
    inputs = inputs_of(runs)
    _, _, _, record = inputs.fly(record_every=inputs.n - 1)
    agreement = np.max(np.abs(record[-1] - numpy_end))
    python_rate = time_interpreted(8, 500)

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.config.NUMBA_NUM_THREADS} threads; {args.vehicles} vehicles x "
          f"{args.seconds:g} s at 1 ms, medians of {args.repeats}")  # fmt: skip
    print(
        f"seed model, compiled batch:        {seed:10.3g} vehicle-steps/s "
        f"(target {SEED_TARGET:.0e}: {'met' if seed >= SEED_TARGET else 'NOT met'})"
    )
    print(
        f"quaternion + RK4, compiled batch:  {quaternion:10.3g} vehicle-steps/s "
        f"(target {QUATERNION_RK4_TARGET:.0e}: "
        f"{'met' if quaternion >= QUATERNION_RK4_TARGET else 'NOT met'})"
    )
    print(
        f"seed model, NumPy arrays:          {numpy_rate:10.3g} vehicle-steps/s "
        f"-> compiled is {seed / numpy_rate:.0f}x faster "
        f"(end states agree to {agreement:.1e})"
    )
    print(f"seed model, plain Python (same code, JIT off): {python_rate:10.3g} vehicle-steps/s "
          f"-> compiled is {seed / python_rate:.0f}x faster")  # fmt: skip


if __name__ == "__main__":
    main()
