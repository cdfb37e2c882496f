"""``quadsim run``: the seed's file gives the reproduction, every example flies, failures exit 1.

Each example is checked against what its feature must do, from physics worked out here
(free rotation, constant thrust, the linear roll loop, held control), not from quadsim.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest

from cli_helpers import run_cli
from quadsim import simulate
from quadsim.analysis.consistency import estimation_metrics
from quadsim.analysis.measure import fly
from quadsim.analysis.metrics import step_metrics
from quadsim.cli import main
from quadsim.io.scenario_file import load_scenario
from quadsim.physics.vehicles import vehicle

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
EXAMPLES = sorted(SCENARIOS.glob("*.toml"))
CHANNEL_FIGURES = tuple(
    f"{channel}.{fmt}" for channel in ("altitude", "roll", "pitch", "yaw") for fmt in ("png", "svg")
)
# Table 1 (both presets) and the script's yaw inertia.
MASS, G, B, IX = 0.65, 9.81, 3.13e-5, 7.5e-3


# --- The seed's file and the reproduction -------------------------------------------
@pytest.fixture(scope="module")
def seed_and_reproduction(tmp_path_factory) -> tuple[Path, Path, subprocess.CompletedProcess]:
    root = tmp_path_factory.mktemp("seed")
    reproduced = run_cli("reproduce", "--preset", "script", "--out", str(root / "reproduce"))
    assert reproduced.returncode == 0, reproduced.stderr
    ran = run_cli("run", str(SCENARIOS / "seed.toml"), "--out", str(root / "run"))
    assert ran.returncode == 0, ran.stderr
    return root / "reproduce", root / "run", ran


def test_seed_toml_writes_the_reproductions_metrics_byte_for_byte(seed_and_reproduction):
    reproduce, run, _ = seed_and_reproduction
    for name in ("metrics.json", "metrics.csv"):
        assert (run / name).read_bytes() == (reproduce / name).read_bytes(), name
    document = json.loads((run / "metrics.json").read_text())
    assert list(document) == ["script"]
    assert document["script"]["altitude"]["t98"] == pytest.approx(2.510, abs=1e-9)


def test_seed_toml_writes_the_reproductions_figures_byte_for_byte(seed_and_reproduction):
    reproduce, run, _ = seed_and_reproduction
    for name in (*CHANNEL_FIGURES, "responses.png"):
        assert (run / name).read_bytes() == (reproduce / "script" / name).read_bytes(), name


def test_seed_toml_trajectory_starts_with_the_reproductions_columns(seed_and_reproduction):
    reproduce, run, _ = seed_and_reproduction
    ours = (run / "trajectory.csv").read_text().splitlines()
    theirs = (reproduce / "script" / "trajectory.csv").read_text().splitlines()
    # docs/scenarios.md's columns, written out: the reproduction's 25, then the rest.
    seed_columns = [
        "t", "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r",
        "U1", "U2", "U3", "U4", "w1", "w2", "w3", "w4", "z_des", "phi_des", "theta_des", "psi_des",
    ]  # fmt: skip
    extra = [
        "qw", "qx", "qy", "qz", "U1_applied", "U2_applied", "U3_applied", "U4_applied",
        "w1_sq", "w2_sq", "w3_sq", "w4_sq", "wind_x", "wind_y", "wind_z", "saturated",
    ]  # fmt: skip
    assert ours[0].split(",") == seed_columns + extra
    assert theirs[0].split(",") == seed_columns
    assert len(ours) == len(theirs) == 1 + 10001
    n_seed = len(seed_columns)
    assert all(",".join(a.split(",")[:n_seed]) == b for a, b in zip(ours, theirs, strict=True))


def test_seed_toml_summary_and_run_json(seed_and_reproduction):
    _, run, completed = seed_and_reproduction
    rows = {line.split()[0]: line.split() for line in completed.stdout.splitlines() if line}
    # channel, step, unit, t98, overshoot, rise, settling: the report's numbers.
    assert rows["altitude"][3:5] == ["2.510", "2.9683"]
    assert rows["roll"][3:5] == ["1.933", "-1.3728e-05"]
    assert rows["pitch"][3:5] == ["1.166", "0.0248"]
    assert rows["yaw"][3:5] == ["2.576", "-9.6514e-05"]
    assert "status: success" in completed.stdout
    document = json.loads((run / "run.json").read_text())
    assert document["status"] == "success" and document["preset"] == "script"
    assert document["samples"] == 10001 and document["final_time"] == 10.0
    # The seed's ideal actuator asks rotor 3 for w^2 < 0 just after the step.
    assert [m["motor"] for m in document["negative_rotor_speed_requests"]] == [3]
    assert set(document["files"]) == {
        "trajectory.csv", "metrics.json", "metrics.csv", *CHANNEL_FIGURES, "responses.png",
    }  # fmt: skip
    assert not [p for p in run.iterdir() if p.name.endswith(".tmp")]


# --- Every example flies and does what its feature says ---------------------------
def _continuous_t98(kp: float, kd: float, inertia: float) -> float:
    """Time to 98 % of the unit step of inertia y'' = kp (1 - y) - kd y' (python-control)."""
    loop = control.tf([kp], [inertia, kd, kp])
    response = control.step_response(loop, T=np.arange(0.0, 8.0, 1e-4))
    return float(response.time[np.flatnonzero(response.outputs >= 0.98)[0]])


