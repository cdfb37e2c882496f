"""``quadsim animate``: playable files of the promised frame count, the vehicle where the
flight was, and bad input refused in one line with nothing written.

The run folders come from short flights of ``quadsim run`` (2 s, the seed's compiled
variant: the Euler-angle body with the cascade controller, "+" and "x" frames) and a
seed flight written with the reproduction's 25 columns only (no quaternion, no
run.json, as ``quadsim reproduce`` writes it). Files are read back with the encoders'
own readers: ffmpeg's frame count (imageio-ffmpeg) for .mp4, Pillow's for .gif.
The expected geometry is worked out here from the definitions (a roll about x, the
mixer's rotor layout), not taken from the module.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cli_helpers import run_cli, stderr_lines
from quadsim import simulate
from quadsim.cli import main
from quadsim.control.trajectories import MinimumSnap
from quadsim.report import animation
from quadsim.report import scene as scenes
from quadsim.sim.result import SEED_CSV_COLUMNS
from quadsim.sim.scenario import StepScenario


@pytest.fixture
def imageio_ffmpeg():
    """The view extra, which .mp4 needs (make test installs it); the .gif tests run without."""
    return pytest.importorskip("imageio_ffmpeg")


WAYPOINT_TIMES = (0.0, 1.0, 2.0)
WAYPOINTS = ((0.0, 0.0, 1.0), (0.6, 0.3, 1.3), (1.0, -0.2, 1.1))

SNAP_FILE = f"""
name = "snap"
[controller]
type = "cascade"
[trajectory]
type = "minimum-snap"
times = {list(WAYPOINT_TIMES)}
points = {[list(p) for p in WAYPOINTS]}
[initial]
position = [0.0, 0.0, 1.0]
[output]
figures = false
[simulation]
duration = 2.0
"""

X_FRAME_FILE = """
name = "xhover"
[controller]
type = "cascade"
[trajectory]
type = "hover"
position = [0.0, 0.0, 1.0]
[initial]
position = [0.3, 0.0, 1.0]
[vehicle]
frame = "x"
[simulation]
duration = 2.0
[output]
figures = false
"""


def _listing(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` with its bytes: what 'nothing written' compares."""
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    folders = {}
    for name, text in (("snap", SNAP_FILE), ("xhover", X_FRAME_FILE)):
        scenario = root / f"{name}.toml"
        scenario.write_text(text)
        assert main(["run", str(scenario), "--out", str(root / name)]) == 0
        folders[name] = root / name
    # The reproduction's folder: its 25 columns, no run.json (quadsim reproduce).
    seed = root / "seed25"
    seed.mkdir()
    flown = simulate("script", dataclasses.replace(StepScenario.seed(), duration=2.0))
    flown.to_csv(seed / "trajectory.csv", columns=SEED_CSV_COLUMNS)
    folders["seed25"] = seed
    return folders


# --- What the run folder records for the animation --------------------------------------
def test_a_tracking_run_records_its_reference_waypoints_and_vehicle(runs):
    folder = runs["snap"]
    header = (folder / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[-3:] == ["x_ref", "y_ref", "z_ref"]
    table = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1)
    t = table[:, header.index("t")]
    # The reference the trajectory itself gives at the logged times.
    expected = MinimumSnap(WAYPOINT_TIMES, WAYPOINTS).reference_table(t)[:, :3]
    np.testing.assert_allclose(table[:, -3:], expected, rtol=0, atol=1e-12)
    # z_des of a tracking run was already the reference's altitude.
    np.testing.assert_array_equal(table[:, header.index("z_des")], table[:, -1])
    document = json.loads((folder / "run.json").read_text())
    assert document["frame"] == "+"
    assert document["arm_length"] == 0.23
    assert document["waypoints"] == {
        "times": list(WAYPOINT_TIMES),
        "points": [list(p) for p in WAYPOINTS],
    }
    other = json.loads((runs["xhover"] / "run.json").read_text())
    assert other["frame"] == "x" and other["waypoints"] is None
    # A hover is a trajectory too: its one point is the reference.
    table = np.loadtxt(runs["xhover"] / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[:, -3:], np.tile([0.0, 0.0, 1.0], (len(table), 1)))


