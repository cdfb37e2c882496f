"""Sweeps and Monte Carlo: many variants of one scenario file, one table row per flight.

:func:`run_sweep` flies a :class:`~quadsim.sweep_spec.SweepSpec` chunk by
chunk. Chunk ``c`` is :func:`run_chunk`, a pure function of the spec and
``c``, so it can run in this process, in a local Dask cluster or on remote
Dask workers and give the same table bit for bit; each chunk's file is written
as soon as it arrives, so an interrupted sweep continues with ``resume=True``.
The files are described in :mod:`quadsim.sweep_files` and ``docs/sweeps.md``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .batch import METRIC_COLUMNS, fly_flights, require_batchable
from .files import atomic_open
from .scenario import CHANNELS
from .scenario_file import SETPOINT_CHANNELS, ScenarioFileError, run_spec_from_dict
from .sweep_files import (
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
from .sweep_spec import SweepSpec, checked_flight, flight_overrides, flight_values

#: Seconds to wait for a Dask scheduler to answer before giving up.
SCHEDULER_TIMEOUT = 5.0
#: Times the scheduler may lose a worker while it runs a chunk before failing the
#: chunk (dask's ``distributed.scheduler.allowed-failures``; its default is 3).
ALLOWED_FAILURES = 10
#: Times a chunk whose function raised is tried again on the cluster.
CHUNK_RETRIES = 2
#: Seconds between rewrites of the progress line on a terminal.
TTY_INTERVAL = 0.2
#: Quantiles of ``summary.json``, with their names.
QUANTILES = (("p05", 0.05), ("p25", 0.25), ("median", 0.5), ("p75", 0.75), ("p95", 0.95))


class SchedulerError(ValueError):
    """A Dask scheduler that cannot be reached or a cluster that cannot start."""


class ChunkError(RuntimeError):
    """A chunk whose function raised on every try (not a flight that failed: a bug)."""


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
        Threads of :func:`quadsim.batch.fly_flights` (default: its own choice).

    Returns
    -------
    dict of str to numpy.ndarray
        ``flight`` (int64), each swept parameter by path, ``status`` (str)
        and :data:`quadsim.batch.METRIC_COLUMNS` (float64, NaN where
        undefined). A flight whose combination of values the scenario
        loader refuses (a swept step time after a swept duration, say) is
        not flown: its status is ``"invalid"`` and its metrics NaN.
    """
    start, stop = spec.chunk_bounds(chunk)
    values = flight_values(spec, start, stop)
    flights, flown = [], []
    for row in range(stop - start):
        try:
            run, arrays = checked_flight(spec, flight_overrides(spec, values, row), start + row)
        except ScenarioFileError:
            continue
        require_batchable(run.options)
        # The arrays the loader's check built: what fly_batch would build again.
        flights.append((arrays, run.scenario))
        flown.append(row)
    n = stop - start
    status = np.full(n, INVALID_STATUS, dtype=object)
    metrics = {name: np.full(n, math.nan) for name in METRIC_COLUMNS}
    if flights:
        flown_table = fly_flights(flights, threads=threads).table()
        status[flown] = flown_table["status"]
        for name in METRIC_COLUMNS:
            metrics[name][flown] = flown_table[name]
    return {
        "flight": np.arange(start, stop, dtype=np.int64),
        **values,
        "status": status.astype(str),
        **metrics,
    }


# --- Where chunks run --------------------------------------------------------------
class InProcess:
    """Chunks one after another in this process; fly_flights uses every core."""

    def __enter__(self) -> InProcess:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def chunks(self, spec: SweepSpec, todo: Iterable[int]) -> Iterator[tuple[int, dict]]:
        """Yield ``(chunk, table)`` for each chunk of ``todo``, in order."""
        for chunk in todo:
            yield chunk, run_chunk(spec, chunk)


def ignore_interrupt() -> None:
    """Make the calling worker process ignore SIGINT (a setup callback of our local cluster).

    Ctrl-C in a terminal reaches the whole process group, workers included;
    this process alone handles it (cancelling the chunks, closing the cluster),
    so the workers neither print tracebacks nor die first. Workers the nanny
    restarts run the callback too.
    """
    import signal
    import threading

    # Signal handlers can only be set from the main thread, where workers run their loop.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class DaskCluster:
    """Chunks as Dask tasks: on a local cluster of ``workers`` processes, or at ``address``.

    Entering starts the cluster or connects (within :data:`SCHEDULER_TIMEOUT`
    s); leaving cancels what is still outstanding and closes both.
    """

    def __init__(self, workers: int | None = None, address: str | None = None):
        if (workers is None) == (address is None):
            raise ValueError("give either workers or address")
        self.workers, self.address = workers, address
        self.client = self.cluster = None
        self.futures: list = []

    def __enter__(self) -> DaskCluster:
        import dask
        from distributed import Client, LocalCluster

        flag = (
            f"--workers {self.workers}"
            if self.workers is not None
            else f"--scheduler {self.address}"
        )
        try:
            # The scheduler lives in this process for a local cluster, so its
            # tolerance of lost workers is set here; a remote one has its own config.
            with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
                if self.workers is None:
                    self.client = Client(self.address, timeout=SCHEDULER_TIMEOUT)
                else:
                    self.cluster = LocalCluster(
                        n_workers=self.workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.CRITICAL,
                    )
                    self.client = Client(self.cluster)
                    self.client.register_worker_callbacks(setup=ignore_interrupt)
        except BaseException as error:
            # Ctrl-C while the cluster starts must not leave worker processes behind.
            self.close()
            if isinstance(error, Exception):
                raise SchedulerError(f"{flag}: {error}") from None
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Cancel outstanding chunks; close the client and the cluster we started."""
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        with contextlib.suppress(Exception):
            if client is not None and self.futures:
                client.cancel([f for f in self.futures if not f.done()])
        with contextlib.suppress(Exception):
            if client is not None:
                client.close()
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close()

    def chunks(self, spec: SweepSpec, todo: Iterable[int]) -> Iterator[tuple[int, dict]]:
        """Submit every chunk of ``todo``; yield ``(chunk, table)`` as each completes."""
        from distributed import as_completed

        # Workers of a local cluster have one core each; remote ones, as many as
        # fly_flights finds (run them with --nthreads 1, docs/sweeps.md).
        threads = 1 if self.workers is not None else None
        token = uuid.uuid4().hex[:8]
        chunk_of = {}
        for chunk in todo:
            future = self.client.submit(
                run_chunk, spec, chunk, threads,
                key=f"quadsim-sweep-{spec.name}-{token}-chunk-{chunk:06d}",
                retries=CHUNK_RETRIES, pure=False,
            )  # fmt: skip
            chunk_of[future.key] = chunk
            self.futures.append(future)
        # Our client's loop, not the default client's: with another client in this
        # process, a lost and recomputed chunk would otherwise be awaited on two loops.
        for future in as_completed(self.futures, loop=self.client.loop):
            chunk = chunk_of[future.key]
            try:
                table = future.result()
            except Exception as error:
                raise ChunkError(f"chunk {chunk} failed: {type(error).__name__}: {error}") from None
            future.release()  # its table is on disk; the cluster can forget it
            yield chunk, table


# --- Progress ------------------------------------------------------------------------
class Progress:
    """Flights done, flights and vehicle-steps per second and time left, on ``stream``.

    On a terminal one line is rewritten in place, at most every
    :data:`TTY_INTERVAL` s; otherwise a line is printed at most every
    ``interval`` seconds (0: after every chunk). The last chunk is always shown.
    """

    def __init__(self, stream=None, interval: float = 5.0, tty: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty() if tty is None else tty
        self.interval = interval
        self.started = time.perf_counter()
        self.last = -math.inf
        self.flights = self.steps = 0
        self.shown = False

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
            f"{_duration(left)} left"
        )
        if self.tty:
            self.stream.write(f"\r{line}\033[K")
            self.shown = True
        else:
            self.stream.write(f"{line}\n")
        self.stream.flush()

    def close(self) -> None:
        """End the line being rewritten, if any."""
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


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
) -> SweepResult:
    """Fly every flight of ``spec`` and write its folder ``out``.

    Parameters
    ----------
    spec : SweepSpec
        From :func:`quadsim.sweep_spec.load_sweep`.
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
        Where to report progress (default: nowhere).
    on_chunk : callable, optional
        Called as ``on_chunk(chunk, chunks_done)`` after each chunk file is written.

    Raises
    ------
    SweepOutputError, SchedulerError
        Before anything is written or flown (both are ``ValueError``).
    SweepInterrupted
        On Ctrl-C; only whole chunk files are left.
    ChunkError
        When a chunk's function raised on every try.
    """
    if workers is not None and scheduler is not None:
        raise ValueError("give --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    started = time.perf_counter()
    plan = plan_output(spec, out, resume, fmt)
    todo = [c for c in range(spec.n_chunks) if c not in plan.done]
    done = set(plan.done)
    executor = InProcess() if workers is None and scheduler is None else DaskCluster(
        workers, scheduler
    )  # fmt: skip
    dt = _base_dt(spec)
    try:
        with executor:
            start_output(spec, plan)
            for chunk, table in executor.chunks(spec, todo):
                write_table(chunk_path(plan.out, chunk, plan.fmt), table, plan.fmt)
                done.add(chunk)
                if progress is not None:
                    flights_done = sum(_chunk_size(spec, c) for c in done)
                    progress.update(
                        spec.name, flights_done, spec.n_flights, len(table["flight"]),
                        _steps(table, dt),
                    )  # fmt: skip
                if on_chunk is not None:
                    on_chunk(chunk, len(done))
    except KeyboardInterrupt:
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
        from .sweep_plots import write_plots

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


# --- Summary ----------------------------------------------------------------------------
def stepped_channels(spec: SweepSpec, table: dict) -> dict[str, np.ndarray]:
    """For each channel the base scenario (or a swept setpoint) steps: which flights step it.

    A channel is stepped in a flight when its setpoint amplitude is not 0; the
    amplitudes are the base scenario's unless ``setpoints.<channel>`` is swept.
    Open-loop and tracking flights step none.
    """
    base = run_spec_from_dict(spec.base, source=spec.scenario_source)
    n = len(table["flight"])
    if not base.closed_loop:
        return {}
    stepped = {}
    for channel, key, amplitude in zip(
        CHANNELS, SETPOINT_CHANNELS, base.scenario.amplitudes, strict=True
    ):
        column = table.get(f"setpoints.{key}")
        mask = np.full(n, amplitude != 0.0) if column is None else np.asarray(column) != 0.0
        if mask.any():
            stepped[channel] = mask
    return stepped


def _quantiles(values: np.ndarray) -> dict:
    values = values[np.isfinite(values)]
    if not values.size:
        return {"count": 0}
    return {
        "count": int(values.size),
        "min": float(values.min()),
        **{name: float(np.quantile(values, q)) for name, q in QUANTILES},
        "max": float(values.max()),
        "mean": float(values.mean()),
    }


def summarise(spec: SweepSpec, table: dict) -> dict:
    """The content of ``summary.json`` (``docs/sweeps.md``).

    Counts by status; for each stepped channel the flights that step it, how
    many settled (a finite 2 % settling time) and the share, and quantiles of
    the settling time (s) and overshoot (%) over the flights that settled /
    were measured; quantiles of the tracking error (m) of tracking flights.
    """
    status = np.asarray(table["status"])
    names, counts = np.unique(status, return_counts=True)
    summary = {
        "name": spec.name,
        "description": spec.description,
        "flights": int(status.size),
        "succeeded": int((status == "success").sum()),
        "failed": int((status != "success").sum()),
        "status": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
        "parameters": list(spec.parameters),
        "channels": {},
    }
    for channel, mask in stepped_channels(spec, table).items():
        settling = np.asarray(table[f"{channel}_settling_time"])[mask]
        settled = int(np.isfinite(settling).sum())
        summary["channels"][channel] = {
            "stepped": int(mask.sum()),
            "settled": settled,
            "share_settled": settled / int(mask.sum()),
            "settling_time": _quantiles(settling),
            "overshoot": _quantiles(np.asarray(table[f"{channel}_overshoot"])[mask]),
        }
    tracking = {
        name: _quantiles(np.asarray(table[name]))
        for name in ("position_error_rms", "position_error_max")
        if name in table and np.isfinite(table[name]).any()
    }
    if tracking:
        summary["tracking"] = tracking
    return summary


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
    from .sweep_spec import SWEEP_OUTPUT_ROOT

    return Path(SWEEP_OUTPUT_ROOT) / spec.name
