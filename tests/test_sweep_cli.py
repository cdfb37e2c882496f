"""``quadsim sweep`` on the command line: bad input is one line on stderr, exit status 2 and
nothing written; Ctrl-C leaves only whole chunks and exits 130, and ``--resume`` then gives
the table of an uninterrupted run."""

from __future__ import annotations

import http.server
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import quadsim.sweep.runner
import quadsim.sweep.spec
from cli_helpers import run_cli
from quadsim.cli import main
from quadsim.sweep.cluster import ChunkError
from quadsim.sweep.runner import run_sweep
from quadsim.sweep.spec import load_sweep
from quadsim.sweep.store import chunk_is_complete, column_kinds, read_table
from sweep_helpers import BASE, RANDOM_SPEC, assert_tables_equal, final_table, write_spec

ROOT = Path(__file__).resolve().parents[1]

GOOD = '[grid]\n"vehicle.mass" = [0.6, 0.7]\n'
#: (id, spec body, base scenario, key in the message, reason in the message)
BAD_SPECS = [
    ("unknown-top-level-key", 'chunksize = 3\n' + GOOD, BASE, "chunksize",
     "unknown key in [root]; did you mean 'chunk_size'?"),
    ("missing-base-scenario", GOOD, None, "scenario", "base.toml: no such file"),
    ("unknown-path", '[grid]\n"vehicle.mas" = [0.5]\n', BASE, 'grid."vehicle.mas"',
     "unknown parameter path; did you mean 'vehicle.mass'?"),
    ("path-missing-its-table", '[grid]\n"controller.kp_z" = [0.5]\n', BASE,
     'grid."controller.kp_z"', "did you mean 'controller.gains.kp_z'?"),
    ("grid-and-random", GOOD + '[random]\nsamples = 2\n"vehicle.mass" = { uniform = [0.5, 1] }\n',
     BASE, 'random."vehicle.mass"', "both [grid] and [random]"),
    ("empty-grid", '[grid]\n"vehicle.mass" = []\n', BASE, 'grid."vehicle.mass"', "empty list"),
    ("num-zero", '[grid]\n"vehicle.mass" = { start = 0.5, stop = 1, num = 0 }\n', BASE,
     'grid."vehicle.mass"', "num must be an integer >= 1, got 0"),
    ("samples-zero", '[random]\nsamples = 0\n"vehicle.mass" = { uniform = [0.5, 1] }\n', BASE,
     "random.samples", "must be a positive integer, got 0"),
    ("chunk-size-negative", "chunk_size = -4\n" + GOOD, BASE, "chunk_size",
     "must be a positive integer, got -4"),
    ("seed-negative", '[random]\nsamples = 2\nseed = -1\n"vehicle.mass" = { uniform = [0.5, 1] }\n',
     BASE, "random.seed", "must be an integer in [0, 2^63), got -1"),
    ("unknown-distribution", '[random]\nsamples = 2\n"vehicle.mass" = { unifrom = [0.5, 1] }\n',
     BASE, 'random."vehicle.mass"', "unknown distribution 'unifrom'; did you mean 'uniform'?"),
    ("low-above-high", '[random]\nsamples = 2\n"vehicle.mass" = { uniform = [1.0, 0.5] }\n',
     BASE, 'random."vehicle.mass"', "low 1.0 > high 0.5"),
    ("relative-on-a-string",
     '[random]\nsamples = 2\n"simulation.integrator" = { uniform = [0, 0.1], relative = true }\n',
     BASE + 'integrator = "euler"\n', 'random."simulation.integrator"',
     'relative needs a numeric base value; simulation.integrator is "euler"'),
    ("negative-mass-in-grid", '[grid]\n"vehicle.mass" = [0.6, -0.1]\n', BASE,
     'grid."vehicle.mass"', "lowest value -0.1: {base}: vehicle.mass: must be positive"),
    ("negative-mass-drawn",
     '[random]\nsamples = 3000\n"vehicle.mass" = { normal = [0.0, 0.3], relative = true }\n',
     BASE, 'random."vehicle.mass"', "lowest value drawn -0.0"),
    ("setpoint-without-setpoints-table", '[grid]\n"setpoints.z" = [0.5, 1.0]\n',
     "[simulation]\nduration = 2.0\n", 'grid."setpoints.z"', "no [setpoints] table"),
    ("whole-vector", '[grid]\n"initial.position" = [0.5]\n', BASE, 'grid."initial.position"',
     "is a vector; sweep its elements, e.g. initial.position[0]"),
    ("nothing-to-sweep", "", BASE, "grid", "nothing to sweep"),
]  # fmt: skip


