"""Sweeps and Monte Carlo: many variants of one scenario file, one table row per flight.

:func:`run_sweep` flies a :class:`~quadsim.sweep.spec.SweepSpec` chunk by
chunk. Chunk ``c`` is :func:`run_chunk`, a pure function of the spec and
``c``, so it can run in this process, in a local Dask cluster or on remote
Dask workers and give the same table bit for bit; each chunk's file is written
as soon as it arrives, so an interrupted sweep continues with ``resume=True``.
The files are described in :mod:`quadsim.sweep.store` and ``docs/sweeps.md``.
Where the chunks run is :mod:`quadsim.sweep.cluster`, the work counted before the
first flight :mod:`quadsim.sweep.plan`, the summary at the end :mod:`quadsim.sweep.summary`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim._util.files import atomic_open
from quadsim._util.status_line import StatusLine
from quadsim.io.scenario_file import ScenarioFileError, run_spec_from_dict
from quadsim.sim.batch import METRIC_COLUMNS, fly_flights, fly_inputs, require_batchable
from quadsim.sweep import require_sweep_extra
from quadsim.sweep.cluster import SCHEDULER_TIMEOUT, DaskCluster, InProcess, check_timeout
from quadsim.sweep.data import SWEEP_OUTPUT_ROOT, SweepSpec
from quadsim.sweep.draws import checked_flight, flight_overrides, flight_values
from quadsim.sweep.plan import PlannedWork, duration_text, plan_work
from quadsim.sweep.store import (
    INVALID_STATUS,
    PLOTS_DIR,
    SUMMARY_FILE,
    OutputPlan,
    chunk_path,
    column_kinds,
    concatenate,
    plan_output,
    read_table,
    start_output,
    table_path,
    write_table,
)
from quadsim.sweep.summary import summarise
from quadsim.sweep.vary import chunk_inputs, fallback_reason, first_flight

#: Seconds between rewrites of the progress line on a terminal.
TTY_INTERVAL = 0.2


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the chunk files written so far are whole.

    Attributes
    ----------
    done, total : int
        Chunks complete in the folder, and in the sweep.
    out : Path
        The folder; the same command with ``--resume`` continues it.
    """

    def __init__(self, done: int, total: int, out: Path):
        super().__init__(f"{done} of {total} chunks done")
        self.done, self.total, self.out = done, total, out


# --- One chunk ---------------------------------------------------------------------
def run_chunk(spec: SweepSpec, chunk: int, threads: int | None = None) -> dict:
    """Fly chunk ``chunk`` of ``spec``: its table, one row per flight.

    A pure function of its arguments, at module level so that Dask can send it
    to workers: the same chunk gives the same table on any worker.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    chunk : int
        Chunk number, from 0.
    threads : int, optional
        Threads of :func:`quadsim.sim.batch.fly_flights` (default: its own choice).

    Returns
    -------
    dict of str to numpy.ndarray
        ``flight`` (int64), each swept parameter by path, ``status`` (str)
        and :data:`quadsim.sim.batch.METRIC_COLUMNS` (float64, NaN where
        undefined). A flight whose combination of values the scenario
        loader refuses (a swept step time after a swept duration, say) is
        not flown: its status is ``"invalid"`` and its metrics NaN.
    """
    start, stop = spec.chunk_bounds(chunk)
    values = flight_values(spec, start, stop)
    n = stop - start
    status = np.full(n, INVALID_STATUS, dtype=object)
    metrics = {name: np.full(n, math.nan) for name in METRIC_COLUMNS}
    flown_table = None
    first = first_flight(spec)
    # Checked once at load: the values are written straight into the arrays.
    varied = None
    if fallback_reason(spec, first[0]) is None:
        varied = chunk_inputs(spec, start, stop, values, first)
    if varied is not None:
        inputs, valid = varied
        flown = np.flatnonzero(valid)
        if flown.size:
            inputs = inputs if flown.size == n else inputs.take(flown)
            flown_table = fly_inputs(inputs, threads=threads, precision=spec.precision).table()
    else:
        flights, flown = [], []
        for row in range(n):
            try:
                run, arrays = checked_flight(spec, flight_overrides(spec, values, row), start + row)
            except ScenarioFileError:
                continue
            require_batchable(run.options)
            # The arrays the loader's check built: what fly_batch would build again.
            flights.append((arrays, run.scenario))
            flown.append(row)
        if flights:
            flown_table = fly_flights(flights, threads=threads,
                                      precision=spec.precision).table()  # fmt: skip
    if flown_table is not None:
        status[flown] = flown_table["status"]
        for name in METRIC_COLUMNS:
            metrics[name][flown] = flown_table[name]
    return {
        "flight": np.arange(start, stop, dtype=np.int64),
        **values,
        "status": status.astype(str),
        **metrics,
    }


