"""Where a sweep's chunks run: in this process, on a local Dask cluster or at a scheduler.

An executor is a context manager whose ``chunks(run_chunk, spec, todo)`` yields
``(chunk, table)`` for every chunk of ``todo``; :func:`check_scheduler` tells a Dask
scheduler apart from whatever else answers at an address, before anything is flown.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
import uuid
from collections.abc import Callable, Iterable, Iterator

from quadsim.sweep.data import SweepSpec

#: Seconds to wait for a Dask scheduler to answer before giving up (``--scheduler-timeout``).
SCHEDULER_TIMEOUT = 10.0
#: Part of the scheduler timeout kept, when no Dask scheduler answered, to ask what did.
_DESCRIBE_SHARE = 0.25
#: Times the scheduler may lose a worker while it runs a chunk before failing the
#: chunk (dask's ``distributed.scheduler.allowed-failures``; its default is 3).
ALLOWED_FAILURES = 10
#: Times a chunk whose function raised is tried again on the cluster.
CHUNK_RETRIES = 2
#: ``run_chunk(spec, chunk, threads) -> table``: :func:`quadsim.sweep.runner.run_chunk`.
ChunkFunction = Callable[[SweepSpec, int, int | None], dict]


class SchedulerError(ValueError):
    """A Dask scheduler that cannot be reached or a cluster that cannot start."""


class ChunkError(RuntimeError):
    """A chunk whose function raised on every try (not a flight that failed: a bug)."""


class InProcess:
    """Chunks one after another in this process; fly_flights uses every core."""

    def __enter__(self) -> InProcess:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def chunks(
        self, run_chunk: ChunkFunction, spec: SweepSpec, todo: Iterable[int]
    ) -> Iterator[tuple[int, dict]]:
        """Yield ``(chunk, run_chunk(spec, chunk))`` for each chunk of ``todo``, in order."""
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
        self.workers, self.address, self.timeout = workers, address, check_timeout(timeout)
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
                        # No dashboard, and the scheduler's HTTP server (its health
                        # checks) on a free port: on distributed's default, 8787, a
                        # second sweep at the same time printed a warning of the port.
                        scheduler_kwargs={"dashboard_address": ":0"},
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

    def chunks(
        self, run_chunk: ChunkFunction, spec: SweepSpec, todo: Iterable[int]
    ) -> Iterator[tuple[int, dict]]:
        """Submit ``run_chunk`` of every chunk of ``todo``; yield ``(chunk, table)`` as each
        completes. Dask sends the function to the workers by its module and name."""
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


def check_timeout(timeout) -> float:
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

    timeout = check_timeout(timeout)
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