@pytest.mark.parametrize(("body", "base", "key", "reason"), [case[1:] for case in BAD_SPECS],
                         ids=[case[0] for case in BAD_SPECS])  # fmt: skip
def test_bad_spec_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, body, base, key, reason):
    spec = write_spec(tmp_path, body)
    if base is None:
        (tmp_path / "base.toml").unlink()
    else:
        (tmp_path / "base.toml").write_text(base)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"quadsim: error: {spec}: {key}: "), lines[0]
    assert reason.format(base=tmp_path / "base.toml") in lines[0]
    assert captured.out == ""
    assert not out.exists()


def test_a_folder_holding_another_sweep_is_refused_with_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(out)]) == 0
    other = write_spec(tmp_path, '[grid]\n"vehicle.mass" = [0.6, 0.8]\n', name="other")
    capsys.readouterr()
    before = sorted(p.name for p in (out / "chunks").iterdir())
    for flags in ([], ["--resume"]):
        assert main(["sweep", str(other), "--out", str(out), *flags]) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and "holds a sweep of a different spec" in err[0]
    assert sorted(p.name for p in (out / "chunks").iterdir()) == before


@pytest.mark.parametrize(
    ("flags", "reason"),
    [
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "not allowed with"),
        (["--workers", "0"], "--workers must be from 1 to"),
        (["--scheduler-timeout", "2"], "--scheduler-timeout needs --scheduler"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--scheduler-timeout", "0"],
         "--scheduler-timeout must be a positive number of s, got 0"),
        (["--scheduler", "tcp://127.0.0.1:8786", "--scheduler-timeout", "nan"],
         "--scheduler-timeout must be a positive number of s, got nan"),
    ],
    ids=["workers-and-scheduler", "zero-workers", "timeout-alone", "zero-timeout", "nan-timeout"],
)  # fmt: skip
def test_bad_cluster_flags_are_one_line_exit_2_and_write_nothing(tmp_path, capsys, flags, reason):
    out = tmp_path / "out"
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(out), *flags]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), captured.err
    assert reason in lines[0]
    assert captured.out == ""
    assert not out.exists()


# --- Is it a Dask scheduler? -------------------------------------------------------------
class _Quiet(http.server.BaseHTTPRequestHandler):
    def log_message(self, *args):  # keep the test's output clean
        pass


@pytest.fixture
def http_port():
    """A tiny HTTP server on 127.0.0.1 (like a scheduler's dashboard), stopped after the test."""
    server = http.server.HTTPServer(("127.0.0.1", 0), _Quiet)
    server.timeout = 1.0
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
    thread.daemon = True  # never outlives the test run, whatever happens
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()
    thread.join(timeout=10)


@pytest.fixture
def silent_port():
    """A port on 127.0.0.1 that accepts connections (the kernel's backlog) and never answers."""
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)
        yield listener.getsockname()[1]


@pytest.fixture
def closed_port():
    """A port on 127.0.0.1 held bound but not listening: connections are refused, and no
    other process can take it while the test runs."""
    with socket.socket() as bound:
        bound.bind(("127.0.0.1", 0))
        yield bound.getsockname()[1]