def test_a_setpoint_run_has_no_reference_columns(tmp_path):
    scenario = tmp_path / "pd.toml"
    scenario.write_text('name = "pd"\n[output]\nfigures = false\n[simulation]\nduration = 1.5\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "pd")]) == 0
    header = (tmp_path / "pd" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "saturated" and "x_ref" not in header


# --- Frames --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("duration", "fps", "speed", "frames"),
    [
        (20.0, 30, 1.0, 601),  # one frame per 1/30 s from t = 0 to t = 20 s
        (20.0, 30, 2.0, 301),
        (2.0, 10, 0.5, 41),
        (0.1 + 0.2, 10, 1.0, 4),  # 3.0000000000000004 periods
        (0.29, 100, 1.0, 30),  # 0.29 * 100 is 28.999999999999996: the tolerance keeps 29
        (0.57, 10, 0.1, 58),  # 56.99999999999999
        (0.05, 10, 1.0, 1),  # shorter than a frame: the first sample only
        (0.0, 30, 1.0, 1),
    ],
)
def test_frame_count_is_floor_duration_fps_over_speed_plus_one(duration, fps, speed, frames):
    assert scenes.frame_count(duration, fps, speed) == frames


def test_each_frame_shows_the_nearest_sample_the_earlier_on_a_tie():
    t = np.array([0.0, 0.3, 0.6, 0.9])  # a decimated record
    # Frame times 0, 0.1, ..., 0.9.
    assert scenes.frame_samples(t, 10, 1.0).tolist() == [0, 0, 1, 1, 1, 2, 2, 2, 3, 3]
    assert scenes.frame_samples(np.array([0.0, 1.0]), 2, 1.0).tolist() == [0, 0, 1]
    assert scenes.frame_samples(np.array([5.0]), 30, 1.0).tolist() == [0]


# --- Attitude and geometry ----------------------------------------------------------------
def test_a_roll_turns_body_y_towards_earth_z():
    phi = 0.3
    run = scenes.RunData(
        name="roll", t=np.array([0.0]), position=np.zeros((1, 3)), quaternion=None,
        angles=np.array([[phi, 0.0, 0.0]]), reference=None, waypoints=None, frame="+",
        arm_length=0.23,
    )  # fmt: skip
    rotation = run.rotations(np.array([0]))[0]
    np.testing.assert_allclose(rotation @ [0.0, 1.0, 0.0], [0.0, math.cos(phi), math.sin(phi)])
    # The same attitude as a quaternion (half-angle about x) gives the same matrix.
    half = phi / 2
    as_quaternion = dataclasses.replace(
        run, quaternion=np.array([[math.cos(half), math.sin(half), 0.0, 0.0]]), angles=None
    )
    np.testing.assert_allclose(as_quaternion.rotations(np.array([0]))[0], rotation)


def test_quaternion_and_euler_columns_give_the_same_attitude(runs):
    full = scenes.load_run(runs["snap"])
    euler_only = dataclasses.replace(full, quaternion=None, angles=_angles(runs["snap"]))
    indices = scenes.frame_samples(full.t, 10, 1.0)
    np.testing.assert_allclose(
        full.rotations(indices),
        euler_only.rotations(indices),
        rtol=0,
        atol=1e-12,
    )


def _angles(folder: Path) -> np.ndarray:
    header = (folder / "trajectory.csv").read_text().splitlines()[0].split(",")
    table = np.loadtxt(folder / "trajectory.csv", delimiter=",", skiprows=1)
    return table[:, [header.index(n) for n in ("phi", "theta", "psi")]]


@pytest.mark.parametrize("name", ["snap", "xhover"])
def test_the_drawn_rotors_sit_at_the_vehicles_attitude_and_drawn_arm(runs, name):
    run = scenes.load_run(runs[name])
    indices = scenes.frame_samples(run.t, 10, 1.0)
    scene = scenes.Scene(run, indices, 10, 1.0)
    extent = np.ptp(np.concatenate([run.position, run.reference]), axis=0).max()
    drawn = max(run.arm_length, 0.05 * max(extent, 10 * run.arm_length))
    assert scene.shape.drawn_arm == pytest.approx(drawn)
    k = len(indices) - 1
    scene.draw(k)
    i = indices[k]
    rotation = run.rotations(indices[k : k + 1])[0]
    # The mixer's layout, worked out: "+" M1 at (-l, 0); "x" M1 at (-l, -l)/sqrt(2), ...
    c = drawn / math.sqrt(2)
    layout = {
        "+": [(-drawn, 0), (0, -drawn), (drawn, 0), (0, drawn)],
        "x": [(-c, -c), (c, -c), (c, c), (-c, c)],
    }[run.frame]
    for arm, (bx, by) in zip(scene.arms, layout, strict=True):
        xs, ys, zs = (np.asarray(v) for v in arm.get_data_3d())
        np.testing.assert_allclose([xs[0], ys[0], zs[0]], run.position[i], atol=1e-12)
        hub = run.position[i] + rotation @ [bx, by, 0.0]
        np.testing.assert_allclose([xs[1], ys[1], zs[1]], hub, atol=1e-12)
    # The body z axis points along the rotation's third column; the trail ends at the vehicle.
    xs, ys, zs = (np.asarray(v) for v in scene.axes[2].get_data_3d())
    np.testing.assert_allclose(
        [xs[1] - xs[0], ys[1] - ys[0], zs[1] - zs[0]], 1.6 * drawn * rotation[:, 2], atol=1e-12
    )
    trail = np.column_stack([np.asarray(v) for v in scene.trail.get_data_3d()])
    np.testing.assert_array_equal(trail[-1], run.position[i])
    assert scene.clock.get_text() == f"t = {run.t[i]:.2f} s"


# --- Files written ------------------------------------------------------------------------
def test_animate_writes_an_mp4_of_the_promised_frames(runs, imageio_ffmpeg):
    folder = runs["snap"]
    before = _listing(folder)
    completed = run_cli("animate", str(folder), "--fps", "10")
    assert completed.returncode == 0, completed.stderr
    target = folder / "animation.mp4"
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(target))
    assert frames == 21  # floor(2 s x 10 / 1) + 1
    assert seconds == pytest.approx(2.1, abs=0.05)
    # Only the video was added.
    assert set(_listing(folder)) - set(before) == {"animation.mp4"}
    assert "21 frames" in completed.stdout and str(target) in completed.stdout
    progress = [line for line in stderr_lines(completed) if line.startswith("rendering")]
    assert progress and progress[-1].startswith("rendering [" + "#" * 30 + "] 21/21 frames")
    assert "Traceback" not in completed.stderr


