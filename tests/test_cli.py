"""The ``quadsim`` command as a user runs it: files written, bad input refused."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from quadsim._jit import cache as compile_cache
from quadsim._util.files import atomic_open

CHANNEL_FILES = ("altitude", "roll", "pitch", "yaw")
CSV_HEADER = (
    "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,U1,U2,U3,U4,w1,w2,w3,w4,z_des,phi_des,theta_des,psi_des"
)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("cli") / "reproduce"
    completed = run_cli("reproduce", "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    return out, completed


def test_reproduce_writes_every_file(reproduced):
    out, _ = reproduced
    for preset in ("script", "report"):
        folder = out / preset
        for name in CHANNEL_FILES:
            assert (folder / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert b"<svg" in (folder / f"{name}.svg").read_bytes()[:2000]
        assert (folder / "responses.png").read_bytes()[:4] == b"\x89PNG"
        lines = (folder / "trajectory.csv").read_text().splitlines()
        assert lines[0] == CSV_HEADER
        assert len(lines) == 1 + 10001
    # No temporary files are left behind by the atomic writes.
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_trajectory_csv_is_full_precision(reproduced):
    out, _ = reproduced
    data = np.loadtxt(out / "script" / "trajectory.csv", delimiter=",", skiprows=1)
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(10.0, abs=1e-12)
    # The step of every setpoint happens at sample 999 (t = 0.999 s).
    z_des = data[:, CSV_HEADER.split(",").index("z_des")]
    assert np.flatnonzero(z_des)[0] == 999
    # Hover thrust before the step is m g of Table 1.
    u1 = data[:, CSV_HEADER.split(",").index("U1")]
    assert u1[0] == pytest.approx(0.65 * 9.81, rel=1e-15)


def test_metrics_files(reproduced):
    out, _ = reproduced
    document = json.loads((out / "metrics.json").read_text())
    assert set(document) == {"script", "report"}
    keys = {
        "t98",
        "overshoot_pct",
        "rise_time",
        "settling_time",
        "peak",
        "peak_time",
        "steady_state",
    }
    for preset in document.values():
        assert set(preset) == set(CHANNEL_FILES)
        for channel in preset.values():
            assert set(channel) == keys
    assert document["script"]["altitude"]["t98"] == pytest.approx(2.510, abs=1e-9)
    assert document["report"]["altitude"]["t98"] == pytest.approx(2.989, abs=1e-9)
    rows = (out / "metrics.csv").read_text().splitlines()
    assert rows[0] == "preset,channel," + ",".join(
        ("t98", "overshoot_pct", "rise_time", "settling_time", "peak", "peak_time", "steady_state")
    )
    assert len(rows) == 1 + 8


def test_printed_table_has_the_published_digits(reproduced):
    _, completed = reproduced
    rows = {}
    for line in completed.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[0] in CHANNEL_FILES:
            metric = "t98" if parts[1] == "t98" else parts[1]
            rows[(parts[0], metric)] = parts
    # Columns: channel, metric words..., published, script, report.
    assert rows[("altitude", "t98")][-2] == "2.510"
    assert rows[("altitude", "overshoot")][-2] == "2.9683"
    assert rows[("roll", "t98")][-2] == "1.933"
    assert rows[("pitch", "t98")][-2] == "1.166"
    assert rows[("pitch", "overshoot")][-2] == "0.0248"
    assert rows[("yaw", "t98")][-2] == "2.576"
    assert rows[("roll", "overshoot")][-2] == "-1.3728e-05"
    assert rows[("yaw", "overshoot")][-2] == "-9.6514e-05"


def test_second_run_loads_compiled_code_from_cache(reproduced, tmp_path):
    # A private copy of the cache: under pytest-xdist other workers save to the shared one
    # while this runs, and numba rewrites a function's whole index when it saves, so an entry
    # can be lost there and recompiled. Here only this test writes: the first run fills in
    # whatever the copy lacks, the second must then load everything.
    private = tmp_path / "cache"
    shutil.copytree(
        compile_cache.LOCATION.path,
        private / compile_cache.LOCATION.key,
        ignore=shutil.ignore_patterns("*.tmp*", "*.lock"),
    )
    env = {"QUADSIM_CACHE_DIR": str(private), "NUMBA_DEBUG_CACHE": "1"}
    first = run_cli("reproduce", "--preset", "script", "--out", str(tmp_path / "a"), env=env)
    assert first.returncode == 0, first.stderr
    completed = run_cli("reproduce", "--preset", "script", "--out", str(tmp_path / "b"), env=env)
    assert completed.returncode == 0, completed.stderr
    log = completed.stdout + completed.stderr
    assert "data loaded" in log
    assert "data saved" not in log


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("reproduce", "--preset", "nope"), "--preset"),
        (("reproduce", "--frobnicate"), "--frobnicate"),
        (("launch",), "launch"),
        ((), "COMMAND"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, needle):
    completed = run_cli(*args, "--out", str(tmp_path / "out")) if args else run_cli()
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1, completed.stderr
    assert needle in lines[0]
    assert "Traceback" not in completed.stderr
    assert not (tmp_path / "out").exists()


def test_unwritable_out_is_refused_before_anything_is_written(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    completed = run_cli("reproduce", "--out", str(blocker / "sub"))
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and "not a directory" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]
    assert completed.stdout == ""


def test_atomic_open_keeps_the_old_file_when_writing_fails(tmp_path):
    target = tmp_path / "data.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_open(target) as handle:
        handle.write("half a new fi")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["data.csv"]


def test_atomic_open_writes_with_the_usual_permissions(tmp_path):
    target = tmp_path / "new.txt"
    with atomic_open(target) as handle:
        handle.write("x")
    mask = os.umask(0o022)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask
