"""Many flights in one call: :func:`fly_batch`, and its inputs :class:`BatchInputs`.

:func:`fly_batch` flies a list of :class:`~quadsim.io.scenario_file.RunSpec` (or
of ``(preset, scenario, options)`` triples) through the compiled batched loop
of :mod:`quadsim.engine.batch_kernel`, which uses the same equation functions as a
single flight and gives the same numbers. Flights that share their model
structure (body, integrator, controller, step size, length, tables) fly
together; the others form groups of their own.

Metrics are accumulated while the flight runs, so no trajectory is kept; they
are measured against the commanded value, as :mod:`quadsim.engine.accumulators`
describes. Tracking flights (cascade, geometric) add ``position_error_rms`` and
``position_error_max`` (m) over their valid samples.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim.engine.accumulators import MEASURE_STEP, THRESHOLDS, metrics_of
from quadsim.engine.accumulators import METRIC_COLUMNS as STEP_METRIC_COLUMNS
from quadsim.engine.batch_kernel import (
    BLOCK,
    fly_each_euler,
    fly_each_quaternion,
    fly_vectorised_euler,
    fly_vectorised_quaternion,
)
from quadsim.engine.estimating import ESTIMATION_COLUMNS, N_SCORE, estimation_columns
from quadsim.engine.inputs import (
    PER_FLIGHT,
    BatchOutputs,
    RunSettings,
    inputs_of,
    stacked_fields,
)
from quadsim.engine.kernels import fly_euler, switch_tag
from quadsim.physics.params import Preset
from quadsim.sim.flight_arrays import FlightArrays, flight_arrays
from quadsim.sim.run_spec import RunSpec

#: Every flight's metrics: the step and tracking metrics the loop accumulates, then the
#: estimation metrics of a flight on an estimator (NaN for one on the truth).
METRIC_COLUMNS = (*STEP_METRIC_COLUMNS, *ESTIMATION_COLUMNS)


@dataclass(frozen=True)
class BatchResult:
    """Per-flight outcomes of :func:`fly_batch`, in the order of its runs.

    Attributes
    ----------
    status : numpy.ndarray
        (N,) str: how each flight ended, the :attr:`~quadsim._jit.status.Status.label`
        of its :class:`~quadsim._jit.status.Status` ("success", "nonfinite", ...).
    metrics : dict of str to numpy.ndarray
        :data:`METRIC_COLUMNS`, each (N,) float64.
    trajectories : numpy.ndarray or None
        (N, n_recorded, 12) Euler-angle states (layout.STATE_NAMES) every
        ``record_every`` samples from sample 0 when asked for, else None;
        NaN from the first invalid sample of a flight that stopped.
    touchdown_time, touchdown_speed : numpy.ndarray
        (N,) float64: time (s) and descent speed (m/s) of the touchdown that ended a
        "landed" or "crashed" flight, NaN for the others; as its single flight's
        ``SimulationResult.touchdown``, bit for bit.
    """

    status: np.ndarray
    metrics: dict
    trajectories: np.ndarray | None = None
    touchdown_time: np.ndarray | None = None
    touchdown_speed: np.ndarray | None = None

    def table(self) -> dict:
        """Columns ``status`` then :data:`METRIC_COLUMNS`, one row per flight."""
        return {"status": self.status, **self.metrics}


def flight_triple(run) -> tuple:
    """(preset, scenario, options) of a RunSpec or of such a triple."""
    if isinstance(run, tuple) and len(run) == 3 and isinstance(run[0], Preset):
        return run
    if all(hasattr(run, name) for name in ("preset", "scenario", "options")):
        return run.preset, run.scenario, run.options
    raise ValueError(f"runs: expected RunSpec or (Preset, StepScenario, ModelOptions), got {run!r}")


def run_arrays(run) -> tuple[FlightArrays, object]:
    """(FlightArrays, scenario) of a RunSpec or a ``(preset, scenario, options)`` triple: a
    loaded run's arrays, built and checked by the loader (:attr:`RunSpec.flight`), else
    :func:`~quadsim.sim.flight_arrays.flight_arrays` of the flight (which checks it)."""
    kept = run.flight if isinstance(run, RunSpec) else None
    if kept is not None:  # (first: the loop over a batch's runs is most of its packing)
        require_batchable(run.options)
        return kept, run.scenario
    chosen, scenario, options = flight_triple(run)
    require_batchable(options)
    return flight_arrays(chosen, scenario, options), scenario


#: The fields of :class:`BatchInputs` besides :data:`~quadsim.engine.inputs.PER_FLIGHT`
#: stacked, which come from their one declaration, :class:`~quadsim.engine.inputs.FlightInputs`.
_GROUP_FIELDS = (("first", FlightArrays), ("n", int), ("k0", int), ("steps", np.ndarray))
_BatchFields = dataclasses.make_dataclass(
    "_BatchFields", [*_GROUP_FIELDS, *((name, np.ndarray) for name in PER_FLIGHT)], frozen=True
)


class BatchInputs(_BatchFields):
    """One group's flights as the batched loops take them: one row per flight.

    Its fields are ``first`` (the first flight's :class:`FlightArrays`: the group's
    options and tables), ``n`` (samples per flight), ``k0`` (the step's sample),
    ``steps`` (N, 4) and each of :data:`~quadsim.engine.inputs.PER_FLIGHT`, stacked
    (``options`` differ only in their seeds). Built by :meth:`from_flights`; see
    :mod:`quadsim.engine.batch_kernel`.
    """

    @classmethod
    def from_flights(cls, flights: list[tuple[FlightArrays, object]]) -> BatchInputs:
        """Pack ``(flight_arrays, scenario)`` pairs that share a group (:attr:`FlightArrays.group`).

        The flights' records are stacked with one ``np.concatenate`` and their fields cut
        out of it, not array by array: packing costs a small part of the flights' loop.
        """
        first, scenario = flights[0]
        record = first.row.dtype
        if any(arrays.row.dtype is not record and arrays.row.dtype != record
               for arrays, _ in flights):  # fmt: skip
            raise ValueError("flights: give flights of one group (FlightArrays.group)")
        # Tracking and open-loop flights have no setpoint step; their amplitudes are 0.
        steps = np.array([scenario.amplitudes for _, scenario in flights], dtype=float)
        # The records joined as bytes: numpy's concatenation of structured arrays compares
        # their fields pair by pair, and a view of each as bytes checks its fields too,
        # each costing more than the rest of the packing.
        rows = np.frombuffer(b"".join([arrays.row.tobytes() for arrays, _ in flights]), record)
        return cls(
            first=first.for_loop(),
            n=scenario.n_samples,
            k0=scenario.step_index,
            steps=steps,
            **stacked_fields(rows.view(record)),
        )

    @classmethod
    def repeated(cls, arrays: FlightArrays, scenario, count: int) -> BatchInputs:
        """``count`` copies of one flight, as :meth:`from_flights` of ``count`` equal pairs.

        A sweep writes each flight's values into the rows (:mod:`quadsim.sweep.vary`).
        """
        step = np.array(scenario.amplitudes, dtype=float)
        return cls(
            first=arrays.for_loop(),
            n=scenario.n_samples,
            k0=scenario.step_index,
            steps=np.repeat(step[None], count, axis=0),
            **stacked_fields(np.repeat(arrays.row, count)),
        )

    def take(self, rows: np.ndarray) -> BatchInputs:
        """The flights ``rows`` (indices or a boolean mask), in that order."""
        return dataclasses.replace(
            self,
            **{name: np.ascontiguousarray(getattr(self, name)[rows])
               for name in (*PER_FLIGHT, "steps")},
        )  # fmt: skip

    @property
    def size(self) -> int:
        """Number of flights."""
        return self.x0.shape[0]

    @property
    def vectorised(self) -> bool:
        """True if the batch flies the seed's model, which the vectorised loop runs."""
        return flies_vectorised(self.first)

    def fly(self, record_every: int = 0, workers: int = 1, precision: str = "float64"):
        """Run the compiled loop; returns its filled :class:`~quadsim.engine.inputs.BatchOutputs`.

        ``workers`` is the parallelism of the loop that is not vectorised; ``precision`` a
        key of :data:`PRECISIONS` (float32: the seed's model only, :attr:`vectorised`).
        """
        first = self.first
        check_precision_model(precision, first)
        acc = np.empty((layout.N_ACCUMULATOR, self.size))
        status = np.empty(self.size, dtype=np.int64)
        n_valid = np.empty(self.size, dtype=np.int64)
        touchdown = np.empty((2, self.size))
        estimation = np.full((N_SCORE, self.size), np.nan)
        if record_every > 0:
            rows = (self.n + record_every - 1) // record_every
            record = np.full((rows, layout.N_STATE, self.size), math.nan)
        else:
            record = np.empty((1, layout.N_STATE, 1))
        euler = first.kernel is fly_euler
        # The same fields as one flight's, stacked: one row per flight.
        inputs = inputs_of(self, self.steps)
        settings = RunSettings(
            h=first.h, n=self.n, k0=self.k0, record_every=record_every, measure=MEASURE_STEP,
            thresholds=THRESHOLDS,
        )  # fmt: skip
        out = BatchOutputs(
            acc=acc, status=status, n_valid=n_valid, touchdown=touchdown, record=record,
            estimation=estimation,
        )  # fmt: skip
        if self.vectorised:
            kernel = fly_vectorised_euler if euler else fly_vectorised_quaternion
            integrator = switch_tag(first.options[layout.OPT_INTEGRATOR])
            kernel(integrator, BLOCK, inputs, settings, out, PRECISIONS[precision])
        else:
            kernel = fly_each_euler if euler else fly_each_quaternion
            workers = min(workers, self.size)
            kernel(first.variant, inputs, first.tables, first.law.address, settings, workers, out)
        return out


def require_batchable(options) -> None:
    """Raise ``ValueError`` for a flight the batched loops cannot fly (the DOP853 reference)."""
    if options.integrator == "reference":
        raise ValueError("integrator 'reference' (DOP853) is not available in batches")


def fly_batch(
    runs: Sequence,
    *,
    threads: int | None = None,
    record_every: int = 0,
    precision: str = "float64",
) -> BatchResult:
    """Fly many flights in the compiled batched loop.

    Parameters
    ----------
    runs : sequence
        :class:`~quadsim.io.scenario_file.RunSpec` objects or
        ``(Preset, StepScenario, ModelOptions)`` triples. The DOP853 reference
        integrator is not available here.
    threads : int, optional
        Cores to use (numba threads); default all numba has.
    record_every : int
        If > 0, also return the Euler-angle states every this many samples
        (memory: N x ceil(n / record_every) x 12 floats); 0 (default): none.
    precision : str
        A key of :data:`PRECISIONS`: the float type of the compiled loop's arithmetic.
        ``"float32"`` flies the seed's model only (its vectorised loop, about twice as
        fast; docs/sweeps.md, "Precision"); the results are float64 either way.

    Returns
    -------
    BatchResult
        Status and metrics of each flight (see the module docstring), in order.

    Raises
    ------
    ValueError
        For an empty ``runs``, a bad ``threads``, ``record_every`` or ``precision``,
        flights of different lengths when recording, float32 flights of a model beyond
        the seed's, or a flight the single path would refuse (same messages).
    """
    if len(runs) == 0:
        raise ValueError("runs: give at least one flight")
    check_settings(threads, record_every, precision)  # before any flight is built
    flights = [run_arrays(run) for run in runs]
    return fly_flights(flights, threads=threads, record_every=record_every, precision=precision)


#: The compiled loops' precisions: the float type of their tables and arithmetic
#: (:mod:`quadsim._jit.precision`; float32 loops are compiled variants of their own).
PRECISIONS = {"float64": np.float64, "float32": np.float32}


def check_precision(precision) -> None:
    """Refuse a ``precision`` that is not a key of :data:`PRECISIONS`, naming it."""
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")


def flies_vectorised(arrays: FlightArrays) -> bool:
    """True for a flight of the seed's model (no option beyond it, the seed's PD at every
    plant step), which the vectorised loop flies, in either precision."""
    return (
        len(arrays.general) == 0
        and arrays.options[layout.OPT_CONTROLLER] == layout.CONTROLLER_SEED_PD
        and arrays.options[layout.OPT_CONTROL_DECIMATION] == 1
    )


def precision_refused(precision: str, arrays: FlightArrays) -> str | None:
    """Why a flight of ``arrays`` cannot fly in ``precision`` (float32 beyond the seed's
    model, :func:`flies_vectorised`), or None if it can."""
    if precision == "float64" or flies_vectorised(arrays):
        return None
    return (f"{precision!r} flies the seed's model only (its vectorised loop); this model's "
            "flights fly one at a time, in float64: give precision 'float64'")  # fmt: skip


def check_precision_model(precision: str, arrays: FlightArrays) -> None:
    """Raise ``ValueError`` with :func:`precision_refused`'s reason, if there is one."""
    reason = precision_refused(precision, arrays)
    if reason is not None:
        raise ValueError(f"precision {reason}")


def check_settings(threads, record_every, precision="float64") -> None:
    """Refuse a bad ``threads``, ``record_every`` or ``precision`` of :func:`fly_batch`."""
    check_precision(precision)
    if not isinstance(record_every, int | np.integer) or record_every < 0:
        raise ValueError(f"record_every must be an integer >= 0, got {record_every!r}")
    available = numba.config.NUMBA_NUM_THREADS
    if threads is not None and (
        not isinstance(threads, int | np.integer) or not 1 <= threads <= available
    ):
        raise ValueError(f"threads must be an integer in [1, {available}], got {threads!r}")


def fly_flights(
    flights: Sequence,
    *,
    threads: int | None = None,
    record_every: int = 0,
    precision: str = "float64",
) -> BatchResult:
    """:func:`fly_batch` of flights whose arrays are built already.

    Parameters
    ----------
    flights : sequence
        ``(FlightArrays, StepScenario)`` pairs, at least one:
        :func:`quadsim.sim.flight_arrays.flight_arrays` of each flight (which checks
        it) and its scenario; none with the reference integrator.
    threads, record_every, precision
        As for :func:`fly_batch`.
    """
    if len(flights) == 0:
        raise ValueError("flights: give at least one flight")
    check_settings(threads, record_every, precision)
    groups: dict[bytes, list[int]] = {}
    for i, (arrays, _) in enumerate(flights):
        groups.setdefault(arrays.group, []).append(i)
    if record_every and len({scenario.n_samples for _, scenario in flights}) > 1:
        raise ValueError("record_every: flights of different lengths cannot be recorded together")

    n_runs = len(flights)
    status = np.empty(n_runs, dtype=object)
    metrics = {name: np.empty(n_runs) for name in METRIC_COLUMNS}
    touchdown = np.empty((2, n_runs))
    trajectories = None
    with numba_threads(threads) as used:
        for members in groups.values():
            inputs = BatchInputs.from_flights([flights[i] for i in members])
            codes, group, out = _fly_group(inputs, record_every, used, precision)
            for name in METRIC_COLUMNS:
                metrics[name][members] = group[name]
            status[members] = codes
            touchdown[:, members] = out.touchdown
            record = out.record
            if record_every:
                if trajectories is None:
                    trajectories = np.empty((n_runs, record.shape[0], layout.N_STATE))
                trajectories[members] = np.transpose(record, (2, 0, 1))
    return BatchResult(
        status.astype(str), metrics, trajectories, touchdown_time=touchdown[0],
        touchdown_speed=touchdown[1],
    )  # fmt: skip


def fly_inputs(inputs: BatchInputs, *, threads: int | None = None,
               precision: str = "float64") -> BatchResult:  # fmt: skip
    """:func:`fly_flights` of one group's flights already stacked (no trajectories).

    Parameters
    ----------
    inputs : BatchInputs
        Flights that share a group (:attr:`FlightArrays.group`), e.g. :meth:`BatchInputs.repeated`
        with each flight's values written into its row.
    threads, precision
        As for :func:`fly_batch`.
    """
    check_settings(threads, 0, precision)
    with numba_threads(threads) as used:
        codes, metrics, out = _fly_group(inputs, 0, used, precision)
    return BatchResult(
        np.asarray(codes, dtype=object).astype(str), metrics, touchdown_time=out.touchdown[0],
        touchdown_speed=out.touchdown[1],
    )  # fmt: skip


@contextlib.contextmanager
def numba_threads(threads: int | None):
    """Numba's thread count set to ``threads`` (default all it has) within the block."""
    used = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    previous = numba.get_num_threads()
    if previous == used:
        # Unchanged: no set (two sets took 15 us, a tenth of an environment's step at N = 1).
        yield used
        return
    numba.set_num_threads(used)
    try:
        yield used
    finally:
        numba.set_num_threads(previous)


def _fly_group(inputs: BatchInputs, record_every: int, workers: int, precision: str):
    """Fly one group: its status names, metric columns and :meth:`BatchInputs.fly`'s outputs."""
    out = inputs.fly(record_every, workers=workers, precision=precision)
    tracking = bool(inputs.first.options[layout.OPT_TRACKING])
    metrics = metrics_of(out.acc, out.n_valid, inputs.k0, inputs.steps, inputs.first.h, tracking)
    metrics.update(estimation_columns(out.estimation))
    return [Status.label_of(code) for code in out.status], metrics, out