def check_seed(result, spec):
    z = result["z"]
    assert (z.max() - 1.0) * 100.0 == pytest.approx(2.9683, abs=5e-5)  # published


def check_report(result, spec):
    # The script's earlier, eq. (25) version saved altitude t98 = 2.9890 s.
    t98 = result.t[np.flatnonzero(result["z"] >= 0.98)[0]] - 1.0
    assert t98 == pytest.approx(2.989, abs=1e-9)


def check_single_roll(result, spec):
    # Alone, roll is linear: Ix phi'' = Kp e - Kd phi'; the others stay exactly at rest.
    for name in ("z", "theta", "psi", "q", "r"):
        assert np.abs(result[name]).max() < 1e-12, name
    step = spec.scenario.step_index
    t98 = result.t[np.flatnonzero(result["phi"] >= 0.98)[0]] - result.t[step]
    assert t98 == pytest.approx(_continuous_t98(0.4, 0.2, IX), abs=0.01)


def check_quaternion(result, spec):
    assert result.attitude == "quaternion"
    assert result["psi"][0] == pytest.approx(0.5, abs=1e-12)  # yaw of the initial quaternion
    np.testing.assert_allclose(np.linalg.norm(result.quaternion, axis=1), 1.0, atol=1e-12)
    assert result["psi"][-1] == pytest.approx(1.0, abs=1e-3)


def check_x_frame(result, spec):
    # The ideal actuator applies U1..U4 as commanded: only the rotor speeds differ.
    plus = load_scenario(SCENARIOS / "seed.toml").simulate()
    np.testing.assert_array_equal(result.states, plus.states)
    assert not np.array_equal(result.motor_speeds, plus.motor_speeds)


def check_control_rate(result, spec):
    # 250 Hz at a 1 kHz plant: each input held for four plant steps.
    blocks = result.inputs[:10000].reshape(-1, 4, 4)
    assert np.all(blocks == blocks[:, :1, :])
    assert not np.all(blocks[1:, 0, :] == blocks[:-1, 0, :])


def check_motors(result, spec):
    assert result.saturation.samples > 0
    assert result.motor_speeds.min() >= 100.0 - 1e-9
    assert result.motor_speeds.max() <= 400.0 + 1e-9


def check_gyroscopic(result, spec):
    # The torque couples roll and pitch while they move; the loops still settle on 1 rad.
    seed = load_scenario(SCENARIOS / "seed.toml").simulate()
    assert np.abs(result.states - seed.states).max() > 0.0
    for name in ("phi", "theta", "psi"):
        assert result[name][-1] == pytest.approx(1.0, abs=1e-3), name