# --- Progress ------------------------------------------------------------------------
class Progress(StatusLine):
    """Flights done, flights and vehicle-steps per second and time left, on a stream.

    On a terminal one line is rewritten in place, at most every
    :data:`TTY_INTERVAL` s; otherwise a line is printed at most every
    ``interval`` seconds (0: after every chunk). The last chunk is always shown.

    Parameters
    ----------
    stream : file, optional
        Where to write; default standard error.
    interval : float
        Seconds between lines when the stream is not a terminal.
    tty : bool, optional
        Whether the stream is a terminal; default: asked of the stream.
    """

    def __init__(self, stream=None, interval: float = 5.0, tty: bool | None = None):
        super().__init__(stream, tty)
        self.interval = interval
        self.started = time.perf_counter()
        self.last = -math.inf
        self.flights = self.steps = 0

    def plan(self, name: str, work: PlannedWork, kept: int = 0) -> None:
        """Print the planned work as one whole line (:meth:`PlannedWork.describe`)."""
        self.stream.write(f"{work.describe(name, kept)}\n")
        self.stream.flush()

    def update(self, name: str, done: int, total: int, flights: int, steps: int) -> None:
        """Record a chunk of ``flights`` flights and ``steps`` steps; ``done`` of ``total``."""
        self.flights += flights
        self.steps += steps
        now = time.perf_counter()
        interval = TTY_INTERVAL if self.tty else self.interval
        if now - self.last < interval and done < total:
            return
        self.last = now
        elapsed = max(now - self.started, 1e-9)
        rate = self.flights / elapsed
        left = (total - done) / rate if rate > 0 else math.inf
        line = (
            f"{name}: {done}/{total} flights ({100 * done / total:.0f}%), "
            f"{rate:.4g} flights/s, {self.steps / elapsed:.3g} vehicle-steps/s, "
            f"{duration_text(left)} left"
        )
        self.show(line)


