"""Flight logs in: a PX4 ULog read into a run folder (``quadsim log``), against what the log
itself and physics say independently.

- The frames: PX4's NED/FRD quaternion becomes quadsim's by T R Tᵀ (checked against the
  rotation matrices of both); at rest the accelerometer reads +g up in quadsim's body frame,
  as a simulated one does; the attitude's derivative is the logged body rates.
- The resampling: linear between neighbours, NaN before the first sample, after the last and
  across gaps; a quaternion interpolated across a sign flip is the same attitude.
- Old and new topic names give the same quantities; what a log lacks is reported by name.
- Bad input: a missing file, a file that is not a ULog, a bad rate: one line, exit 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from quadsim.cli import main
from quadsim.io.run_folder import read_run_folder
from quadsim.logs import frames, ulog
from quadsim.logs.importing import import_log
from quadsim.logs.resample import resample, resample_attitude
from quadsim.physics.dynamics import quaternion_to_rotation

DATA = Path(__file__).parent / "data" / "ulog"
OLD = DATA / "sample_appended_multiple.ulg"  # PX4 before 1.12, on the ground
NEW = DATA / "sample_px4_events.ulg"  # PX4 SITL, a take-off


def _rotation(q):
    return np.array(quaternion_to_rotation.py_func(*q))


def test_the_attitude_is_the_reflected_rotation():
    rng = np.random.default_rng(3)
    T = np.diag([1.0, -1.0, -1.0])
    for q in rng.normal(size=(20, 4)):
        q /= np.linalg.norm(q)
        ours = frames.attitudes(q[None])[0]
        np.testing.assert_allclose(_rotation(ours), T @ _rotation(q) @ T.T, atol=1e-12)
    # A yaw of +30 degrees in PX4 (clockwise from north, seen from above) is -30 in quadsim.
    half = math.radians(30.0) / 2.0
    ours = frames.attitudes(np.array([[math.cos(half), 0.0, 0.0, math.sin(half)]]))[0]
    R = _rotation(ours)
    assert math.degrees(math.atan2(R[1, 0], R[0, 0])) == pytest.approx(-30.0)


def test_resampling_interpolates_and_keeps_gaps():
    t = np.array([0.0, 1.0, 2.0, 6.0, 7.0])
    v = np.array([0.0, 10.0, 20.0, 60.0, 70.0])
    clock = np.array([-0.5, 0.0, 0.25, 1.5, 2.0, 4.0, 6.5, 7.0, 7.5])
    out = resample(t, v, clock, max_gap=1.5)
    expected = [np.nan, 0.0, 2.5, 15.0, 20.0, np.nan, 65.0, 70.0, np.nan]
    np.testing.assert_allclose(out, expected, equal_nan=True)
    # The same attitude written with opposite signs is interpolated as one.
    q = np.array([[1.0, 0.0, 0.0, 0.0], [-math.cos(0.1), -math.sin(0.1), 0.0, 0.0]])
    mid = resample_attitude(np.array([0.0, 1.0]), q, np.array([0.5]), 2.0)[0]
    np.testing.assert_allclose(mid, [math.cos(0.05), math.sin(0.05), 0.0, 0.0], atol=2e-3)


@pytest.mark.parametrize("path", [OLD, NEW], ids=["old_names", "new_names"])
def test_a_log_becomes_a_run_folder(tmp_path, path):
    written = import_log(path, tmp_path)
    names = {p.name for p in written}
    assert {"trajectory.csv", "sensors.csv", "inputs.csv", "run.json"} <= names
    folder = read_run_folder(tmp_path)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["kind"] == "flight log" and run["log"]["format"] == "ulog"
    assert run["parameters"]["SYS_AUTOSTART"] in (4001, 10017)
    columns = folder.trajectory.columns
    table = dict(zip(columns, folder.trajectory.values.T, strict=True))
    for name in ("t", "x", "y", "z", "vx", "phi", "theta", "psi", "p", "q", "r", "qw"):
        assert name in table, name
    # One uniform clock at the fastest series' rate, the IMU's; the slower ones on it.
    dt = np.diff(table["t"])
    assert np.allclose(dt, dt[0], rtol=0, atol=1e-9)
    rates = {name: q["rate"] for name, q in run["quantities"].items()}
    assert run["clock"]["rate"] == pytest.approx(rates["accelerometer"], rel=0.05)
    assert run["clock"]["rate"] == pytest.approx(max(rates.values()), rel=0.05)
    sensors = dict(zip(*_read_csv(tmp_path / "sensors.csv"), strict=True))
    # On the ground at the start, the accelerometer reads the ground's reaction, +g up
    # along the body's z (quadsim's frames), and the vehicle is nearly level.
    still = (sensors["t"] < sensors["t"][0] + 1.0) & np.isfinite(sensors["accel_z"])
    assert np.mean(sensors["accel_z"][still]) == pytest.approx(9.81, abs=0.4)
    assert abs(np.nanmean(table["phi"][:50])) < 0.1 and abs(np.nanmean(table["theta"][:50])) < 0.1
    # The magnetometer in µT: the Earth's field is 25-65 µT (the simulation's); the bench
    # log's reads 117 µT, near the electronics it sits among, uncalibrated; in Gauss it
    # would read a hundredth of that.
    # Disarmed at the start (the old log's PWM 900 lies below its PWM_MIN of 1075): stopped.
    inputs = dict(zip(*_read_csv(tmp_path / "inputs.csv"), strict=True))
    assert np.nanmax(inputs["motor_0"][inputs["t"] < inputs["t"][0] + 1.0]) < 0.01
    field = np.linalg.norm(np.column_stack([sensors[f"mag_{a}"] for a in "xyz"]), axis=1)
    assert (20.0 < np.nanmedian(field) < 70.0) if path is NEW else (
        100.0 < np.nanmedian(field) < 130.0
    )  # fmt: skip


def test_the_motors_hover_at_the_autopilots_hover_thrust(tmp_path):
    """An independent check of the motors' mapping: airborne, the simulated vehicle's mean
    motor command is the hover thrust its autopilot was tuned for (MPC_THR_HOVER)."""
    import_log(NEW, tmp_path)
    state = dict(zip(*_read_csv(tmp_path / "trajectory.csv"), strict=True))
    inputs = dict(zip(*_read_csv(tmp_path / "inputs.csv"), strict=True))
    hover = json.loads((tmp_path / "run.json").read_text())["parameters"]["MPC_THR_HOVER"]
    airborne = state["z"] > 1.0
    assert airborne.sum() > 500
    mean = np.mean([inputs[f"motor_{i}"][airborne] for i in range(4)], axis=0)
    assert np.median(mean) == pytest.approx(hover, abs=0.05)
    # On the ground, disarmed: every motor at 0.
    assert np.all(inputs["motor_0"][state["t"] < 10.0] < 0.01)


def test_the_gps_moves_as_the_autopilots_estimate(tmp_path):
    """The GPS's fixes in the local frame (WGS-84 at the first fix) against the estimator's
    local position, which fuses them: the same take-off, metre for metre."""
    import_log(NEW, tmp_path)
    state = dict(zip(*_read_csv(tmp_path / "trajectory.csv"), strict=True))
    sensors = dict(zip(*_read_csv(tmp_path / "sensors.csv"), strict=True))
    both = np.isfinite(sensors["gps_x"]) & np.isfinite(state["x"])
    assert both.sum() > 1000
    first = np.flatnonzero(both)[0]
    for gps, estimate in (("gps_x", "x"), ("gps_y", "y"), ("gps_z", "z"), ("gps_v_z", "vz")):
        moved = sensors[gps][both] - (0.0 if "_v_" in gps else sensors[gps][first])
        expected = state[estimate][both] - (0.0 if "_v_" in gps else state[estimate][first])
        assert np.sqrt(np.mean((moved - expected) ** 2)) < 0.5, gps
    # It climbs 2 m: the vertical is up in both.
    assert np.nanmax(sensors["gps_z"]) - sensors["gps_z"][first] > 1.5
    origin = json.loads((tmp_path / "run.json").read_text())["gps_origin"]
    assert -90.0 <= origin["latitude"] <= 90.0 and -180.0 <= origin["longitude"] <= 180.0


def test_the_attitudes_derivative_is_the_logged_body_rate(tmp_path):
    """The attitude and the rates come from different topics: q̇ = ½ q ⊗ (0, ω) holds between
    them in quadsim's frames only if both were turned right."""
    import_log(NEW, tmp_path, rate=100.0)
    names, values = _read_csv(tmp_path / "trajectory.csv")
    table = dict(zip(names, values, strict=True))
    q = np.column_stack([table[c] for c in ("qw", "qx", "qy", "qz")])
    omega = np.column_stack([table[c] for c in ("p", "q", "r")])
    dt = table["t"][1] - table["t"][0]
    R = np.array([_rotation(row) for row in q])
    # Body rates from the attitude: the skew part of Rᵀ Ṙ (central differences).
    Rdot = (R[2:] - R[:-2]) / (2.0 * dt)
    W = np.einsum("nji,njk->nik", R[1:-1], Rdot)
    from_attitude = np.column_stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]])
    logged = omega[1:-1]
    kept = np.all(np.isfinite(logged), axis=1) & np.all(np.isfinite(from_attitude), axis=1)
    assert kept.sum() > 1000
    # The simulated take-off turns little (0.005 rad/s rms in roll and pitch), and the logged
    # rates are filtered: the two agree in sign and shape (a sign turned wrong in either
    # conversion makes the correlation negative); the yaw's attitude is reset in flight.
    for axis in range(2):
        correlation = np.corrcoef(from_attitude[kept, axis], logged[kept, axis])[0, 1]
        assert correlation > 0.4, (axis, correlation)