def check_drag_wind(result, spec):
    def wind_at(t):
        return result.wind[round(t / spec.scenario.dt)]

    np.testing.assert_allclose(wind_at(1.0), (1.0, 0.0, 0.0))
    np.testing.assert_allclose(wind_at(2.5), (1.0, 1.0, 0.0))
    np.testing.assert_allclose(wind_at(3.5), (1.0, 3.0, 0.0))  # the gust's peak at mid-gust
    np.testing.assert_allclose(wind_at(5.0), (1.0, 1.0, 0.0))
    assert result["x"][-1] > 1.0 and result["y"][-1] > 1.0  # blown downwind
    assert result["z"][-1] == pytest.approx(1.0, abs=0.02)


def check_turbulence(result, spec):
    assert result.wind.std(axis=0).min() > 0.0


def check_sensors(result, spec):
    # The controller drives the *measured* roll, phi + bias, to 1 rad.
    late = result.t >= 8.0
    assert result["phi"][late].mean() == pytest.approx(1.0 - 0.001, abs=2e-4)
    assert result["theta"][late].mean() == pytest.approx(1.0 + 0.001, abs=2e-4)


def check_crazyflie2_sensors(result, spec):
    # Its IMU at 500 Hz, barometer at 50 Hz, motion capture at 100 Hz (1 % dropouts): the
    # readings follow the truth within their noise; the flight is crazyflie2_step's.
    s = result.sensors
    assert s["t"][1] == pytest.approx(0.002)
    gyro = np.isfinite(s["gyro_x"])
    assert gyro.all()
    rows = np.searchsorted(result.t, s["t"])
    error = s["gyro_y"] - result["q"][rows]
    assert 0.0 < error.std() < 3 * 2.44e-4 * np.sqrt(500.0)
    baro = np.isfinite(s["baro_z"])
    assert baro.sum() == 301 and np.abs(s["baro_z"][baro] - result["z"][rows][baro]).max() < 0.5
    lost = np.isnan(s["mocap_x"][::5])
    assert 0 < lost.sum() < 0.05 * lost.size


def _hover_on_the_estimate(result, spec, *, hover_rms, estimate_rms, consistent=True):
    # The hover's error (from the truth) and the estimate's within what docs/estimation.md
    # states, the filter consistent (most samples' NEES in its band) or, where the docs say
    # the sensors break its model, overconfident; the truth still logged.
    reference = spec.options.trajectory.reference_table(result.t)
    error = result.states[:, :3] - reference[:, :3]
    assert np.sqrt(np.mean(np.sum(error**2, axis=1))) < hover_rms
    metrics = estimation_metrics(result.estimate)
    assert 0.0 < metrics.position_rms < estimate_rms
    if consistent:
        assert metrics.inside > 0.85 and 5.0 < metrics.nees_mean < 13.0
    else:
        assert metrics.inside < 0.2 and metrics.nees_mean > 50.0
    rows = np.searchsorted(result.t, result.estimate["t"])
    np.testing.assert_allclose(
        result.estimate["z_est"] + result.estimate["z_err"], result["z"][rows], atol=1e-12
    )


def check_crazyflie2_eskf_mocap(result, spec):
    _hover_on_the_estimate(result, spec, hover_rms=0.003, estimate_rms=0.001)


def check_x500_eskf_gps(result, spec):
    # The GPS's error wanders (a Gauss-Markov process of 2.1 m): the vehicle hovers where the
    # GPS says, metres off, and the filter, which takes that error for white noise, is sure.
    assert 1.0 < np.abs(result["x"][-1]) + np.abs(result["y"][-1]) < 6.0
    _hover_on_the_estimate(result, spec, hover_rms=4.0, estimate_rms=4.0, consistent=False)


def check_open_loop_rotor_speeds(result, spec):
    # Equal rotor speeds give no torque: the start's roll and rates are kept exactly.
    np.testing.assert_array_equal(result["phi"], 0.1)
    for name in ("p", "q", "r", "theta", "psi"):
        assert np.all(result[name] == 0.0), name
    # Constant thrust, tilted by the roll (eq. (16)); explicit Euler sums a n (n - 1) dt^2 / 2.
    thrust = 4.0 * B * 225.7**2
    n, dt = result.t.size - 1, spec.scenario.dt
    a_y = -math.sin(0.1) * thrust / MASS
    a_z = math.cos(0.1) * thrust / MASS - G
    assert result["vy"][-1] == pytest.approx(a_y * n * dt, rel=1e-9)
    assert result["z"][-1] == pytest.approx(10.0 + a_z * n * (n - 1) / 2 * dt**2, rel=1e-9)
    assert result["x"][-1] == pytest.approx(1.0 * n * dt, rel=1e-9)


def check_open_loop_table(result, spec):
    # 0.01 N m for 0.2 s then -0.01 N m for 0.2 s: phi = (U2 / Ix) 0.2^2 and at rest again.
    assert result["phi"][-1] == pytest.approx(0.01 / IX * 0.2**2, abs=5e-4)
    assert abs(result["p"][-1]) < 1e-12
    assert result["U1"][0] == 6.3765


def check_custom_vehicle(result, spec):
    assert spec.preset.name == "custom"
    assert result["U1"][0] == pytest.approx(1.2 * 9.81, rel=1e-15)  # hover thrust of the file


def check_vehicle_override(result, spec):
    assert spec.preset.name == "script-modified"
    assert result["U1"][0] == pytest.approx(0.8 * 9.81, rel=1e-15)
    # Eq. (25): z'' = (Kp e - Kd z') / m, settling as the continuous loop (python-control).
    loop = control.tf([3.0 / 0.8], [1.0, 3.0 / 0.8, 3.0 / 0.8])
    response = control.step_response(loop, T=np.arange(0.0, 9.0, 5e-4))
    expected = control.step_info(response.outputs, response.time, yfinal=1.0)
    measured = step_metrics(result.t, result["z"], step_time=spec.scenario.step_time)
    assert measured.settling_time == pytest.approx(expected["SettlingTime"], abs=0.02)


def check_loop_quaternion(result, spec):
    # No torque and p = r = 0: q stays 3 rad/s, the body turns about y by 3 t.
    np.testing.assert_allclose(result["q"], 3.0, rtol=0, atol=1e-12)
    assert result["theta"].max() > math.radians(89.9)
    t = result.t[-1]
    expected = np.array([math.cos(1.5 * t), 0.0, math.sin(1.5 * t), 0.0])
    assert abs(float(result.quaternion[-1] @ expected)) == pytest.approx(1.0, abs=1e-9)
    # Thrust m g along the turning body z:
    # x = g (t - sin(3t)/3) / 3 and z = z0 + g ((1 - cos 3t)/9 - t^2/2).
    assert result["x"][-1] == pytest.approx(G * (t - math.sin(3 * t) / 3) / 3, rel=1e-6)
    assert result["z"][-1] == pytest.approx(
        50.0 + G * ((1 - math.cos(3 * t)) / 9 - t * t / 2), rel=1e-6
    )


def check_pd_mass_error(result, spec):
    # Eq. (25) at rest: Kp e + m_c g = m g, so the PD settles short by (m - m_c) g / Kp.
    error = (spec.preset.vehicle.mass - spec.options.controller_mass) * G / spec.preset.gains.kp_z
    assert 1.0 - result["z"][-1] == pytest.approx(error, rel=1e-6)


def check_pid_mass_error(result, spec):
    assert spec.preset.vehicle.mass > spec.options.controller_mass
    assert np.abs(result["z"][result.t >= 20.999] - 1.0).max() < 1e-4


def check_pid_anti_windup(result, spec):
    assert result.saturation.samples > 0
    metrics = step_metrics(result.t, result["z"], step_time=0.5, final=5.0)
    assert metrics.overshoot < 20.0


def check_cascade_step(result, spec):
    assert result["x"][-1] == pytest.approx(1.0, abs=0.02)
    assert np.abs(result["z"] - 1.0).max() < 0.02


def check_cascade_wind(result, spec):
    last = result.t >= 15.0
    assert np.linalg.norm(result.states[last, :3] - (0.0, 0.0, 1.0), axis=1).max() < 0.01


def check_cascade_circle(result, spec):
    after_ramp = result.t >= 10.0
    radius = np.hypot(result["x"][after_ramp], result["y"][after_ramp])
    assert np.abs(radius - 1.0).max() < 0.05


def check_cascade_lissajous(result, spec):
    # The knot's reference within 6 cm RMS (0.044 m measured, tests/test_lissajous.py).
    reference = spec.options.trajectory.reference_table(result.t)
    assert np.sqrt(np.mean(np.sum((result.states[:, :3] - reference[:, :3]) ** 2, axis=1))) < 0.06