def _sweep_with_scheduler(tmp_path, address: str) -> subprocess.CompletedProcess:
    """``quadsim sweep --scheduler ADDRESS --scheduler-timeout 2`` in a child process.

    ``timeout`` of subprocess.run only guards against a hang (the child is killed and the
    test fails); it asserts nothing about speed.
    """
    spec = write_spec(tmp_path, GOOD)
    return subprocess.run(
        [sys.executable, "-m", "quadsim", "sweep", str(spec), "--out", str(tmp_path / "out"),
         "--scheduler", address, "--scheduler-timeout", "2"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("port", "address", "reason"),
    [
        ("http_port", "tcp://127.0.0.1:{port}",
         "no Dask scheduler answered within 2 s: an HTTP server answered (\"HTTP/1.0 501"),
        ("silent_port", "tcp://127.0.0.1:{port}",
         "no Dask scheduler answered within 2 s: it accepts connections but sends nothing back"),
        ("closed_port", "tcp://127.0.0.1:{port}", "connection refused: nothing listens there"),
        ("closed_port", "127.0.0.1:{port}", "connection refused: nothing listens there"),
        (None, "tcp://127.0.0.1:99999", "bad address: give tcp://HOST:PORT, PORT in 1-65535"),
        (None, "tcp://127.0.0.1:http", "bad address: "),
        (None, "nosuch://127.0.0.1:8786", "bad address: unknown address scheme 'nosuch'"),
    ],
    ids=["http-server", "silent", "refused", "refused-no-scheme", "port-range", "port-text",
         "scheme"],
)  # fmt: skip
def test_anything_but_a_dask_scheduler_is_one_line_exit_2(tmp_path, request, port, address,
                                                          reason):  # fmt: skip
    address = address.format(port=request.getfixturevalue(port) if port else None)
    ran = _sweep_with_scheduler(tmp_path, address)
    assert ran.returncode == 2, ran.stderr
    assert ran.stderr.splitlines() == [ran.stderr.strip()], ran.stderr  # one line
    assert ran.stderr.startswith(f"quadsim: error: --scheduler {address}: {reason}"), ran.stderr
    assert "Traceback" not in ran.stderr and ran.stdout == ""
    assert not (tmp_path / "out").exists()


def test_a_dask_worker_is_not_a_scheduler(tmp_path):
    distributed = pytest.importorskip("distributed")
    from quadsim.sweep.cluster import SchedulerError, check_scheduler

    # In this process (inproc:// addresses): nothing leaves the machine.
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        check_scheduler(cluster.scheduler_address, 5)  # a scheduler passes
        worker = next(iter(cluster.workers.values())).address
        with pytest.raises(SchedulerError, match="a Dask Worker answered, not a scheduler"):
            check_scheduler(worker, 5)


# --- The folder: only the sweep's own files -----------------------------------------------
def _snapshot(folder):
    """Every file under ``folder`` with its bytes and modification time."""
    return {
        path.relative_to(folder): (path.read_bytes(), path.stat().st_mtime_ns)
        for path in sorted(folder.rglob("*"))
        if path.is_file()
    }


def test_the_issues_case_a_users_file_in_chunks_is_left_byte_identical(tmp_path, capsys):
    out = tmp_path / "D"
    (out / "chunks").mkdir(parents=True)
    notes = out / "chunks" / "notes.txt"
    notes.write_bytes(b"data\n")
    before = _snapshot(out)
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        f"quadsim: error: --out {str(out)!r}: holds {str(notes)!r} and no manifest.json, so "
        "no sweep of quadsim's; a sweep writes only into a new or empty folder or its own "
        "earlier run's, and never removes what it did not write: choose another folder"
    ]
    assert captured.out == ""
    assert _snapshot(out) == before
    assert sorted(p.name for p in out.rglob("*")) == ["chunks", "notes.txt"]


