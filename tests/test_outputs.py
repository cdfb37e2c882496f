"""One rule for every output: a command writes only paths that are absent or that a quadsim
command of its kind wrote; one writer per folder, replaced whole; SIGTERM and SIGHUP clean up
as Ctrl-C does; what a killed process left is removed; bounds and messages before any work.

Every file, FIFO and device here is made in a temporary folder, never the machine's own."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cli_helpers import run_cli, stderr_lines
from quadsim._util import outputs
from quadsim._util.files import TEMPORARY, stale_temporaries
from quadsim.cli import WORKERS_PER_CORE, main

#: A short flight that writes no figures: each run into a folder costs a fraction of a second.
TINY = """name = "tiny"
[output]
figures = false
[setpoints]
step_time = 0.1
[simulation]
duration = 0.2
"""


def _listing(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def _one_line_error(capsys, needle: str) -> str:
    completed = subprocess.CompletedProcess([], 2, "", capsys.readouterr().err)
    err = stderr_lines(completed)
    assert len(err) == 1 and err[0].startswith("quadsim: error: "), err
    assert needle in err[0], err
    return err[0]


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _dead_pid() -> int:
    """The PID of a process that has ended."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


# --- The rule, on files ----------------------------------------------------------------------
def _never(path: Path) -> bool:
    return False


def test_a_new_path_is_claimed_and_a_users_file_refused_unless_forced(tmp_path):
    assert outputs.claim_file(tmp_path / "new.json", _never, command="x") == tmp_path / "new.json"
    mine = tmp_path / "notes.json"
    mine.write_text("{}")
    with pytest.raises(outputs.OutputRefusedError, match=r"not a file quadsim x wrote.*--force"):
        outputs.claim_file(mine, _never, command="x")
    assert outputs.claim_file(mine, _never, command="x", force=True) == mine
    assert outputs.claim_file(mine, lambda p: p == mine, command="x") == mine


def test_a_fifo_a_device_a_folder_and_links_are_refused_even_forced(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    cases = [(fifo, "is a FIFO")]
    device = tmp_path / "full"
    try:  # the /dev/full of the issue, made here (root can; others skip this case)
        os.mknod(device, stat.S_IFCHR | 0o600, os.makedev(1, 7))
        cases.append((device, "is a character device"))
    except PermissionError:
        pass
    target = tmp_path / "target.json"
    target.write_text("{}")
    (tmp_path / "link.json").symlink_to(target)
    (tmp_path / "link-to-fifo").symlink_to(fifo)
    cases += [(tmp_path / "link.json", "symbolic link"), (tmp_path / "link-to-fifo", "symbolic")]
    before = {p.name: p.lstat() for p in tmp_path.iterdir()}
    for path, needle in cases:
        with pytest.raises(ValueError, match=needle):
            outputs.claim_file(path, lambda p: True, command="x", force=True)
    with pytest.raises(ValueError, match="is a directory"):
        outputs.claim_file(tmp_path, lambda p: True, command="x", force=True)
    after = {p.name: p.lstat() for p in tmp_path.iterdir()}
    assert {n: (s.st_mode, s.st_ino) for n, s in after.items()} == {
        n: (s.st_mode, s.st_ino) for n, s in before.items()
    }


@pytest.mark.parametrize("form", [[], ["--markdown"]])
def test_schema_out_replaces_only_its_own_file(tmp_path, capsys, form):
    notes = tmp_path / "notes.json"
    notes.write_text("my notes\n")
    assert main(["schema", *form, "--out", str(notes)]) == 2
    _one_line_error(capsys, "not a file quadsim schema wrote")
    assert notes.read_text() == "my notes\n"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert main(["schema", *form, "--out", str(fifo), "--force"]) == 2
    _one_line_error(capsys, "is a FIFO")
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    ours = tmp_path / "schema.out"
    assert main(["schema", *form, "--out", str(ours)]) == 0
    first = ours.read_text()
    assert main(["schema", *form, "--out", str(ours)]) == 0  # its own file: replaced
    assert ours.read_text() == first
    assert main(["schema", *form, "--out", str(notes), "--force"]) == 0
    assert notes.read_text() == first
    if not form:
        assert json.loads(first)["$comment"].startswith("written by quadsim schema")


def test_tune_out_refuses_a_users_file_before_any_flight(tmp_path, capsys):
    notes = tmp_path / "gains.json"
    notes.write_text('{"mine": true}')
    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "seed.toml"
    code = main(
        [
            "tune",
            str(scenario),
            "--target",
            "overshoot<=5",
            "--channel",
            "altitude",
            "--out",
            str(notes),
        ]
    )
    assert code == 2
    _one_line_error(capsys, "not a file quadsim tune wrote")
    assert notes.read_text() == '{"mine": true}'


# --- One writer per folder, replaced whole ---------------------------------------------------
def test_run_refuses_a_folder_holding_a_users_file_and_replaces_its_own(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    first = json.loads((out / "run.json").read_text())
    assert sorted(first["files"]) == sorted(p for p in os.listdir(out) if p != "run.json")
    (out / "old-report.html").write_text("<p>mine</p>")
    assert main(["run", str(tiny), "--out", str(out)]) == 2
    _one_line_error(capsys, "holds the file 'old-report.html', which quadsim run did not write")
    (out / "old-report.html").unlink()
    # A file quadsim wrote but the new run does not: gone with the old folder.
    (out / "altitude.png").write_text("an earlier run's")
    first["files"].append("altitude.png")
    (out / "run.json").write_text(json.dumps(first))
    capsys.readouterr()
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    assert not (out / "altitude.png").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@contextlib.contextmanager
def _another_writer_of(folder: Path):
    """A child process holding the write lock of ``folder`` for the block; yields its PID.
    Killed at the end, as a writer can be: its lock file stays, and the lock is free."""
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import time
            from quadsim._util.outputs import folder_lock
            with folder_lock({str(folder)!r}, command="run"):
                print("locked", flush=True)
                time.sleep(60)
        """)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert child.stdout.readline().strip() == "locked"
        yield child.pid
    finally:
        child.kill()
        child.wait()


def test_a_second_writer_is_refused_with_the_first_ones_pid(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    with _another_writer_of(out) as pid:
        assert main(["run", str(tiny), "--out", str(out)]) == 2
        _one_line_error(capsys, f"another quadsim command (PID {pid}) is writing")
        assert not out.exists()
    # Its process gone, the lock is free: a stale lock file is no obstacle.
    assert (tmp_path / ".run.quadsim-lock").exists()
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    assert not (tmp_path / ".run.quadsim-lock").exists()


def test_a_report_or_video_into_a_run_folder_waits_for_no_writer_of_it(tmp_path, tiny, capsys):
    """Written into the run folder they read, `report` and `animate` take its lock: a run
    replacing the folder meanwhile would leave them beside another flight's files."""
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    with _another_writer_of(out) as pid:
        capsys.readouterr()
        assert main(["report", str(out)]) == 2
        _one_line_error(capsys, f"(PID {pid}) is writing")
        assert main(["animate", str(out), "--out", str(out / "a.gif"), "--fps", "5"]) == 2
        _one_line_error(capsys, f"(PID {pid}) is writing")
        assert main(["report", str(out), "--out", str(tmp_path / "elsewhere.html")]) == 0
    assert not (out / "report.html").exists() and not (out / "a.gif").exists()


def test_concurrent_runs_into_one_folder_leave_one_whole_flight(tmp_path):
    """Two flights with different durations: whichever wins, run.json, trajectory.csv and
    metrics.json describe the same one."""
    out = tmp_path / "shared"
    files = []
    for name, duration in (("short", 0.2), ("long", 0.5)):
        path = tmp_path / f"{name}.toml"
        path.write_text(TINY.replace('"tiny"', f'"{name}"').replace("0.2", str(duration)))
        files.append(path)
    children = [
        subprocess.Popen(
            [sys.executable, "-m", "quadsim", "run", str(p), "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for p in files
    ]
    codes = [child.wait(timeout=300) for child in children]
    errors = [child.stderr.read() for child in children]
    assert 0 in codes, errors
    for code, err in zip(codes, errors, strict=True):
        assert code == 0 or "is writing this folder" in err, err
    document = json.loads((out / "run.json").read_text())
    rows = (out / "trajectory.csv").read_text().splitlines()
    final = float(rows[-1].split(",")[0])
    assert final == pytest.approx(document["final_time"])
    assert document["name"] in ("short", "long")


# --- Signals and what a killed process left --------------------------------------------------
_SLOW_WRITER = """
import sys, time
from pathlib import Path
import quadsim.report.run_outputs as run_outputs
from quadsim.cli import main
real = run_outputs.write_run
def slow(outcome, out_dir, source=None):
    written = real(outcome, out_dir, source)
    Path({ready!r}).write_text("written")
    time.sleep(60)
    return written
run_outputs.write_run = slow
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_leave_nothing_half_written(tmp_path, tiny, signum):
    out = tmp_path / "run"
    ready = tmp_path / "ready"
    child = subprocess.Popen(
        [sys.executable, "-c", _SLOW_WRITER.format(ready=str(ready)), "run", str(tiny),
         "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 240
    while not ready.exists():
        assert child.poll() is None and time.monotonic() < deadline, child.communicate()
        time.sleep(0.02)
    assert any(TEMPORARY.fullmatch(p.name) for p in tmp_path.iterdir())  # the folder being written
    child.send_signal(signum)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 128 + signum, err
    name = signal.Signals(signum).name
    lines = stderr_lines(subprocess.CompletedProcess([], 0, "", err))
    assert lines == [f"quadsim: interrupted by {name}; files already written are complete"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ready", "tiny.toml"]


def test_what_a_killed_process_left_is_removed_by_the_next_write_and_by_clean(tmp_path, tiny):
    # The live writer another process (this one's parent), not this one, which the command
    # (run in this process) would know for its own without asking the system.
    dead, alive = _dead_pid(), os.getppid()
    stale_file = tmp_path / f".run.quadsim-{dead}-abcd1234.tmpdir"
    stale_file.mkdir()
    (stale_file / "trajectory.csv").write_text("half")
    live = tmp_path / f".run.quadsim-{alive}-abcd1234.tmpdir"
    live.mkdir()
    assert stale_temporaries(tmp_path) == [stale_file]
    completed = run_cli("run", str(tiny), "--out", str(tmp_path / "run"))
    assert completed.returncode == 0, completed.stderr
    assert not stale_file.exists() and live.exists()  # a live writer's is left alone
    # quadsim clean, below a folder: only dead writers' temporaries, nothing of the user's.
    nested = tmp_path / "run" / f".trajectory.csv.quadsim-{dead}-zz99zz99.tmp"
    nested.write_text("half")
    mine = tmp_path / ".notes.quadsim-draft.tmp"
    mine.write_text("my notes")
    completed = run_cli("clean", str(tmp_path))
    assert completed.returncode == 0, completed.stderr
    assert "removed 1 temporary" in completed.stdout
    assert not nested.exists() and mine.exists() and live.exists()


def test_a_single_file_output_removes_the_stale_temporary_beside_it(tmp_path):
    stale = tmp_path / f".notes.json.quadsim-{_dead_pid()}-abcdefgh.tmp"
    stale.write_text("half")
    other = tmp_path / f".other.json.quadsim-{_dead_pid()}-abcdefgh.tmp"
    other.write_text("half")
    assert main(["schema", "--out", str(tmp_path / "notes.json")]) == 0
    assert not stale.exists() and other.exists()  # only the file written's own


# --- Bounds and messages ---------------------------------------------------------------------
def test_workers_are_bounded_before_anything_starts(tmp_path, capsys):
    most = WORKERS_PER_CORE * (os.cpu_count() or 1)
    for workers in ("0", str(most + 1), "100000"):
        assert main(["sweep", "nothing.toml", "--workers", workers]) == 2
        _one_line_error(capsys, f"--workers must be from 1 to {most}")


def test_a_full_disk_names_the_path_and_leaves_nothing(tmp_path, tiny, capsys, monkeypatch):
    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    out = tmp_path / "new" / "run"
    assert main(["run", str(tiny), "--out", str(out)]) == 2
    line = _one_line_error(capsys, "[Errno 28] No space left on device")
    assert str(tmp_path / "new") in line
    assert _listing(tmp_path) == ["tiny.toml"]


def test_a_closed_stdout_ends_quietly_with_status_1(tmp_path):
    child = subprocess.Popen(
        [sys.executable, "-m", "quadsim", "schema"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    child.stdout.close()  # as `| head -1` does once it has its line
    err = child.stderr.read().decode()
    assert child.wait(timeout=120) == 1
    assert stderr_lines(subprocess.CompletedProcess([], 1, "", err)) == []


def test_report_refuses_an_extension_it_does_not_write(tmp_path, tiny, capsys):
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["report", str(out), "--out", str(tmp_path / "x.pdf")]) == 2
    _one_line_error(capsys, "must end in .html or .htm")
    assert not (tmp_path / "x.pdf").exists()


# --- animate: its own videos, and the memory a GIF holds -------------------------------------
@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_animate_replaces_only_a_video_it_wrote(tmp_path, tiny, capsys, suffix):
    from quadsim.report.animation import is_animation_file

    if suffix == ".mp4":
        pytest.importorskip("imageio_ffmpeg")
    run = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(run)]) == 0
    video = tmp_path / f"flight{suffix}"
    args = ["animate", str(run), "--fps", "10"]
    assert main([*args, "--out", str(video)]) == 0
    assert is_animation_file(video)
    assert main([*args, "--out", str(video)]) == 0  # its own: replaced
    mine = tmp_path / f"holiday{suffix}"
    mine.write_bytes(video.read_bytes().replace(b"quadsim animate", b"someone elses!!"))
    assert not is_animation_file(mine)
    capsys.readouterr()
    assert main([*args, "--out", str(mine)]) == 2
    _one_line_error(capsys, "not a file quadsim animate wrote")
    assert b"someone elses!!" in mine.read_bytes()
    assert main([*args, "--out", str(mine), "--force"]) == 0
    assert is_animation_file(mine)


def test_a_gif_that_would_not_fit_in_memory_is_refused_before_the_first_frame(
    tmp_path, tiny, capsys, monkeypatch
):
    from quadsim.report.scene import FIGURE_DPI, FIGURE_SIZE_IN

    run = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(run)]) == 0
    # 0.2 s at 50 frames/s and speed 0.1: 101 frames of 720 x 540 one-byte pixels.
    pixels = round(FIGURE_SIZE_IN[0] * FIGURE_DPI) * round(FIGURE_SIZE_IN[1] * FIGURE_DPI)
    assert pixels == 720 * 540
    args = ["animate", str(run), "--fps", "50", "--speed", "0.1", "--out"]
    monkeypatch.setenv("QUADSIM_MEMORY_BUDGET", str(101 * pixels - 1))
    capsys.readouterr()
    assert main([*args, str(tmp_path / "big.gif")]) == 2
    _one_line_error(capsys, "101 frames of GIF would hold")
    assert not (tmp_path / "big.gif").exists()
    monkeypatch.setenv("QUADSIM_MEMORY_BUDGET", str(101 * pixels))
    assert main([*args, str(tmp_path / "big.gif")]) == 0


def test_sigterm_stops_animate_and_leaves_no_video(tmp_path, tiny):
    """The issue's case: SIGTERM to `quadsim animate` left `.x.gif.*.tmp.gif` behind."""
    run = tmp_path / "run"
    assert run_cli("run", str(tiny), "--out", str(run)).returncode == 0
    target = tmp_path / "x.gif"
    child = subprocess.Popen(
        [sys.executable, "-m", "quadsim", "animate", str(run), "--out", str(target),
         "--fps", "50", "--speed", "0.01"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 240
    while not list(tmp_path.glob(".x.gif.quadsim-*.tmp.gif")):
        assert child.poll() is None and time.monotonic() < deadline, child.communicate()
        time.sleep(0.02)
    time.sleep(0.5)  # some frames into the video
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 143, err
    assert err.splitlines()[-1].startswith("quadsim: interrupted by SIGTERM"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "tiny.toml"]


def test_the_longest_names_leave_room_for_the_lock_and_temporary_names(tmp_path, tiny):
    """A 255-byte name is allowed; its lock and temporary files carry a shortened tag of it."""
    out = tmp_path / ("r" * 255)
    assert main(["run", str(tiny), "--out", str(out)]) == 0
    assert (out / "run.json").is_file()
    target = tmp_path / ("s" * 250 + ".json")
    assert main(["schema", "--out", str(target)]) == 0
    assert main(["schema", "--out", str(target)]) == 0  # its own file, recognised again
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [out.name, target.name, "tiny.toml"]
    )


def test_a_lock_inside_a_folder_blocks_its_replacement_only_while_its_writer_lives(tmp_path):
    """`quadsim animate out/reproduce/script` locks `script` with `.script.quadsim-lock`
    inside `out/reproduce`: reproduce may replace that folder once the animation's process
    has ended, however it ended, and `quadsim clean` removes the lock it left."""
    folder = tmp_path / "reproduce"
    (folder / "script").mkdir(parents=True)
    lock = folder / ".script.quadsim-lock"
    lock.write_text(f"{os.getpid()}\n")
    with pytest.raises(outputs.OutputRefusedError, match=f"PID {os.getpid()}"):
        outputs.claim_folder(folder, lambda entry: True, command="reproduce")
    lock.write_text(f"{_dead_pid()}\n")
    assert outputs.claim_folder(folder, lambda entry: True, command="reproduce") == folder
    completed = run_cli("clean", str(tmp_path))
    assert completed.returncode == 0, completed.stderr
    assert "removed 1 temporary or lock files" in completed.stdout
    assert not lock.exists() and (folder / "script").is_dir()
