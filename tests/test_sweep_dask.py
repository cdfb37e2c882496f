"""Sweeps on Dask: a worker killed mid-sweep costs nothing, and the table is bit for bit the
one flown in this process; ``--workers 2`` gives it too."""

from __future__ import annotations

import math
import os
import signal
import socket

import pytest

from cli_helpers import run_cli
from quadsim.sweep.runner import run_sweep
from quadsim.sweep.spec import load_sweep
from quadsim.sweep.store import column_kinds, read_table
from sweep_helpers import BASE, assert_tables_equal, final_table, write_spec

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

#: 40 chunks of 8 flights of 3 s: enough for a worker to die with chunks in flight.
#: The port distributed's scheduler serves HTTP on unless told otherwise.
DASK_HTTP_PORT = 8787
LONG_SPEC = """chunk_size = 8
[grid]
"controller.gains.kp_z" = { start = 1.0, stop = 3.0, num = 10 }
"controller.gains.kd_z" = [1.5, 2.0, 2.5, 3.0]

[random]
samples = 8
seed = 42
"vehicle.mass" = { uniform = [-0.2, 0.2], relative = true }
"vehicle.Ix" = { normal = [0.0, 0.05], relative = true }
"""


@pytest.fixture(scope="module")
def long_sweep(tmp_path_factory):
    """The spec and its table flown in this process (the reference)."""
    folder = tmp_path_factory.mktemp("long")
    path = write_spec(folder, LONG_SPEC, base=BASE.replace("2.0", "3.0"))
    spec = load_sweep(path)
    return path, spec, final_table(run_sweep(spec, folder / "reference"))


def _kill_a_busy_worker(dask_scheduler) -> int | None:
    """Run on the scheduler: SIGKILL a worker that has a chunk assigned; its pid.

    The scheduler's event loop runs one thing at a time, so the worker chosen
    has a chunk outstanding when it is killed: that chunk must be flown again.
    """
    for worker in dask_scheduler.workers.values():
        if worker.processing:
            os.kill(worker.pid, signal.SIGKILL)
            return worker.pid
    return None


def test_a_killed_worker_is_replaced_and_the_table_is_unchanged(long_sweep, tmp_path):
    _, spec, reference = long_sweep
    assert spec.n_chunks == 40
    killed = []
    # No queuing on the scheduler: every chunk is assigned to a worker when submitted, so
    # while any chunk is outstanding some worker has one (never an empty busy list).
    with (
        dask.config.set({"distributed.scheduler.worker-saturation": math.inf}),
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):

        def kill_a_busy_worker(chunk, done):
            if not killed:
                killed.append((client.run_on_scheduler(_kill_a_busy_worker), done))

        result = run_sweep(
            spec, tmp_path / "out", scheduler=cluster.scheduler_address, on_chunk=kill_a_busy_worker
        )
        # The nanny started a new worker in place of the killed one.
        assert killed[0][0] not in client.run(os.getpid).values()
    # Killed after the first chunk, with 39 outstanding: a worker had one.
    assert killed[0][0] is not None and killed[0][1] == 1
    assert result.chunks_run == spec.n_chunks
    assert_tables_equal(final_table(result), reference)


def test_workers_flag_gives_the_in_process_table(long_sweep, tmp_path):
    path, spec, reference = long_sweep
    out = tmp_path / "out"
    # distributed's default HTTP port taken (already, or here), as by another sweep.
    try:
        held = socket.create_server(("", DASK_HTTP_PORT))
    except OSError:
        held = None
    try:
        ran = run_cli("sweep", str(path), "--out", str(out), "--workers", "2", child=True)
    finally:
        if held is not None:
            held.close()
    assert ran.returncode == 0, ran.stderr
    assert f"{spec.name}: {spec.n_flights} flights" in ran.stdout
    # Quiet: progress lines only, no logging or tracebacks from the cluster.
    assert all(line.startswith(f"{spec.name}: ") for line in ran.stderr.splitlines()), ran.stderr
    assert_tables_equal(
        read_table(out / "flights.parquet", "parquet", column_kinds(spec)), reference
    )