def check_geometric_figure_eight(result, spec):
    reference = spec.options.trajectory.reference_table(result.t)
    assert np.sqrt(np.mean(np.sum((result.states[:, :3] - reference[:, :3]) ** 2, axis=1))) < 0.1


def check_geometric_flip_recovery(result, spec):
    assert result["qw"][0] == pytest.approx(0.0, abs=1e-12)  # starts upside down
    np.testing.assert_allclose(result.states[-1, :3], (0.0, 0.0, 1.0), atol=0.01)
    assert abs(result["phi"][-1]) < math.radians(1.0)


def check_minimum_snap(result, spec):
    path = spec.options.trajectory
    for time, point in zip(path.times[1:], path.points[1:], strict=True):
        k = round(time / spec.scenario.dt)
        assert np.linalg.norm(result.states[k, :3] - point) < 0.1


def check_lqr_step(result, spec):
    # The seed's combined step: every channel ends within 2 % of its setpoint.
    final = {name: result[name][-1] for name in ("z", "phi", "theta", "psi")}
    for name, setpoint in zip(final, spec.scenario.amplitudes, strict=True):
        assert abs(final[name] - setpoint) < 0.02 * setpoint, (name, final[name])


def check_rate_pid_step(result, spec):
    # The angle loops over the rate loops settle every channel within 2 % of its setpoint.
    final = {name: result[name][-1] for name in ("z", "phi", "theta", "psi")}
    for name, setpoint in zip(final, spec.scenario.amplitudes, strict=True):
        assert abs(final[name] - setpoint) < 0.02 * setpoint, (name, final[name])


def check_lqr_position(result, spec):
    # From (1, -1, 0) to the origin at 1 m, level, within 2 cm over the last 4 s.
    late = result.t >= 6.0
    error = np.linalg.norm(result.states[late, :3] - (0.0, 0.0, 1.0), axis=1)
    assert result.states[0, :3] == pytest.approx((1.0, -1.0, 0.0))
    assert error.max() < 0.02


def _gust_lifts_then_settles(result, spec):
    """Against the same flight without the gust: lifted while it blows, back on the setpoint."""
    wind = dataclasses.replace(spec.options.wind, gusts=())
    calm = simulate(spec.preset, spec.scenario, dataclasses.replace(spec.options, wind=wind))
    lift = result["z"] - calm["z"]
    during = (result.t >= 4.0) & (result.t <= 8.0)
    assert lift[during].max() > 0.01  # the 1 m/s upward gust, through the drag
    assert abs(lift[:4000]).max() == 0.0  # nothing differs before it
    assert abs(result["z"][-1] - 1.0) < 0.05


def check_gusty_pd(result, spec):
    # The vehicle weighs what the PD assumes, so it returns to the setpoint after the gust.
    _gust_lifts_then_settles(result, spec)


def check_gusty_pid(result, spec):
    _gust_lifts_then_settles(result, spec)


def _check_library_vehicle(result, spec):
    # The vehicle's rotors within its limits, every setpoint held at the end.
    v = vehicle(spec.preset.name)
    assert result.motor_speeds.max() <= v.number("actuator", "max_speed") + 1e-9
    assert result.motor_speeds.min() >= v.number("actuator", "min_speed") - 1e-9
    for name in ("phi", "theta", "psi"):
        assert result[name][-1] == pytest.approx(0.2, abs=2e-3), name


check_crazyflie2_step = check_f450_step = check_x500_step = _check_library_vehicle


def check_takeoff_land(result, spec):
    # tests/test_ground.py checks the landing itself.
    assert result["z"].max() > 1.4


def check_crash(result, spec):
    assert result["z"][0] == 5.0


#: Examples whose flight ends on the ground before their duration, with this status.
ENDS_ON_THE_GROUND = {"takeoff_land": "landed", "crash": "crashed"}

