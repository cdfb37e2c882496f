"""``quadsim sweep`` on the command line: bad input is one line on stderr, exit status 2 and
nothing written; Ctrl-C leaves only whole chunks and exits 130, and ``--resume`` then gives
the table of an uninterrupted run."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest

from cli_helpers import run_cli
from quadsim.cli import main
from quadsim.sweep import run_sweep
from quadsim.sweep_files import chunk_is_complete, column_kinds, read_table
from quadsim.sweep_spec import load_sweep
from sweep_helpers import BASE, RANDOM_SPEC, assert_tables_equal, final_table, write_spec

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
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
        (["--workers", "0"], "--workers must be at least 1, got 0"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: "),
    ],
    ids=["workers-and-scheduler", "zero-workers", "unreachable-scheduler"],
)
def test_bad_cluster_flags_are_one_line_exit_2_and_write_nothing(tmp_path, flags, reason):
    out = tmp_path / "out"
    started = time.perf_counter()
    ran = run_cli("sweep", str(write_spec(tmp_path, GOOD)), "--out", str(out), *flags)
    assert ran.returncode == 2, ran.stderr
    lines = ran.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), ran.stderr
    assert reason in lines[0]
    assert not out.exists()
    assert time.perf_counter() - started < 30  # a scheduler that does not answer fails fast


# --- Ctrl-C and --resume --------------------------------------------------------------
def test_sigint_leaves_whole_chunks_exits_130_and_resume_finishes_the_same_table(tmp_path):
    # 150 chunks of 4 flights: the signal lands long before the end.
    path = write_spec(
        tmp_path, "chunk_size = 4\n" + RANDOM_SPEC.replace("samples = 5", "samples = 300")
    )
    spec = load_sweep(path)
    reference = final_table(run_sweep(spec, tmp_path / "reference"))

    out = tmp_path / "out"
    chunks = out / "chunks"
    sweep = subprocess.Popen(
        [sys.executable, "-m", "quadsim", "sweep", str(path), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and sweep.poll() is None:
        if chunks.is_dir() and len(list(chunks.glob("chunk-*"))) >= 2:
            break
        time.sleep(0.01)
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
    assert len(files) == int(match[1]) < spec.n_chunks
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