def test_a_folder_of_its_own_run_plus_a_users_file_is_refused_and_left_alone(tmp_path, capsys):
    spec = write_spec(tmp_path, "chunk_size = 1\n" + GOOD)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    capsys.readouterr()
    for where in ("notes.txt", "chunks/notes.txt", "plots/notes.png", "chunks/chunk-000002.parquet",
                  "chunks/chunk-000000.csv", "chunks/sub/x", "flights.csv"):  # fmt: skip
        found = out / where
        found.parent.mkdir(exist_ok=True)
        found.write_bytes(b"the user's\n")
        before = _snapshot(out)
        assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 2, where
        err = capsys.readouterr().err.splitlines()
        named, kind = (found.parent, "folder") if found.parent.name == "sub" else (found, "file")
        assert len(err) == 1, err
        assert f"holds the {kind} {str(named)!r}, which this sweep did not write" in err[0]
        assert _snapshot(out) == before, where
        found.unlink()
        if found.parent.name == "sub":
            found.parent.rmdir()
    # What a killed run of this sweep leaves (a temporary file, a damaged chunk) is its own:
    # removed or flown again, and the rest kept.
    temporary = out / "chunks" / ".chunk-000001.parquet.ab12cd_9.tmp"
    temporary.write_bytes(b"half")
    (out / "chunks" / "chunk-000001.parquet").write_bytes(b"damaged")
    kept = (out / "chunks" / "chunk-000000.parquet").stat().st_mtime_ns
    assert main(["sweep", str(spec), "--out", str(out), "--resume"]) == 0
    assert "1 chunks flown, 1 kept from before" in capsys.readouterr().out
    assert not temporary.exists()
    assert (out / "chunks" / "chunk-000000.parquet").stat().st_mtime_ns == kept
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        "chunk-000000.parquet", "chunk-000001.parquet"
    ]  # fmt: skip


def test_a_non_empty_folder_without_a_manifest_is_refused(tmp_path, capsys):
    out = tmp_path / "results"
    out.mkdir()
    (out / "spec.toml").write_text("the user's own spec, named as the sweep's copy would be\n")
    before = _snapshot(out)
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f"holds {str(out / 'spec.toml')!r} and no manifest.json" in err[0]
    assert _snapshot(out) == before


# --- Planned work and its limit -----------------------------------------------------------
def test_the_planned_work_is_one_line_on_stderr_before_the_first_flight(tmp_path, capsys):
    spec = write_spec(tmp_path, "chunk_size = 3\n" + '[grid]\n"simulation.dt" = [0.001, 0.002]\n'
                      '"simulation.duration" = [1.0, 2.0, 4.0]\n')  # fmt: skip
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err.splitlines()
    # duration / dt summed by hand: (1 + 2 + 4) s / 1 ms + (1 + 2 + 4) s / 2 ms.
    assert err[0] == (
        "spec: planned: 6 flights in 2 chunks, 10500 vehicle-steps; estimated under 1 s in this "
        "process (nominal rates of the vectorised loop, docs/sweeps.md)"
    )
    assert all(line.startswith("spec: ") for line in err[1:]), err


@pytest.mark.parametrize(
    ("body", "key", "reason"),
    [
        # 1e6 flights at 10 s and 1e6 at 1000 s, 1 ms steps: 1.01e12 vehicle-steps.
        ('[grid]\n"simulation.duration" = [10.0, 1000.0]\n[random]\nsamples = 1000000\n'
         '"vehicle.mass" = { uniform = [0.6, 0.7] }\n', 'grid."simulation.duration"',
         "the sweep would fly 1.01e12 vehicle-steps (2000000 flights, 505000 steps each on "
         "average), more than the limit of 1e12"),
        # 3e7 flights of the base's 50 s / 1 ms = 5e4 steps each: 1.5e12 vehicle-steps.
        ('[random]\nsamples = 30000000\n"vehicle.mass" = { uniform = [0.6, 0.7] }\n', "scenario",
         "the sweep would fly 1.5e12 vehicle-steps (30000000 flights, 50000 steps each: "
         "simulation.duration 50 s / simulation.dt 0.001 s in "),
    ],
    ids=["grid-duration", "base-duration"],
)  # fmt: skip
def test_too_many_vehicle_steps_are_refused_before_any_flight(tmp_path, monkeypatch, capsys,
                                                              body, key, reason):  # fmt: skip
    monkeypatch.setattr(quadsim.sweep.runner, "run_chunk", _no_flight)
    spec = write_spec(tmp_path, body, base=BASE.replace("duration = 2.0", "duration = 50.0")
                      if key == "scenario" else BASE)  # fmt: skip
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"quadsim: error: {spec}: {key}: "), lines
    assert reason in lines[0]
    assert captured.out == "" and not out.exists()