CHECKS = {
    name.removeprefix("check_"): value
    for name, value in dict(globals()).items()
    if name.startswith("check_")
}


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_flies_to_its_end(path):
    spec = load_scenario(path)
    outcome = fly(spec)
    if path.stem in ENDS_ON_THE_GROUND:
        assert outcome.result.status == ENDS_ON_THE_GROUND[path.stem], outcome.result.message
    else:
        assert outcome.result.status == "success", outcome.result.message
        assert outcome.result.t[-1] == pytest.approx(spec.scenario.duration)
    assert path.stem in CHECKS, f"no check of what {path.name} shows"
    CHECKS[path.stem](outcome.result, spec)


# --- The command, in process ---------------------------------------------------------
def test_open_loop_run_writes_into_out_name_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(SCENARIOS / "open_loop_table.toml")]) == 0
    out = tmp_path / "out" / "open_loop_table"
    assert sorted(p.name for p in out.iterdir()) == ["responses.png", "run.json", "trajectory.csv"]
    document = json.loads((out / "run.json").read_text())
    assert document["controller"] == "none" and document["status"] == "success"
    assert document["final_state"]["phi"] == pytest.approx(0.0533, abs=5e-4)
    printed = capsys.readouterr().out
    assert "final state at t = 3 s" in printed and "status: success" in printed


def test_figures_can_be_turned_off(tmp_path, capsys):
    path = tmp_path / "quiet.toml"
    path.write_text(
        "[setpoints]\nz = 1.0\n[simulation]\nduration = 2.0\n[output]\nfigures = false\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == ["metrics.csv", "metrics.json", "run.json", "trajectory.csv"]


def test_a_closed_loop_flight_that_fails_exits_1_with_null_metrics(tmp_path, capsys):
    path = tmp_path / "too_far.toml"
    path.write_text("[setpoints]\ntheta = 1.6\n[simulation]\nduration = 3.0\n")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 1
    captured = capsys.readouterr()
    assert "gimbal lock" in captured.err and "status: gimbal_lock" in captured.out
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert all(v is None for channel in metrics["script"].values() for v in channel.values())
    document = json.loads((tmp_path / "out" / "run.json").read_text())
    assert document["status"] == "gimbal_lock" and document["samples"] < 3001
    assert (tmp_path / "out" / "pitch.png").exists()


def test_an_unwritable_out_is_refused_before_the_flight(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    assert main(["run", str(SCENARIOS / "seed.toml"), "--out", str(blocker / "sub")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "--out" in captured.err and "not a directory" in captured.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


# --- The command, as a user runs it ----------------------------------------------------
@pytest.mark.parametrize(
    ("text", "needle"),
    [("[vehicle]\nmass = -1\n", "vehicle.mass: must be positive"), ("[vehicle\n", "invalid TOML")],
)
def test_a_bad_file_exits_2_with_one_line_and_writes_nothing(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    completed = run_cli("run", str(path), "--out", str(tmp_path / "out"))
    assert completed.returncode == 2
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith(f"quadsim: error: {path}: ")
    assert needle in lines[0]
    assert "Traceback" not in completed.stderr and completed.stdout == ""
    assert not (tmp_path / "out").exists()


def test_the_euler_body_stops_at_gimbal_lock_and_exits_1(tmp_path):
    text = (SCENARIOS / "loop_quaternion.toml").read_text()
    text = text.replace('attitude = "quaternion"', 'attitude = "euler"')
    text = text.replace('integrator = "rk4"', 'integrator = "euler"')
    path = tmp_path / "loop_euler.toml"
    path.write_text(text)
    completed = run_cli("run", str(path), "--out", str(tmp_path / "out"))
    assert completed.returncode == 1, completed.stderr
    assert "gimbal lock" in completed.stderr and "Traceback" not in completed.stderr
    document = json.loads((tmp_path / "out" / "run.json").read_text())
    assert document["status"] == "gimbal_lock"
    # theta = 3 t reaches the 89 deg limit at t = 0.518 s.
    assert document["final_time"] == pytest.approx(math.radians(89.0) / 3.0, abs=2e-3)
    rows = (tmp_path / "out" / "trajectory.csv").read_text().splitlines()
    assert len(rows) - 1 == document["samples"]
    assert (tmp_path / "out" / "responses.png").exists()
    final_theta = document["final_state"]["theta"]
    assert math.radians(88.0) < final_theta < math.radians(89.0)