# --- The whole sweep ------------------------------------------------------------------
@dataclass(frozen=True)
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    spec : SweepSpec
    out : Path
        Its folder.
    table : Path
        ``flights.parquet`` (or ``.csv``).
    summary : dict
        The content of ``summary.json``.
    files : tuple of Path
        Every file written at the end (table, summary, plots).
    plots : tuple of Path
        The figures among them.
    chunks_run, chunks_skipped : int
        Chunks flown now, and complete from before (``resume``).
    elapsed : float
        Wall time (s).
    """

    spec: SweepSpec
    out: Path
    table: Path
    summary: dict
    files: tuple = ()
    chunks_run: int = 0
    chunks_skipped: int = 0
    elapsed: float = 0.0
    plots: tuple = ()


def run_sweep(
    spec: SweepSpec,
    out,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    fmt: str | None = None,
    progress: Progress | None = None,
    on_chunk: Callable[[int, int], None] | None = None,
    timeout: float = SCHEDULER_TIMEOUT,
) -> SweepResult:
    """Fly every flight of ``spec`` and write its folder ``out``.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`quadsim.sweep.spec.load_sweep`.
    out : path-like
        Output folder.
    workers : int, optional
        Fly on a local Dask cluster of this many single-threaded processes.
    scheduler : str, optional
        Fly on the Dask cluster whose scheduler is at this address
        (``tcp://host:8786``); its workers must import the same quadsim.
    resume : bool
        Keep the complete chunk files of an earlier run of this spec.
    fmt : {"parquet", "csv"}, optional
        Table format (default Parquet when pyarrow is importable).
    progress : Progress, optional
        Where to report the planned work (:func:`~quadsim.sweep.plan.plan_work`, one line before
        the first flight) and the progress (default: nowhere).
    on_chunk : callable, optional
        Called as ``on_chunk(chunk, chunks_done)`` after each chunk file is written.
    timeout : float
        Seconds within which the Dask scheduler at ``scheduler`` must answer
        (:func:`quadsim.sweep.cluster.check_scheduler`); default
        :data:`~quadsim.sweep.cluster.SCHEDULER_TIMEOUT`.

    Raises
    ------
    SweepSpecError
        Too much work (:data:`quadsim.sweep.plan.MAX_SWEEP_STEPS`), before anything is
        written or flown.
    SweepOutputError, SchedulerError
        Before anything is written or flown (all three are ``ValueError``).
    SweepInterrupted
        On Ctrl-C; only whole chunk files are left.
    ChunkError
        When a chunk's function raised on every try.
    """
    require_sweep_extra()
    if workers is not None and scheduler is not None:
        raise ValueError("give --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    check_timeout(timeout)
    started = time.perf_counter()
    work = plan_work(spec)
    plan = plan_output(spec, out, resume, fmt)
    todo = [c for c in range(spec.n_chunks) if c not in plan.done]
    done = set(plan.done)
    executor = InProcess() if workers is None and scheduler is None else DaskCluster(
        workers, scheduler, timeout
    )  # fmt: skip
    dt = _base_dt(spec)
    flights_done = sum(_chunk_size(spec, c) for c in done)
    output_started = False
    try:
        with executor:
            # After the cluster answered: a refused scheduler stays a one-line error.
            if progress is not None:
                progress.plan(spec.name, work, len(plan.done))
            start_output(spec, plan)
            output_started = True
            for chunk, table in executor.chunks(run_chunk, spec, todo):
                write_table(chunk_path(plan.out, chunk, plan.fmt), table, plan.fmt)
                done.add(chunk)
                flights_done += len(table["flight"])
                if progress is not None:
                    progress.update(
                        spec.name, flights_done, spec.n_flights, len(table["flight"]),
                        _steps(table, dt),
                    )  # fmt: skip
                if on_chunk is not None:
                    on_chunk(chunk, len(done))
    except KeyboardInterrupt:
        if output_started:
            # A chunk whose file was written just before Ctrl-C is done too: files are whole.
            done.update(c for c in todo if chunk_path(plan.out, c, plan.fmt).is_file())
        if progress is not None:
            progress.close()
        raise SweepInterrupted(len(done), spec.n_chunks, plan.out) from None
    if progress is not None:
        progress.close()
    return _finish(spec, plan, len(todo), time.perf_counter() - started)


def _chunk_size(spec: SweepSpec, chunk: int) -> int:
    start, stop = spec.chunk_bounds(chunk)
    return stop - start


def _base_dt(spec: SweepSpec) -> float:
    return run_spec_from_dict(spec.base, source=spec.scenario_source).scenario.dt


def _steps(table: dict, dt: float) -> int:
    """Vehicle-steps flown in ``table``: each flight's final time over its step size."""
    step = table.get("simulation.dt", dt)
    steps = np.round(np.nan_to_num(table["t_end"] / step))
    return int(steps.sum())


def _finish(spec: SweepSpec, plan: OutputPlan, chunks_run: int, elapsed: float) -> SweepResult:
    """The final table, ``summary.json`` and the plots, from the chunk files."""
    paths = [chunk_path(plan.out, c, plan.fmt) for c in range(spec.n_chunks)]
    final = concatenate(paths, table_path(plan.out, plan.fmt), plan.fmt)
    table = read_table(final, plan.fmt, column_kinds(spec))
    summary = summarise(spec, table)
    files = [final, plan.out / SUMMARY_FILE]
    plots = ()
    if spec.figures:
        from quadsim.sweep.figures import write_plots

        (plan.out / PLOTS_DIR).mkdir(exist_ok=True)
        plots = tuple(write_plots(spec, table, summary, plan.out / PLOTS_DIR))
        files.extend(plots)
    summary["files"] = [str(path.relative_to(plan.out)) for path in files]
    with atomic_open(plan.out / SUMMARY_FILE) as handle:
        json.dump(summary, handle, indent=2)
        handle.write("\n")
    return SweepResult(
        spec, plan.out, final, summary, tuple(files), chunks_run, spec.n_chunks - chunks_run,
        elapsed, plots,
    )  # fmt: skip


def format_summary(result: SweepResult) -> str:
    """What ``quadsim sweep`` prints at the end: flights, failures, share settled, files."""
    summary = result.summary
    lines = [
        f"{result.spec.name}: {summary['flights']} flights ({result.chunks_run} chunks flown, "
        f"{result.chunks_skipped} kept from before) in {result.elapsed:.2f} s",
        f"failed: {summary['failed']}"
        + (
            " ("
            + ", ".join(f"{n} {s}" for s, n in summary["status"].items() if s != "success")
            + ")"
            if summary["failed"]
            else ""
        ),
    ]
    for channel, entry in summary["channels"].items():
        median = entry["settling_time"].get("median")
        text = "n/a" if median is None else f"{median:.3f} s"
        lines.append(
            f"{channel:<9} settled {entry['settled']}/{entry['stepped']} "
            f"({100 * entry['share_settled']:.1f}%), median 2% settling time {text}"
        )
    lines.append(f"table: {result.table}")
    lines.append(f"summary: {result.out / SUMMARY_FILE}")
    if result.plots:
        lines.append(f"plots: {result.out / PLOTS_DIR}/ ({len(result.plots)} files)")
    return "\n".join(lines)


def default_out(spec: SweepSpec) -> Path:
    """``out/sweeps/<name>``."""
    return Path(SWEEP_OUTPUT_ROOT) / spec.name
