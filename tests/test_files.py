"""Output paths: every command that takes ``--out`` refuses an empty, too long or otherwise
invalid path with one line and exit status 2, before any flight and without writing anything
(``quadsim._util.files.check_writable_dir`` / ``check_writable_file``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import quadsim.analysis.tuning
import quadsim.io.scenario_file
import quadsim.report.reproduce
import quadsim.sweep.runner
from quadsim._util.files import check_writable_dir, check_writable_file
from quadsim.cli import main
from sweep_helpers import write_spec

SCENARIO = "[setpoints]\nz = 1.0\n\n[simulation]\nduration = 2.0\n"
SPEC = '[grid]\n"vehicle.mass" = [0.6, 0.7]\n'
#: Linux's NAME_MAX (and that of every common file system): a 300-byte name cannot exist.
LONG = "n" * 300


# --- The checks themselves --------------------------------------------------------------
@pytest.mark.parametrize(
    ("path", "reason"),
    [
        ("", "empty path"),
        ("   ", "empty path"),
        ("a\0b", "contains a NUL byte"),
        (LONG, "is 300 bytes long, longer than the file system allows (255 bytes)"),
        (f"ok/{LONG}/deeper", "is 300 bytes long"),
        ("/".join(["d" * 200] * 25), "the path is"),
    ],
    ids=["empty", "blank", "nul", "long-name", "long-name-inside", "long-path"],
)
def test_invalid_paths_are_refused_naming_the_option(tmp_path, monkeypatch, path, reason):
    monkeypatch.chdir(tmp_path)
    for check in (check_writable_dir, check_writable_file):
        with pytest.raises(ValueError, match=r"^--out") as refused:
            check(path, "--out")
        assert reason in str(refused.value)
        assert "\n" not in str(refused.value)
    assert list(tmp_path.iterdir()) == []


def test_a_file_in_the_way_and_a_directory_for_a_file_are_refused(tmp_path):
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(ValueError, match="is not a directory"):
        check_writable_dir(tmp_path / "a-file" / "sub", "--out")
    with pytest.raises(ValueError, match="is a directory; give a file name"):
        check_writable_file(tmp_path, "--out")
    with pytest.raises(ValueError, match="is a directory; give a file name"):
        check_writable_file(f"{tmp_path}/new/", "--out")


def test_valid_paths_pass_and_nothing_is_created(tmp_path):
    # 255 bytes is the longest name allowed: it passes.
    name = "m" * 255
    assert check_writable_dir(tmp_path / "a" / name, "--out") == tmp_path / "a" / name
    assert check_writable_file(tmp_path / "b" / "gains.json", "--out").name == "gains.json"
    assert list(tmp_path.iterdir()) == []


# --- Every command, before any flight ----------------------------------------------------
def _no_flight(*args, **kwargs):
    raise AssertionError("a flight ran although --out is invalid")


def _command(tmp_path: Path, command: str, out: str) -> list[str]:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO)
    if command == "reproduce":
        return ["reproduce", "--out", out]
    if command == "run":
        return ["run", str(scenario), "--out", out]
    if command == "tune":
        return ["tune", str(scenario), "--target", "settling_time<=3", "--out", out]
    return ["sweep", str(write_spec(tmp_path, SPEC)), "--out", out]


COMMANDS = ("reproduce", "run", "sweep", "tune")


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    ("out", "reason"),
    [("", "empty path"), (LONG, "300 bytes long"), (f"x/{LONG}", "300 bytes long"),
     ("bad\0name", "NUL byte")],
    ids=["empty", "long-name", "long-name-inside", "nul"],
)  # fmt: skip
def test_an_invalid_out_exits_2_with_one_line_before_any_flight(
    tmp_path, monkeypatch, capsys, command, out, reason
):
    # Any flight would fail the test: each command's flying function is replaced.
    monkeypatch.setattr(quadsim.report.reproduce, "reproduce", _no_flight)
    monkeypatch.setattr(quadsim.analysis.measure, "fly", _no_flight)
    monkeypatch.setattr(quadsim.analysis.tuning, "tune", _no_flight)
    monkeypatch.setattr(quadsim.sweep.runner, "run_chunk", _no_flight)
    argv = _command(tmp_path, command, out)
    monkeypatch.chdir(tmp_path)
    before = sorted(os.listdir(tmp_path))
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: --out"), captured.err
    assert reason in lines[0]
    assert captured.out == ""
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("command", ("reproduce", "run", "sweep"))
def test_an_empty_out_writes_nothing_in_the_current_folder(tmp_path, command):
    # As a user would run it: a child process whose current folder is tmp_path.
    argv = _command(tmp_path, command, "")
    before = sorted(os.listdir(tmp_path))
    ran = subprocess.run(
        [sys.executable, "-m", "quadsim", *argv],
        capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False,
    )  # fmt: skip
    assert ran.returncode == 2, ran.stderr
    assert ran.stderr.splitlines() == ["quadsim: error: --out '': empty path; give a folder or "
                                       "file name"]  # fmt: skip
    assert ran.stdout == ""
    assert sorted(os.listdir(tmp_path)) == before
