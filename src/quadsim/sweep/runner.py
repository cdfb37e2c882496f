"""Sweeps and Monte Carlo: many variants of one scenario file, one table row per flight.

:func:`run_sweep` flies a :class:`~quadsim.sweep.spec.SweepSpec` chunk by
chunk. Chunk ``c`` is :func:`run_chunk`, a pure function of the spec and
``c``, so it can run in this process, in a local Dask cluster or on remote
Dask workers and give the same table bit for bit; each chunk's file is written
as soon as it arrives, so an interrupted sweep continues with ``resume=True``.
The files are described in :mod:`quadsim.sweep.store` and ``docs/sweeps.md``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim._util.files import atomic_open
from quadsim._util.status_line import StatusLine
from quadsim.io.scenario_file import ScenarioFileError, run_spec_from_dict
from quadsim.sim.batch import METRIC_COLUMNS, fly_flights, fly_inputs, require_batchable
from quadsim.sweep import require_sweep_extra
from quadsim.sweep.spec import (
    SweepSpec,
    checked_flight,
    flight_overrides,
    flight_values,
    stepped_channels,
)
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
from quadsim.sweep.vary import chunk_inputs, fallback_reason, first_flight

#: Seconds to wait for a Dask scheduler to answer before giving up (``--scheduler-timeout``).
SCHEDULER_TIMEOUT = 10.0
#: Part of the scheduler timeout kept, when no Dask scheduler answered, to ask what did.
_DESCRIBE_SHARE = 0.25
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
            flown_table = fly_inputs(inputs, threads=threads).table()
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
            flown_table = fly_flights(flights, threads=threads).table()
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

    Entering starts the cluster, or checks that a Dask scheduler answers at
    ``address`` (:func:`check_scheduler`) and connects, all within ``timeout``
    s; leaving cancels what is still outstanding and closes both.
    """

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        timeout: float = SCHEDULER_TIMEOUT,
    ):
        if (workers is None) == (address is None):
            raise ValueError("give either workers or address")
        self.workers, self.address, self.timeout = workers, address, _check_timeout(timeout)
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
                    deadline = time.monotonic() + self.timeout
                    check_scheduler(self.address, self.timeout)
                    left = max(deadline - time.monotonic(), 0.5)
                    self.client = Client(self.address, timeout=left)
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
            if isinstance(error, SchedulerError):
                raise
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


# --- Is it a Dask scheduler? ---------------------------------------------------------
def _check_timeout(timeout) -> float:
    if not (isinstance(timeout, int | float) and math.isfinite(timeout) and timeout > 0):
        raise ValueError(f"--scheduler-timeout must be a positive number of s, got {timeout!r}")
    return float(timeout)


def check_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Check that a Dask scheduler answers at ``address`` within ``timeout`` s.

    Connects with Dask's own protocol and asks the peer who it is (the
    ``identity`` request every Dask server answers), so a port that accepts
    connections but speaks something else (a dashboard, any HTTP server) is
    told apart from a scheduler. When nothing Dask-like answers, what did is
    named: nothing listening, a peer that sent nothing, or the first line it
    sent back to a plain HTTP request. Runs on its own thread and event
    loop, so it works where an event loop is already running (Jupyter).

    Parameters
    ----------
    address : str
        ``tcp://host:port`` (Dask's other schemes are tried with Dask alone).
    timeout : float
        Seconds for the whole check (> 0).

    Raises
    ------
    SchedulerError
        ``--scheduler ADDRESS: <what went wrong>``, within ``timeout`` s.
    """
    import asyncio
    import threading

    timeout = _check_timeout(timeout)
    flag = f"--scheduler {address}"
    deadline = time.monotonic() + timeout
    outcome: dict = {}

    def run() -> None:
        try:
            outcome["reply"] = asyncio.run(_identity(address, timeout * (1 - _DESCRIBE_SHARE)))
        except BaseException as error:  # reported by the caller's thread
            outcome["error"] = error

    host_port = _tcp_host_port(address, flag)
    if host_port is not None:
        _check_listening(host_port, timeout, flag)
    worker = threading.Thread(target=run, name="quadsim-check-scheduler", daemon=True)
    worker.start()
    worker.join(max(deadline - time.monotonic(), 0.0) * (1 - _DESCRIBE_SHARE) + 0.1)
    reply, error = outcome.get("reply"), outcome.get("error")
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return
    if isinstance(reply, dict):
        raise SchedulerError(
            f"{flag}: a Dask {reply.get('type', 'server')} answered, not a scheduler "
            "(give the scheduler's address, by default port 8786)"
        )
    if isinstance(error, ValueError | TypeError) and host_port is None:
        raise SchedulerError(f"{flag}: bad address: {error}")
    left = max(deadline - time.monotonic(), 0.0)
    if host_port is None:
        what = f"{type(error).__name__}: {error}" if error is not None else "no answer"
        raise SchedulerError(f"{flag}: no Dask scheduler answered within {timeout:g} s ({what})")
    described = _describe_peer(host_port, left, timeout)
    if error is not None and not isinstance(error, TimeoutError):
        # Dask's own reason (a closed connection, a refused handshake) says more.
        described += f" (Dask: {type(error).__name__}: {' '.join(str(error).split())})"
    raise SchedulerError(f"{flag}: {described}")


async def _identity(address: str, timeout: float):
    """The peer's reply to Dask's ``identity`` request, within ``timeout`` s."""
    import asyncio

    from distributed.comm import connect

    async def ask():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    return await asyncio.wait_for(ask(), timeout)


def _tcp_host_port(address: str, flag: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``tcp://`` address (the default scheme); None for another scheme."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return None
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as error:
        raise SchedulerError(f"{flag}: bad address: {error}") from None
    if not host or not isinstance(port, int) or not 0 < port < 65536:
        raise SchedulerError(f"{flag}: bad address: give tcp://HOST:PORT, PORT in 1-65535")
    return host, port


def _check_listening(host_port: tuple[str, int], timeout: float, flag: str) -> None:
    """Refuse at once an address where nothing listens (Dask would retry until the timeout)."""
    import socket

    try:
        with socket.create_connection(host_port, timeout=timeout):
            pass
    except ConnectionRefusedError:
        raise SchedulerError(f"{flag}: connection refused: nothing listens there") from None
    except TimeoutError:
        raise SchedulerError(f"{flag}: no answer to a connection within {timeout:g} s") from None
    except OSError as error:  # an unknown host, no route, ...
        raise SchedulerError(f"{flag}: cannot connect: {error.strerror or error}") from None


def _describe_peer(host_port: tuple[str, int], left: float, timeout: float) -> str:
    """What a port that does not speak Dask's protocol answers to a plain HTTP request."""
    import socket

    prefix = f"no Dask scheduler answered within {timeout:g} s"
    try:
        with socket.create_connection(host_port, timeout=max(left, 0.1)) as peer:
            peer.sendall(b"GET / HTTP/1.0\r\nHost: " + host_port[0].encode() + b"\r\n\r\n")
            answer = peer.recv(200)
    except TimeoutError:
        return f"{prefix}: it accepts connections but sends nothing back"
    except OSError as error:
        return f"{prefix}: {error.strerror or error}"
    if not answer:
        return f"{prefix}: it accepts connections and closes them"
    first = answer.splitlines()[0].decode("ascii", "replace").strip()[:80]
    if first.startswith("HTTP/"):
        return (
            f"{prefix}: an HTTP server answered ({first!r}); a scheduler's dashboard? "
            "Dask schedulers listen on port 8786 by default"
        )
    return f"{prefix}: the port answered {first!r}, which is not Dask's protocol"


