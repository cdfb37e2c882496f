"""What a sweep is about to fly, before the first flight: flights, vehicle-steps, a time.

:func:`plan_work` counts the work of a :class:`~quadsim.sweep.spec.SweepSpec` (and
refuses more than :data:`MAX_SWEEP_STEPS`); ``quadsim sweep`` prints it as one line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.sweep.data import SweepSpec, SweepSpecError
from quadsim.sweep.draws import checked_flight, draw, flight_overrides, flight_values

#: Most vehicle-steps (flights times steps, summed) a sweep may plan; above, it is refused.
MAX_SWEEP_STEPS = 10**12
#: Nominal costs on the 2-core development machine, for the planned-work estimate
#: (docs/sweeps.md#cost): building a flight through the scenario loader (s; 0.3 ms in
#: benchmarks/bench_sweep.py), and vehicle-steps/s on both cores of the vectorised loop
#: (the seed's model; 1.4-2.7e8 there) and of the per-flight loop (every other model;
#: 1.5e6 for sweeps/monte_carlo_pd.toml, with turbulence; simpler models run faster).
NOMINAL_BUILD_SECONDS = 3e-4
NOMINAL_VECTORISED_RATE = 2e8
NOMINAL_PER_FLIGHT_RATE = 2e6
#: Flights up to which the planned vehicle-steps of a random duration or step are counted
#: exactly; above, the bound from the distribution's range is shown.
_EXACT_STEPS_LIMIT = 1 << 22
_STEP_KEYS = ("simulation.duration", "simulation.dt")


@dataclass(frozen=True)
class PlannedWork:
    """What a sweep is about to fly, known before the first flight.

    Attributes
    ----------
    flights, chunks : int
        In the whole sweep.
    vehicle_steps : int
        Steps summed over every flight (``floor(duration / dt)`` each);
        flights that stop early take fewer.
    exact : bool
        False when ``vehicle_steps`` is the bound over the range of a random
        duration or step size (too many flights to count them one by one).
    vectorised : bool
        Whether the flights run in the vectorised loop (the seed's model).
    estimate : float
        Estimated wall time in this process (s), from the nominal rates
        :data:`NOMINAL_BUILD_SECONDS`, :data:`NOMINAL_VECTORISED_RATE` and
        :data:`NOMINAL_PER_FLIGHT_RATE` of the 2-core development machine: a
        rough guide, not a measurement.
    """

    flights: int
    chunks: int
    vehicle_steps: int
    exact: bool
    vectorised: bool
    estimate: float

    def describe(self, name: str, kept: int = 0) -> str:
        """One line: ``<name>: planned: ... flights, ... chunks, ... vehicle-steps, ...``.

        ``kept`` chunks are complete from before (``resume``): the estimate is
        for the others.
        """
        steps = count_text(self.vehicle_steps)
        bound = "" if self.exact else "at most "
        loop = "the vectorised loop" if self.vectorised else "the per-flight loop"
        left = self.estimate * (self.chunks - kept) / self.chunks
        before = f" ({kept} done before)" if kept else ""
        estimate = "under 1 s" if left < 1 else duration_text(left)
        return (
            f"{name}: planned: {self.flights} flights in {self.chunks} chunks{before}, "
            f"{bound}{steps} vehicle-steps; estimated {estimate} in this process "
            f"(nominal rates of {loop}, docs/sweeps.md)"
        )


def count_text(value: float) -> str:
    """A count as people write it: ``4000``, ``2.5e12``."""
    if value < 1e6:
        return f"{value:.0f}"
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"


def _flight_steps(duration, dt):
    """Vehicle-steps of flights of ``duration`` at ``dt`` (as Scenario.n_samples - 1)."""
    return np.floor(np.asarray(duration, dtype=float) / np.asarray(dt, dtype=float) + 1e-9)


def _column_range(spec: SweepSpec, path: str, base: float) -> tuple[float, float]:
    """Lowest and highest value ``path`` can take in the sweep (the base value if not swept)."""
    for axis in spec.grid:
        if axis.path == path:
            return float(min(axis.values)), float(max(axis.values))
    for parameter in spec.random:
        if parameter.path == path:
            low, high = (float(b) for b in parameter.bounds)
            if parameter.distribution == "normal":
                # Box-Muller of a 53-bit uniform: |z| <= sqrt(-2 ln 2^-53).
                reach = high * math.sqrt(-2.0 * math.log(2.0**-53))
                low, high = low - reach, low + reach
            if parameter.relative:
                low, high = sorted((parameter.base * (1 + low), parameter.base * (1 + high)))
            return low, high
    return base, base


def _column(spec: SweepSpec, path: str, base: float, start: int, stop: int) -> np.ndarray:
    """The values ``path`` takes for flights ``start`` to ``stop - 1`` (see flight_values)."""
    for index, axis in enumerate(spec.grid):
        if axis.path == path:
            flights = np.arange(start, stop, dtype=np.int64) // spec.samples
            point = np.unravel_index(flights, spec.grid_shape)[index]
            return np.asarray(axis.values, dtype=float)[point]
    for parameter in spec.random:
        if parameter.path == path:
            return draw(parameter, spec.seed, start, stop).astype(float)
    return np.full(stop - start, base)


def plan_work(spec: SweepSpec) -> PlannedWork:
    """The flights, chunks, vehicle-steps and an estimated time of ``spec``; refuse too much.

    Raises
    ------
    SweepSpecError
        When the vehicle-steps exceed :data:`MAX_SWEEP_STEPS`, naming the
        swept duration or step size (or the base scenario's) and the size.
    """
    from quadsim.sim.batch import BatchInputs

    run, arrays = checked_flight(spec, flight_overrides(spec, flight_values(spec, 0, 1), 0), 0)
    base = run_spec_from_dict(spec.base, source=spec.scenario_source).scenario
    bases = {"simulation.duration": base.duration, "simulation.dt": base.dt}
    swept = [path for path in _STEP_KEYS if path in spec.parameters]
    n = spec.n_flights
    exact = True
    if not swept:
        steps = n * int(_flight_steps(base.duration, base.dt))
    elif all(p not in (q.path for q in spec.random) for p in swept) or n <= _EXACT_STEPS_LIMIT:
        steps = 0
        block = 1 << 16
        for start in range(0, n, block):
            stop = min(start + block, n)
            duration, dt = (_column(spec, p, bases[p], start, stop) for p in _STEP_KEYS)
            steps += int(_flight_steps(duration, dt).sum())
    else:
        exact = False
        longest = _column_range(spec, "simulation.duration", base.duration)[1]
        finest = _column_range(spec, "simulation.dt", base.dt)[0]
        steps = n * int(_flight_steps(longest, finest))
    if steps > MAX_SWEEP_STEPS:
        grid_paths = {axis.path for axis in spec.grid}
        key = (
            " and ".join(f'{"grid" if p in grid_paths else "random"}."{p}"' for p in swept)
            or "scenario"
        )
        each = (
            f"{count_text(steps / n)} steps each on average"
            if swept
            else f"{count_text(steps // n)} steps each: simulation.duration {base.duration:g} s / "
            f"simulation.dt {base.dt:g} s in {spec.scenario_source}"
        )
        raise SweepSpecError(
            spec.source,
            key,
            f"the sweep would fly {'' if exact else 'up to '}{count_text(steps)} vehicle-steps "
            f"({n} flights, {each}), more than the limit of {count_text(MAX_SWEEP_STEPS)}; "
            "shorten the flights, coarsen dt or split the sweep",
        )
    vectorised = bool(BatchInputs.from_flights([(arrays, run.scenario)]).vectorised)
    rate = NOMINAL_VECTORISED_RATE if vectorised else NOMINAL_PER_FLIGHT_RATE
    estimate = n * NOMINAL_BUILD_SECONDS + steps / rate
    return PlannedWork(n, spec.n_chunks, steps, exact, vectorised, estimate)


def duration_text(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