def test_the_issues_case_a_duration_grid_reaching_1e9_s_never_starts(tmp_path, monkeypatch,
                                                                     capsys):  # fmt: skip
    # Refused for its vehicle-steps here, or for a flight's memory by the scenario checks.
    monkeypatch.setattr(quadsim.sweep.runner, "run_chunk", _no_flight)
    spec = write_spec(tmp_path, '[grid]\n"simulation.duration" = { start = 2, stop = 1e9, '
                      'num = 5 }\n')  # fmt: skip
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and "simulation.duration" in lines[0], lines
    assert captured.out == "" and not (tmp_path / "out").exists()


def _no_flight(*args, **kwargs):
    raise AssertionError("a flight ran although the sweep was refused")


# --- Exit paths of quadsim.cli.main -------------------------------------------------------
def test_a_chunk_that_cannot_be_computed_exits_1_with_one_line(tmp_path, monkeypatch, capsys):
    def broken(spec, chunk, threads=None):
        raise ChunkError(f"chunk {chunk} failed: RuntimeError: no quadsim on the worker")

    monkeypatch.setattr(quadsim.sweep.runner, "run_chunk", broken)
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[-1] == "quadsim: error: chunk 0 failed: RuntimeError: no quadsim on the worker"
    assert not (tmp_path / "out" / "flights.parquet").exists()


def test_an_os_error_while_writing_exits_2_with_one_line(tmp_path, monkeypatch, capsys):
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(quadsim.sweep.runner, "write_table", full_disk)
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines()[-1] == "quadsim: error: [Errno 28] No space left on device"
    assert "Traceback" not in captured.err and captured.out == ""


def test_ctrl_c_while_the_spec_is_read_exits_130(tmp_path, monkeypatch, capsys):
    def interrupted(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(quadsim.sweep.spec, "load_sweep", interrupted)
    assert main(["sweep", str(write_spec(tmp_path, GOOD)), "--out", str(tmp_path / "out")]) == 130
    assert capsys.readouterr().err.splitlines() == [
        "quadsim: interrupted; files already written are complete"
    ]


def test_ctrl_c_between_chunks_exits_130_naming_the_chunks_done(tmp_path, monkeypatch, capsys):
    # The interruption injected where a Ctrl-C lands: while the loop writes chunk 1's file.
    written = []
    original = quadsim.sweep.runner.write_table

    def interrupt_on_the_second(path, table, fmt):
        if written:
            raise KeyboardInterrupt
        written.append(original(path, table, fmt))
        return written[-1]

    monkeypatch.setattr(quadsim.sweep.runner, "write_table", interrupt_on_the_second)
    out = tmp_path / "out"
    spec = write_spec(tmp_path, "chunk_size = 1\n" + GOOD)
    assert main(["sweep", str(spec), "--out", str(out)]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"quadsim: interrupted: 1 of 2 chunks done in {out}; run the same command with --resume "
        "to continue"
    )
    assert sorted(p.name for p in (out / "chunks").iterdir()) == ["chunk-000000.parquet"]


def test_the_default_out_is_out_sweeps_name_under_the_current_folder(tmp_path, monkeypatch,
                                                                    capsys):  # fmt: skip
    spec = write_spec(tmp_path / "specs", GOOD, name="masses")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["sweep", str(spec)]) == 0
    printed = capsys.readouterr().out
    assert "table: out/sweeps/masses/flights.parquet" in printed
    assert (work / "out" / "sweeps" / "masses" / "flights.parquet").is_file()
    assert sorted(os.listdir(work)) == ["out"]
    assert sorted(os.listdir(work / "out" / "sweeps")) == ["masses"]