# --- Planned work --------------------------------------------------------------------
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
        steps = _count(self.vehicle_steps)
        bound = "" if self.exact else "at most "
        loop = "the vectorised loop" if self.vectorised else "the per-flight loop"
        left = self.estimate * (self.chunks - kept) / self.chunks
        before = f" ({kept} done before)" if kept else ""
        estimate = "under 1 s" if left < 1 else _duration(left)
        return (
            f"{name}: planned: {self.flights} flights in {self.chunks} chunks{before}, "
            f"{bound}{steps} vehicle-steps; estimated {estimate} in this process "
            f"(nominal rates of {loop}, docs/sweeps.md)"
        )


def _count(value: float) -> str:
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
    from quadsim.sweep.spec import draw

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
    from quadsim.sweep.spec import SweepSpecError, flight_values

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
            f"{_count(steps / n)} steps each on average"
            if swept
            else f"{_count(steps // n)} steps each: simulation.duration {base.duration:g} s / "
            f"simulation.dt {base.dt:g} s in {spec.scenario_source}"
        )
        raise SweepSpecError(
            spec.source,
            key,
            f"the sweep would fly {'' if exact else 'up to '}{_count(steps)} vehicle-steps "
            f"({n} flights, {each}), more than the limit of {_count(MAX_SWEEP_STEPS)}; "
            "shorten the flights, coarsen dt or split the sweep",
        )
    vectorised = bool(BatchInputs.from_flights([(arrays, run.scenario)]).vectorised)
    rate = NOMINAL_VECTORISED_RATE if vectorised else NOMINAL_PER_FLIGHT_RATE
    estimate = n * NOMINAL_BUILD_SECONDS + steps / rate
    return PlannedWork(n, spec.n_chunks, steps, exact, vectorised, estimate)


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
            f"{_duration(left)} left"
        )
        self.show(line)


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
        Where to report the planned work (:func:`plan_work`, one line before
        the first flight) and the progress (default: nowhere).
    on_chunk : callable, optional
        Called as ``on_chunk(chunk, chunks_done)`` after each chunk file is written.
    timeout : float
        Seconds within which the Dask scheduler at ``scheduler`` must answer
        (:func:`check_scheduler`); default :data:`SCHEDULER_TIMEOUT`.

    Raises
    ------
    SweepSpecError
        Too much work (:data:`MAX_SWEEP_STEPS`), before anything is written or flown.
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
    _check_timeout(timeout)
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
            for chunk, table in executor.chunks(spec, todo):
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


# --- Summary ----------------------------------------------------------------------------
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
    from quadsim.sweep.spec import SWEEP_OUTPUT_ROOT

    return Path(SWEEP_OUTPUT_ROOT) / spec.name