def test_old_and_new_names_and_what_is_missing():
    old, new = ulog.read_ulog(OLD), ulog.read_ulog(NEW)
    assert old.series["rates"].source.topic == "vehicle_attitude"
    assert new.series["rates"].source.topic == "vehicle_angular_velocity"
    assert old.series["motors"].source.topic == "actuator_outputs"
    assert new.series["motors"].source.topic == "actuator_motors"
    assert new.series["barometer"].source.topic == "vehicle_air_data"
    assert old.series["barometer"].source.topic == "sensor_combined"
    assert "position_setpoint" in old.missing
    assert old.missing["position_setpoint"] == ("vehicle_local_position_setpoint",)


def test_the_command_writes_a_folder_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "flight"
    assert main(["log", str(NEW), "--out", str(out)]) == 0
    assert "wrote 4 files" in capsys.readouterr().out
    # Again into its own folder: replaced.
    assert main(["log", str(OLD), "--out", str(out)]) == 0
    capsys.readouterr()
    not_a_log = tmp_path / "notes.ulg"
    not_a_log.write_text("hello")
    for argv, message in (
        (["log", str(tmp_path / "none.ulg"), "--out", str(tmp_path / "a")], "no such file"),
        (["log", str(not_a_log), "--out", str(tmp_path / "b")], "not a ULog"),
        (["log", str(NEW), "--out", str(tmp_path / "c"), "--rate", "0"], "--rate"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert not (tmp_path / argv[3].rsplit("/", 1)[-1]).exists() or argv[3].endswith("flight")
    # A folder quadsim did not write is not replaced.
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    assert main(["log", str(NEW), "--out", str(foreign)]) == 2
    assert (foreign / "notes.txt").read_text() == "keep"


def _read_csv(path):
    names = path.read_text().split("\n", 1)[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T
    return names, values


def test_without_pyulog_the_command_says_what_to_install(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pyulog", None)  # an import of it raises ImportError
    assert main(["log", str(NEW), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "pip install 'quadsim[logs]'" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_gps_fixes_in_the_local_frame_against_earth_centred_coordinates():
    """local_fixes against the exact route: WGS-84 geodetic to Earth-centred coordinates, the
    difference turned into east-north-up at the first fix (then north-west-up)."""
    from quadsim.logs.importing import local_fixes

    a, e2 = 6378137.0, 6.69437999014e-3

    def ecef(lat, lon, h):
        lat, lon = np.radians(lat), np.radians(lon)
        n = a / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
        return np.array([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                         (n * (1.0 - e2) + h) * np.sin(lat)])  # fmt: skip

    origin = (47.3977, 8.5456, 488.0)
    fixes = np.array([origin, (47.4022, 8.5456, 488.0), (47.3977, 8.5522, 490.0),
                      (47.4000, 8.5500, 500.0), (47.39815, 8.5462, 489.0)])  # fmt: skip
    ours = local_fixes(fixes)
    lat, lon = np.radians(origin[0]), np.radians(origin[1])
    east = np.array([-np.sin(lon), np.cos(lon), 0.0])
    north = np.array([-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)])
    up = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    for fix, got in zip(fixes, ours, strict=True):
        d = ecef(*fix) - ecef(*origin)
        expected = (d @ north, -(d @ east), d @ up)
        # The map from the tangent plane is exact to first order: what is left is of the
        # order of d² / R (a parallel curves away from the plane's east: 2 cm at 500 m,
        # 0.2 mm at 50 m); a radius without the height would be 8e-5 of d off (4 cm at 500 m).
        second_order = float(d @ d) / 6.371e6
        np.testing.assert_allclose(got, expected, rtol=0, atol=second_order + 1e-9)
    np.testing.assert_allclose(ours[0], 0.0, atol=1e-12)


def test_report_and_animate_read_an_imported_flight(tmp_path, capsys):
    folder = tmp_path / "flight"
    assert main(["log", str(NEW), "--out", str(folder), "--rate", "20"]) == 0
    assert main(["report", str(folder)]) == 0
    assert (folder / "report.html").stat().st_size > 10_000
    gif = tmp_path / "flight.gif"
    assert main(["animate", str(folder), "--out", str(gif), "--fps", "2", "--speed", "10"]) == 0
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    capsys.readouterr()