# --- Ctrl-C and --resume --------------------------------------------------------------
#: ``quadsim sweep`` whose loop, after writing its second chunk file, waits for the test's
#: SIGINT: the signal then lands mid-sweep, with exactly two chunks done, however fast or slow
#: the machine (no race between the signal and the sweep).
WAIT_AFTER_TWO_CHUNKS = """
import signal, sys, time
# Ctrl-C as in a terminal: a child inherits an ignored SIGINT from its parent (the full
# suite's worker may have one), and Python then installs no KeyboardInterrupt for it.
signal.signal(signal.SIGINT, signal.default_int_handler)
import quadsim.sweep.runner as sweep
from quadsim.cli import main
write_table, written = sweep.write_table, []
def write_then_wait(*args):
    written.append(write_table(*args))
    if len(written) == 2:
        time.sleep(600)  # interrupted by the test's SIGINT
    return written[-1]
sweep.write_table = write_then_wait
sys.exit(main(sys.argv[1:]))
"""


def test_sigint_leaves_whole_chunks_exits_130_and_resume_finishes_the_same_table(tmp_path):
    path = write_spec(
        tmp_path, "chunk_size = 4\n" + RANDOM_SPEC.replace("samples = 5", "samples = 300")
    )
    spec = load_sweep(path)
    reference = final_table(run_sweep(spec, tmp_path / "reference"))

    out = tmp_path / "out"
    chunks = out / "chunks"
    sweep = subprocess.Popen(
        [sys.executable, "-c", WAIT_AFTER_TWO_CHUNKS, "sweep", str(path), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    # Until the second chunk file exists (the child then waits); the deadline is a hang guard.
    deadline = time.monotonic() + 600
    while sweep.poll() is None and len(list(chunks.glob("chunk-*.parquet"))) < 2:
        assert time.monotonic() < deadline, "the sweep wrote no second chunk"
        time.sleep(0.05)
    assert sweep.poll() is None, sweep.communicate()
    sweep.send_signal(signal.SIGINT)
    stdout, stderr = sweep.communicate(timeout=60)
    assert sweep.returncode == 130, stderr
    last = stderr.splitlines()[-1]
    match = re.fullmatch(
        rf"quadsim: interrupted: (\d+) of {spec.n_chunks} chunks done in {re.escape(str(out))}; "
        r"run the same command with --resume to continue",
        last,
    )
    assert match, stderr
    assert "Traceback" not in stderr and stdout == ""
    files = sorted(os.listdir(chunks))
    assert int(match[1]) == 2 and files == ["chunk-000000.parquet", "chunk-000001.parquet"]
    assert all(re.fullmatch(r"chunk-\d{6}\.parquet", name) for name in files)  # no temp files
    done = [int(name[6:12]) for name in files]
    assert all(chunk_is_complete(spec, out, chunk, "parquet") for chunk in done)
    assert not (out / "flights.parquet").exists()

    resumed = run_cli("sweep", str(path), "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (
        f"{spec.n_chunks - len(done)} chunks flown, {len(done)} kept from before" in resumed.stdout
    )
    table = read_table(out / "flights.parquet", "parquet", column_kinds(spec))
    assert_tables_equal(table, reference)


@pytest.mark.parametrize("missing", ["dask", "pyarrow"])
def test_without_the_sweep_extra_a_sweep_says_what_to_install(tmp_path, missing):
    # A fresh interpreter in which the module cannot be imported (None in sys.modules
    # makes `import` raise ImportError), as when quadsim is installed without [sweep].
    out = tmp_path / "out"
    code = (
        f"import sys; sys.modules[{missing!r}] = None\n"
        "from quadsim.cli import main\n"
        f"raise SystemExit(main(['sweep', 'sweeps/mass_error.toml', '--out', {str(out)!r}]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("quadsim: error: sweeps need ")
    assert missing in lines[0] and "pip install 'quadsim[sweep]'" in lines[0]
    assert not out.exists()
