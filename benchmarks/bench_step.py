"""Stepping many vehicles from Python by 10 ms periods, against flying them whole, same run.

Every row flies ``--vehicles`` vehicles (each with its own mass) for
``--seconds`` s at 1 ms steps, all cores, and prints vehicle-steps per second
(one vehicle advanced by one 1 ms plant step), medians of ``--repeats``:

* the whole flight in one compiled call (:meth:`quadsim.sim.batch.BatchInputs.fly`,
  the inputs packed beforehand): for the seed's model that is the vectorised
  loop, for a model with the rotor actuator (motor lag) the scalar loop, one
  vehicle after another per core;
* the same flights stepped from Python (:class:`quadsim.sim.stepper.Stepper`),
  one call per 10 ms period, with the flights' own controller;
* the rotor model stepped with rotor speeds computed in NumPy each period
  (``commands="rotor_speeds"``), as an environment or an external controller
  would.

The stepper runs the scalar loop: against the rotor model's whole flight its
ratio is the cost of stepping alone; against the seed's vectorised loop it
also shows what the vectorisation wins.

Usage::

    python benchmarks/bench_step.py [--vehicles N] [--seconds S] [--repeats R]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from timing import median_seconds

PERIOD = 0.01  #: s per step() call


def runs(vehicles: int, seconds: float, rotors: bool) -> list:
    """``vehicles`` seed flights of ``seconds`` s, masses spread over +-20 %."""
    import quadsim
    from quadsim.io.scenario_file import run_spec_from_dict

    mass = quadsim.preset("script").vehicle.mass
    document = {
        "vehicle": {"preset": "script"},
        "simulation": {"duration": seconds},
        "setpoints": {"step_time": min(1.0, seconds / 2), "z": 1.0, "phi": 0.1},
    }
    if rotors:
        document["actuator"] = {"model": "rotors", "time_constant": 0.02, "max_speed": 1000.0}
    return [
        run_spec_from_dict({**document, "vehicle": {"preset": "script", "mass": float(m)}},
                           source="bench", name="bench")
        for m in np.linspace(0.8, 1.2, vehicles) * mass
    ]  # fmt: skip


def stepped(flights, commands: str = "controller"):
    """A function that resets a stepper of ``flights`` and steps it to the end."""
    from quadsim.sim.stepper import Stepper

    stepper = Stepper(flights, commands=commands, period=PERIOD)
    hover = None
    if commands == "rotor_speeds":
        vehicle = flights[0].preset.vehicle
        masses = np.array([f.preset.vehicle.mass for f in flights])
        hover = np.sqrt(masses * vehicle.g / (4.0 * vehicle.thrust_factor))

    def fly():
        stepper.reset()
        while stepper.running.any():
            if hover is None:
                stepper.step()
            else:
                # A proportional altitude hold computed in NumPy, as a policy would.
                z = stepper.state[:, 2]
                speeds = hover * np.sqrt(np.clip(1.0 + 0.5 * (1.0 - z), 0.1, 4.0))
                stepper.step(np.repeat(speeds[:, None], 4, axis=1))

    return fly


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    import numba

    from quadsim.sim.batch import BatchInputs
    from quadsim.sim.flight_arrays import flight_arrays

    steps = args.vehicles * round(args.seconds / 1e-3)
    threads = numba.get_num_threads()
    rows = []
    for label, rotors in (("seed model", False), ("rotor model (motor lag)", True)):
        flights = runs(args.vehicles, args.seconds, rotors)
        # The compiled loop alone, its inputs packed once (as the stepper packs them once).
        packed = BatchInputs.from_flights(
            [(flight_arrays(f.preset, f.scenario, f.options), f.scenario) for f in flights]
        )
        whole = median_seconds(
            lambda packed=packed: packed.fly(workers=threads), args.repeats, warm_up=True
        )
        stepping = median_seconds(stepped(flights), args.repeats, warm_up=True)
        rows.append((f"{label}, whole flight, one call", whole, whole))
        rows.append((f"{label}, stepped by {PERIOD * 1e3:g} ms", stepping, whole))
        if rotors:
            commanded = median_seconds(stepped(flights, "rotor_speeds"), args.repeats, warm_up=True)
            rows.append((f"{label}, rotor speeds from NumPy", commanded, whole))

    print(f"machine: {os.cpu_count()} cores, numba {numba.__version__}, "
          f"{numba.config.NUMBA_NUM_THREADS} threads; {args.vehicles} vehicles x "
          f"{args.seconds:g} s at 1 ms, medians of {args.repeats}")  # fmt: skip
    print(f"{'':48} {'vehicle-steps/s':>16} {'vs whole flight':>16}")
    for label, seconds, baseline in rows:
        rate = steps / seconds
        print(f"{label:48} {rate:16.3g} {baseline / seconds:15.2f}x")
    env_steps = args.vehicles * round(args.seconds / PERIOD) / rows[1][1]
    print(f"seed model stepped: {env_steps:.3g} periods of {PERIOD * 1e3:g} ms per second")


if __name__ == "__main__":
    main()
