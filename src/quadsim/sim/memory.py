"""Memory: what a flight allocates, known before it is allocated."""

from __future__ import annotations

import contextlib
import math
import os
import re

from quadsim._jit import layout
from quadsim.engine.accumulators import (
    N_ACCUMULATOR_SINGLE,
)
from quadsim.engine.estimating import N_ESTIMATE_LOG
from quadsim.physics.sensors import N_SENSOR_LOG, log_every
from quadsim.sim.options import ModelOptions
from quadsim.sim.scenario import StepScenario

#: Environment variable that sets the memory budget: bytes, or a number with a suffix
#: K, M, G or T (powers of 1024, an optional trailing "B" or "iB").
MEMORY_BUDGET_VARIABLE = "QUADSIM_MEMORY_BUDGET"
#: Share of the available memory (MemAvailable) a flight may use by default.
MEMORY_BUDGET_SHARE = 0.5
#: The budget when the available memory cannot be read (bytes).
FALLBACK_MEMORY_BUDGET = 4 * 1024**3
#: The default budget is never below this (bytes): a flight this small is not refused
#: unless QUADSIM_MEMORY_BUDGET says so, and the available memory is not read for it.
MINIMUM_DEFAULT_BUDGET = 64 * 1024**2
_FLOAT = 8
_UNITS = {"": 1, "K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}


class FlightTooLargeError(ValueError):
    """A flight whose arrays would exceed the memory budget; raised before any is allocated.

    Attributes
    ----------
    needed : int
        Bytes the flight would allocate (:func:`flight_memory`).
    budget : int
        The memory budget (bytes, :func:`memory_budget`).
    samples : int
        Samples of the flight.
    fitting_record_every : int or None
        The smallest ``record_every`` whose flight fits, None if none does (the
        tables that do not shrink with decimation alone exceed the budget).
    """

    def __init__(self, message, needed, budget, samples, fitting_record_every):
        super().__init__(message)
        self.needed = needed
        self.budget = budget
        self.samples = samples
        self.fitting_record_every = fitting_record_every


def parse_memory_size(text: str) -> int:
    """Bytes of a size such as ``"8G"``, ``"512MiB"``, ``"1.5e9"`` (suffixes: powers of 1024).

    Raises
    ------
    ValueError
        For anything else, or a size that is not positive.
    """
    match = re.fullmatch(r"\s*([0-9.eE+]+)\s*([kKmMgGtT]?)(i?[bB])?\s*", str(text))
    value = math.nan
    if match:
        with contextlib.suppress(ValueError):
            value = float(match.group(1)) * _UNITS[match.group(2).upper()]
    if not (math.isfinite(value) and value >= 1):
        raise ValueError(
            f"{MEMORY_BUDGET_VARIABLE}: expected a size in bytes such as 8G, 512M or "
            f"2000000000, got {text!r}"
        )
    return int(value)


def available_memory() -> int | None:
    """Available memory (bytes): MemAvailable of /proc/meminfo, else free physical pages."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def memory_budget() -> int:
    """The most memory (bytes) one flight may allocate.

    ``QUADSIM_MEMORY_BUDGET`` if set (see :func:`parse_memory_size`); else
    :data:`MEMORY_BUDGET_SHARE` (half) of the memory available now (Linux:
    MemAvailable of /proc/meminfo; elsewhere the free physical pages), at least
    :data:`MINIMUM_DEFAULT_BUDGET` (64 MiB); else :data:`FALLBACK_MEMORY_BUDGET`
    (4 GiB).

    Raises
    ------
    ValueError
        For a ``QUADSIM_MEMORY_BUDGET`` that is not a size.
    """
    given = os.environ.get(MEMORY_BUDGET_VARIABLE)
    if given is not None and given.strip():
        return parse_memory_size(given)
    available = available_memory()
    if not available:
        return FALLBACK_MEMORY_BUDGET
    return max(MINIMUM_DEFAULT_BUDGET, int(available * MEMORY_BUDGET_SHARE))


def _within_minimum(needed: int) -> bool:
    """True for a flight the default budget always allows, with no budget set."""
    given = os.environ.get(MEMORY_BUDGET_VARIABLE)
    return needed <= MINIMUM_DEFAULT_BUDGET and (given is None or not given.strip())


#: Samples above which no decimation is suggested: 1e15 steps take years.
_ABSURD_SAMPLES = 10**15
#: The sample count of a flight whose count overflows a float (duration / dt infinite).
_UNCOUNTABLE = 2**1100


def _samples(scenario: StepScenario) -> int:
    """The scenario's sample count; :data:`_UNCOUNTABLE` if it overflows (dt near 0)."""
    try:
        return scenario.n_samples
    except (OverflowError, ValueError):
        return _UNCOUNTABLE


#: Floats per sample counted for what a trajectory's ``reference_table`` allocates while
#: it computes (freed before the flight): the minimum-snap trajectory, the largest of the
#: shipped ones, was measured (tracemalloc) at 41.
TRAJECTORY_WORKSPACE = 44


def _tracking_tables(n: int, options: ModelOptions, workspace: bool = True) -> int:
    """Bytes of the per-sample tables a trajectory needs whatever is logged: the sample
    times it is evaluated at (and the integer indices they are made from), the
    reference table (n, 10) and, with ``workspace``, :data:`TRAJECTORY_WORKSPACE`."""
    if options.trajectory is None:
        return 0
    return n * _FLOAT * (2 + layout.N_REFERENCE + (TRAJECTORY_WORKSPACE if workspace else 0))


def flight_memory(scenario: StepScenario, options: ModelOptions, record_every: int = 1) -> int:
    """Bytes of the arrays one flight of :func:`simulate` allocates, known before it flies.

    Counts every array whose size grows with the number of samples n, with
    r = ``record_every`` and m = ceil(n / r) logged samples:

    - the log, m x layout.N_LOG (36) float64;
    - the logged samples' indices, times and setpoints: m x (1 + 1 + 4) 8-byte
      numbers;
    - for a tracking controller, the reference table n x 10 and the n sample
      times it is evaluated at, with their n integer indices (these do not
      shrink with decimation: the loop reads every row), and
      :data:`TRAJECTORY_WORKSPACE` floats per sample for the working arrays of
      the trajectory's ``reference_table`` (an upper bound for the shipped
      trajectories, so for tracking flights the total is one too);
    - the accumulators of a decimated flight (under a kilobyte);
    - with onboard sensors, their log: ceil(n / e) x N_SENSOR_LOG float64, e the greatest
      common divisor of their decimations (:mod:`quadsim.physics.sensors`);
    - flying on an estimator, its log: one row of N_ESTIMATE_LOG float64 per IMU sample
      (:mod:`quadsim.engine.estimating`).

    Parameters
    ----------
    scenario : StepScenario
        What is flown (its duration and dt give n).
    options : ModelOptions
        The model; its trajectory, if any, adds the reference table.
    record_every : int
        Log every this many samples, >= 1.

    Returns
    -------
    int
        Bytes (arrays of a fixed size, independent of n, are not counted).
    """
    n = _samples(scenario)
    rows = (n + record_every - 1) // record_every
    logged = rows * _FLOAT * (layout.N_LOG + 2 + layout.N_SETPOINT)
    acc = N_ACCUMULATOR_SINGLE * _FLOAT if record_every > 1 else 0
    every = log_every(options.sensors.fitted, scenario.dt)
    sensed = (-(-n // every) if every else 0) * N_SENSOR_LOG * _FLOAT
    imu = options.sensors.imu
    estimated = 0
    if options.estimator.type != "truth" and imu is not None:
        imu_steps = max(1, round(1.0 / (imu.rate * scenario.dt)))
        estimated = -(-n // imu_steps) * N_ESTIMATE_LOG * _FLOAT
    return logged + acc + sensed + estimated + _tracking_tables(n, options)


def batch_flight_memory(scenario: StepScenario, options: ModelOptions) -> int:
    """Bytes one flight of a batch (:func:`quadsim.sim.batch.fly_flights`, not recording)
    allocates that grow with its samples: its trajectory's tables only (the batched
    loops keep no log; see :func:`flight_memory`)."""
    return _tracking_tables(_samples(scenario), options)


def format_size(size: int) -> str:
    """A size in bytes in MiB, GiB or TiB, three digits."""
    for unit, scale in (("TiB", 1024**4), ("GiB", 1024**3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size / 1024**2:.3g} MiB"


def fitting_record_every(scenario, options, budget: int) -> int | None:
    """The smallest ``record_every`` whose :func:`flight_memory` is within ``budget``;
    None if even logging sample 0 alone is above it."""
    n = _samples(scenario)
    per_row = _FLOAT * (layout.N_LOG + 2 + layout.N_SETPOINT)
    room = budget - _tracking_tables(n, options) - N_ACCUMULATOR_SINGLE * _FLOAT
    if room < per_row:
        return None
    every = max(1, -(-n // (room // per_row)))
    while flight_memory(scenario, options, every) > budget:
        every += 1
    return every


def check_flight_memory(
    scenario: StepScenario, options: ModelOptions, record_every: int = 1, *,
    budget: int | None = None, setting: str = "record_every={N}",
    measured: str = "result.accumulated measures every sample",
    alternative: str = "fly it with quadsim.sim.batch.fly_batch (metrics only)",
) -> None:  # fmt: skip
    """Refuse, before anything is allocated, a flight above the memory budget.

    Parameters
    ----------
    scenario, options, record_every
        As for :func:`flight_memory`.
    budget : int, optional
        Bytes; default :func:`memory_budget`.
    setting, measured, alternative : str
        How the caller names, in the message, decimated logging (``{N}``: the
        value that fits), where the metrics of every sample go, and another way.

    Raises
    ------
    FlightTooLargeError
        With one line: the samples (duration and dt), the bytes needed, the
        budget and a ``record_every`` that fits (or that none does).
    """
    needed = flight_memory(scenario, options, record_every)
    if budget is None and _within_minimum(needed):
        return  # (reading the available memory costs more than a small flight's set-up)
    budget = memory_budget() if budget is None else budget
    if needed <= budget:
        return
    n = _samples(scenario)
    fits = fitting_record_every(scenario, options, budget)
    what = "its log" if options.trajectory is None else "its log and trajectory tables"
    if n >= _UNCOUNTABLE:
        count = "more samples than can be counted"
    else:
        count = f"{n} samples" if n < _ABSURD_SAMPLES else f"{float(n):.3g} samples"
    if n >= _ABSURD_SAMPLES:
        hint = "it would fly for years: shorten it or raise dt"
    elif fits is not None:
        hint = (
            f"keep every Nth sample with {setting.format(N=fits)} or more ({measured}), "
            f"or {alternative}"
        )
    elif options.trajectory is None:
        hint = "the budget does not hold one logged sample"
    else:
        hint = (
            f"its trajectory tables alone need {format_size(_tracking_tables(n, options))}: "
            "shorten the flight or raise dt"
        )
    raise FlightTooLargeError(
        f"{scenario.duration:g} s at dt = {scenario.dt:g} s is {count}: the flight needs "
        f"{format_size(needed)} for {what}, above the memory budget of {format_size(budget)} "
        f"(set {MEMORY_BUDGET_VARIABLE}); {hint}",
        needed, budget, n, fits,
    )  # fmt: skip