def test_animate_writes_a_gif_of_the_promised_frames(runs, tmp_path):
    target = tmp_path / "sub" / "xhover.gif"
    assert main(["animate", str(runs["xhover"]), "--out", str(target), "--fps", "8",
                 "--speed", "0.5"]) == 0  # fmt: skip
    with Image.open(target) as image:
        assert image.n_frames == 33  # floor(2 s x 8 / 0.5) + 1
        assert image.size == (720, 540)
        # GIF delays are hundredths of a second: 12.5 each is 12 and 13 in turn, and the
        # whole plays 33 / 8 = 4.125 s, to the hundredth.
        delays = []
        for k in range(image.n_frames):
            image.seek(k)
            delays.append(image.info["duration"])
    assert set(delays) == {120, 130}
    assert abs(sum(delays) - 4125) <= 5


def test_the_reproductions_folder_animates_from_euler_angles(runs, tmp_path, capsys):
    target = tmp_path / "seed.gif"
    assert main(["animate", str(runs["seed25"]), "--out", str(target), "--fps", "5"]) == 0
    out = capsys.readouterr().out
    assert "note: run.json does not record the vehicle's frame and arm_length" in out
    with Image.open(target) as image:
        assert image.n_frames == 11


def test_a_gif_needs_no_imageio_ffmpeg_and_an_mp4_says_what_to_install(
    runs, tmp_path, monkeypatch, capsys
):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    before = _listing(runs["snap"])
    assert main(["animate", str(runs["snap"])]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "pip install 'quadsim[view]'" in lines[0]
    assert _listing(runs["snap"]) == before
    target = tmp_path / "plain.gif"
    assert main(["animate", str(runs["snap"]), "--out", str(target), "--fps", "2"]) == 0
    with Image.open(target) as image:
        assert image.n_frames == 5


def test_an_interrupted_render_leaves_no_file_and_the_old_one_untouched(
    runs, tmp_path, monkeypatch, capsys
):
    target = tmp_path / "old.gif"
    assert main(["animate", str(runs["snap"]), "--out", str(target), "--fps", "1"]) == 0
    before = target.read_bytes()  # an earlier video of quadsim's, which --out may replace

    def interrupt(self, done, total):
        if done == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(animation.ProgressBar, "update", interrupt)
    assert main(["animate", str(runs["snap"]), "--out", str(target), "--fps", "10"]) == 130
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.gif"]  # no temporary left
    assert target.read_bytes() == before
    assert "interrupted" in capsys.readouterr().err


def test_ctrl_c_at_the_terminal_stops_an_mp4_and_leaves_no_file(runs, tmp_path, imageio_ffmpeg):
    """SIGINT to the whole foreground process group, as a terminal sends it: ffmpeg (in its
    own group) is not killed under the writer, quadsim exits 130 and removes its file."""
    target = tmp_path / "stopped.mp4"
    child = subprocess.Popen(
        [sys.executable, "-m", "quadsim", "animate", str(runs["snap"]), "--out", str(target),
         "--fps", "120"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # A shell's background job ignores SIGINT, and the child would inherit that.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".stopped.mp4.*.tmp.mp4")) and time.monotonic() < deadline:
        assert child.poll() is None, child.communicate()
        time.sleep(0.02)
    time.sleep(0.5)  # some frames into the video
    os.killpg(child.pid, signal.SIGINT)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 130, err
    lines = stderr_lines(subprocess.CompletedProcess([], 130, "", err))
    # A slow machine may have printed a progress line (every 10 s off a terminal) first.
    assert lines[-1] == "quadsim: interrupted; files already written are complete", err
    assert all(line.startswith("rendering [") for line in lines[:-1]), err
    assert list(tmp_path.iterdir()) == []


# --- Bad input ------------------------------------------------------------------------------
def _bad_inputs(runs: dict[str, Path], tmp_path: Path):
    empty = tmp_path / "empty"
    empty.mkdir()
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    a_folder = tmp_path / "folder.mp4"
    a_folder.mkdir()
    folder = str(runs["snap"])
    return [
        ([str(empty)], "holds no trajectory.csv"),
        ([str(tmp_path / "missing")], "is not a folder"),
        ([folder, "--out", str(a_file / "x.mp4")], "is not a directory"),
        ([folder, "--out", str(a_folder)], "is a directory"),
        ([folder, "--out", str(tmp_path / "x.avi")], "must end in .mp4 or .gif"),
        ([folder, "--out", str(tmp_path / "x")], "must end in .mp4 or .gif"),
        ([folder, "--fps", "0"], "--fps must be from 1 to 120"),
        ([folder, "--fps", "121"], "--fps must be from 1 to 120"),
        ([folder, "--fps", "2.5"], "invalid int value"),
        ([folder, "--fps", "60", "--out", str(tmp_path / "x.gif")], "a GIF plays at most 50"),
        ([folder, "--speed", "0"], "--speed must be a positive number"),
        ([folder, "--speed", "-1"], "--speed must be a positive number"),
        ([folder, "--speed", "nan"], "--speed must be a positive number"),
        ([folder, "--speed", "inf"], "--speed must be a positive number"),
        ([folder, "--speed", "fast"], "invalid float value"),
        ([folder, "--speed", "1e-6"], "more than 100000"),
    ]


def test_bad_input_is_one_line_exit_2_and_nothing_written(runs, tmp_path, capsys):
    for args, message in _bad_inputs(runs, tmp_path):
        before = {**_listing(runs["snap"]), **_listing(tmp_path)}
        assert main(["animate", *args]) == 2, args
        err = capsys.readouterr().err
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), (args, err)
        assert message in lines[0], (args, lines[0])
        assert {**_listing(runs["snap"]), **_listing(tmp_path)} == before, args


@pytest.mark.parametrize(
    ("csv", "message"),
    [
        ("", "empty file"),
        ("t,x,y,z,phi,theta,psi\n\n", "no samples"),
        ("t,x,y,z\n0,0,0,0\n", "no attitude"),
        ("t,a,b\n0,1,2\n", "no column 'x'"),
        ("t,x,y,z,phi,theta,psi\n0,0,0,0,0,0,oops\n", "not a table of numbers"),
        ("t,x,y,z,phi,theta,psi\n1,0,0,0,0,0,0\n0,0,0,0,0,0,0\n", "do not increase"),
    ],
)
def test_a_bad_trajectory_file_is_refused_in_one_line(tmp_path, capsys, csv, message):
    (tmp_path / "trajectory.csv").write_text(csv)
    before = _listing(tmp_path)
    assert main(["animate", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and message in lines[0], lines
    assert _listing(tmp_path) == before


def test_the_command_line_shows_no_traceback_for_a_folder_without_a_trajectory(tmp_path):
    completed = run_cli("animate", str(tmp_path), "--out", str(tmp_path / "a.mp4"))
    assert completed.returncode == 2
    assert stderr_lines(completed) == [
        f"quadsim: error: {str(tmp_path)!r} holds no trajectory.csv; give a folder that "
        "quadsim run wrote"
    ]
    assert list(tmp_path.iterdir()) == []
