"""The environments' step of a changed copy of ``engine/env_kernel.py`` against the package's,
timed in one process in alternating rounds.

On this project's hosts the same run can take 40 % longer from one process to the next,
so two versions of the kernel timed in separate processes cannot show a change of 10 %.
This script imports ``CANDIDATE`` (a copy of ``src/quadsim/engine/env_kernel.py`` with
a change) beside the package's own module, builds one ``quadsim/Hover-v0`` vector env
per kernel (the same seed), and then, in ``--rounds`` alternating rounds, times
``--calls`` calls of each kernel's :func:`step_envs` (its observation off; on with
``--observe``, whose time then counts in the control's) with the
period's plant steps and again with one plant step. Printed per kernel (medians, ms per
call of all N vehicles): the call, the control sample (the call less the plant steps) and the plant
steps (the difference scaled to the period), and the candidate's ratio to the
package's. Before timing, both kernels fly ``--check`` seeded periods from the same
states and actions and the script says whether the states agree to the bit (or the
largest difference).

numba types a named tuple argument by a fingerprint of its class *name* and fields, so
the candidate's ``Period``, ``Vehicles`` and ``Turbulence`` would take the package's
types at every call and each call would fall back to numba's slow typing (about 1.2 ms
per call, measured): the script renames the candidate's classes first.

Run::

    cp src/quadsim/engine/env_kernel.py /tmp/candidate.py   # then change it
    .venv/bin/python benchmarks/ab_env_kernel.py /tmp/candidate.py [--precision float32]
                                                 [--size 4096] [--action-mode thrust_rates]
                                                 [--rounds 25] [--calls 20] [--observe]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

import gymnasium
import numba
import numpy as np

import quadsim.envs  # noqa: F401  (registers the ids)
from quadsim.engine import env_kernel

ENV_ID = "quadsim/Hover-v0"
#: The candidate's named tuples, renamed so that numba's fingerprint tells them apart.
_BUNDLES = ("Period", "Vehicles", "Turbulence")


def load_candidate(path: Path):
    """The module of the file ``path`` (a copy of env_kernel.py), its bundles renamed."""
    name = "quadsim.engine._candidate_env_kernel"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"ab_env_kernel: cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    for bundle in _BUNDLES:
        cls = getattr(module, bundle)
        cls.__name__ = cls.__qualname__ = f"{bundle}Candidate"
    return module


class Kernel:
    """One kernel module with its own vector env; :meth:`call` advances all its vehicles."""

    def __init__(self, label: str, module, size: int, precision: str, action_mode: str,
                 observe: bool = False) -> None:  # fmt: skip
        self.label, self.module = label, module
        self.envs = gymnasium.make_vec(ENV_ID, num_envs=size, precision=precision,
                                       action_mode=action_mode,
                                       vectorization_mode="vector_entry_point")  # fmt: skip
        self.envs.reset(seed=0)
        self.fleet = self.envs.unwrapped._episodes.fleet
        self.substeps = self.fleet.substeps
        fleet = self.fleet
        constants, control = fleet._constants, fleet._control
        if len(module.ENV_BLOCK) != len(env_kernel.ENV_BLOCK):
            # A candidate of another block size: its own lanes of the same vehicles.
            constants, control = module.constants_tables(size, fleet.x.dtype)
            module.write_constants(constants, control, fleet._inputs, np.arange(size))
        self.arrays = {"x": fleet.x, "measured": fleet.measured, "sample": fleet.sample,
                       "status": fleet.status, "memory": fleet.memory,
                       "constants": constants, "control": control}  # fmt: skip
        # The environment's own arrays with the observation off (unless ``observe``): what is
        # timed is the control sample and the plant steps, which the two kernels may do
        # differently.
        self.seen = fleet.seen._replace(on=observe)

    def call(self, substeps: int) -> None:
        fleet, k = self.fleet, self.module
        period = {"h": fleet.dt, "substeps": substeps, "actions": fleet._rows,
                  "held": fleet._none_held, "chunks": numba.get_num_threads()}  # fmt: skip
        k.step_envs(
            fleet._plant, fleet._integrator, fleet._observing, fleet._inputs, fleet._tables,
            fleet._law, k.Turbulence(*fleet._turbulence),
            # The fields the candidate's bundle has (an older kernel's Period has no chunks).
            k.Period(**{name: value for name, value in period.items() if name in k.Period._fields}),
            # The fields the candidate's bundle has, of the fleet's arrays.
            k.Vehicles(**{name: self.arrays[name] for name in k.Vehicles._fields}),
            None,
            self.seen,
        )  # fmt: skip

    def restart(self, states: np.ndarray) -> None:
        """Every vehicle at ``states`` (a copy of another fleet's x), sample 10, running."""
        fleet = self.fleet
        fleet.x[:] = states
        fleet.sample[:] = 10
        fleet.status[:] = 0

    def timed(self, substeps: int, calls: int) -> float:
        start = time.perf_counter()
        for _ in range(calls):
            self.call(substeps)
        return (time.perf_counter() - start) / calls


def check(kernels: list[Kernel], periods: int) -> str:
    """Fly both kernels ``periods`` periods from the same states with the same actions
    (the hover action plus uniform noise of +-0.1) and compare their states and status."""
    states = kernels[0].fleet.x.copy()
    for kernel in kernels:
        kernel.restart(states)
    hover = kernels[0].envs.unwrapped.hover_action
    rng = np.random.default_rng(1)
    for _ in range(periods):
        actions = np.clip(hover + rng.uniform(-0.1, 0.1, kernels[0].fleet._rows.shape), -1, 1)
        for kernel in kernels:
            kernel.fleet._rows[:] = kernel.fleet.physical(actions)
            kernel.call(kernel.substeps)
    (a, a_status), (b, b_status) = ((k.fleet.x, k.fleet.status) for k in kernels)
    if np.array_equal(a, b, equal_nan=True) and np.array_equal(a_status, b_status):
        return "the same bits"
    stopped = np.count_nonzero(a_status != b_status)
    return (
        f"they differ: largest state difference {np.nanmax(np.abs(a - b)):.3g}, "
        f"{stopped} vehicles' status"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("candidate", type=Path, help="a changed copy of engine/env_kernel.py")
    parser.add_argument("--precision", choices=("float64", "float32"), default="float32")
    parser.add_argument("--size", type=int, default=4096, help="vehicles")
    parser.add_argument("--action-mode", default="thrust_rates",
                        choices=("thrust_rates", "rotor_speeds", "attitude_thrust"))  # fmt: skip
    parser.add_argument("--rounds", type=int, default=25)
    parser.add_argument("--calls", type=int, default=20, help="calls per timed run")
    parser.add_argument("--check", type=int, default=50, help="periods flown by the check")
    parser.add_argument("--observe", action="store_true",
                        help="time the observation too (its share in 'control')")  # fmt: skip
    args = parser.parse_args()
    if not args.candidate.is_file():
        print(f"ab_env_kernel: {args.candidate}: no such file", file=sys.stderr)
        raise SystemExit(2)
    candidate = load_candidate(args.candidate)
    kernels = [
        Kernel(label, module, args.size, args.precision, args.action_mode, args.observe)
        for label, module in (("package", env_kernel), ("candidate", candidate))
    ]
    for kernel in kernels:  # compile (or load) both before anything is timed
        kernel.call(kernel.substeps)
    print(f"check over {args.check} periods: {check(kernels, args.check)}")
    states = kernels[0].fleet.x.copy()
    times = {kernel.label: ([], []) for kernel in kernels}
    for _ in range(args.rounds):
        for kernel in kernels:
            for runs, substeps in zip(times[kernel.label], (kernel.substeps, 1), strict=True):
                kernel.restart(states)
                runs.append(kernel.timed(substeps, args.calls))
    print(f"{ENV_ID}, {args.action_mode}, {args.size} vehicles, {args.precision}; median of "
          f"{args.rounds} alternating rounds of {args.calls} calls; ms per call")  # fmt: skip
    print(f"{'kernel':>10} {'call':>8} {'control':>8} {'plant':>8}")
    parts = {}
    for kernel in kernels:
        whole, once = (statistics.median(runs) for runs in times[kernel.label])
        plant = (whole - once) * kernel.substeps / (kernel.substeps - 1)
        parts[kernel.label] = (whole, whole - plant, plant)
        print(f"{kernel.label:>10}" + "".join(f" {1e3 * p:>8.3f}" for p in parts[kernel.label]))
    ratios = [c / p for c, p in zip(parts["candidate"], parts["package"], strict=True)]
    print(f"{'ratio':>10}" + "".join(f" {r:>8.2f}" for r in ratios))


if __name__ == "__main__":
    main()
