"""The onboard sensors ([sensors.imu] and the rest) against what they measure.

Noise-free, each reads the truth, computed here independently of the models: the
accelerometer the specific force R^T (a - g), a from the logged velocity's forward
differences (exact for the explicit Euler step, which moves v by h times its derivative at
the step's start), the gyroscope the body rates, the barometer z, the magnetometer R^T m,
motion capture the position and quaternion, GPS the position of `latency` before, the
rangefinder z / cos(tilt). With noise, the Allan deviation of an IMU held still gives back
the datasheet's numbers, by quadsim's estimator and by allantools'.
"""

from __future__ import annotations

import dataclasses

import allantools
import numpy as np
import pytest

from cli_helpers import run_cli, stderr_lines
from quadsim import load_scenario, simulate
from quadsim._jit import layout
from quadsim.analysis.allan import allan_deviation
from quadsim.engine.sensing import stationary_imu
from quadsim.io.sensor_record import read_sensor_record
from quadsim.physics.dynamics import quaternion_from_euler, rotation_earth_to_body
from quadsim.physics.sensor_config import (
    Accelerometer,
    Barometer,
    Gps,
    Gyroscope,
    Imu,
    Magnetometer,
    MotionCapture,
    Rangefinder,
)
from quadsim.physics.sensors import GM_PEAK
from quadsim.sim.options import ModelOptions, Sensors
from quadsim.sim.scenario import StepScenario

DT = 0.001
FIELD = (20.0, -3.0, -40.0)


def _fly(sensors: Sensors, **options):
    """The seed's manoeuvre (all four loops step at 1 s), 3 s, with ``sensors`` fitted."""
    scenario = StepScenario(duration=3.0, dt=DT)
    return simulate(scenario=scenario, options=ModelOptions(sensors=sensors, **options))


@pytest.fixture(scope="module")
def ideal():
    """Every sensor fitted, noise-free, sampled at every plant step (GPS 0.05 s late)."""
    sensors = Sensors(
        imu=Imu(rate=1000.0, lever_arm=(0.05, -0.02, 0.03)),
        barometer=Barometer(rate=1000.0),
        magnetometer=Magnetometer(rate=1000.0, field=FIELD),
        gps=Gps(rate=1000.0, latency=0.05),
        mocap=MotionCapture(rate=1000.0),
        rangefinder=Rangefinder(rate=1000.0, max_range=100.0),
    )
    return _fly(sensors)


def _rotations(states):
    return np.array([rotation_earth_to_body(*row[layout.PHI : layout.PSI + 1]) for row in states])


def test_noise_free_sensors_read_the_truth(ideal):
    s, x = ideal.sensors, ideal.states
    assert ideal.success and s["t"].shape == ideal.t.shape
    np.testing.assert_array_equal(s["t"], ideal.t)
    to_body = _rotations(x)
    rates = x[:, layout.P : layout.R + 1]
    np.testing.assert_allclose(np.column_stack([s["gyro_x"], s["gyro_y"], s["gyro_z"]]), rates,
                               rtol=0, atol=1e-15)  # fmt: skip
    # The specific force at the lever arm: R^T (a - g) + w' x r + w x (w x r), with a and w'
    # the forward differences of the logged velocity and rates (exact for explicit Euler).
    g = 9.81
    a = np.diff(x[:, layout.VX : layout.VZ + 1], axis=0) / DT + np.array([0.0, 0.0, g])
    w_dot = np.diff(rates, axis=0) / DT
    arm = np.array([0.05, -0.02, 0.03])
    w = rates[:-1]
    expected = (np.einsum("kij,kj->ki", to_body[:-1], a) + np.cross(w_dot, arm)
                + np.cross(w, np.cross(w, arm)))  # fmt: skip
    accel = np.column_stack([s["accel_x"], s["accel_y"], s["accel_z"]])[:-1]
    np.testing.assert_allclose(accel, expected, rtol=0, atol=1e-9)
    assert np.abs(accel - expected).max() < 1e-9 < np.abs(np.cross(w_dot, arm)).max()
    np.testing.assert_allclose(s["baro_z"], x[:, layout.Z], rtol=0, atol=1e-15)
    mag = np.column_stack([s["mag_x"], s["mag_y"], s["mag_z"]])
    np.testing.assert_allclose(mag, to_body @ np.array(FIELD), rtol=0, atol=1e-12)
    mocap = np.column_stack([s["mocap_x"], s["mocap_y"], s["mocap_z"]])
    np.testing.assert_array_equal(mocap, x[:, : layout.Z + 1])
    q = np.array([quaternion_from_euler(*row[layout.PHI : layout.PSI + 1]) for row in x])
    got = np.column_stack([s["mocap_q_w"], s["mocap_q_x"], s["mocap_q_y"], s["mocap_q_z"]])
    np.testing.assert_allclose(got, q, rtol=0, atol=1e-15)
    # GPS: the position and velocity of 50 samples before (the first sample's before that).
    late = np.maximum(np.arange(x.shape[0]) - 50, 0)
    gps = np.column_stack([s["gps_x"], s["gps_y"], s["gps_z"]])
    np.testing.assert_array_equal(gps, x[late, : layout.Z + 1])
    gps_v = np.column_stack([s["gps_v_x"], s["gps_v_y"], s["gps_v_z"]])
    np.testing.assert_array_equal(gps_v, x[late, layout.VX : layout.VZ + 1])
    assert np.abs(gps - mocap).max() > 1e-3  # the latency shows
    cos_tilt = to_body[:, 2, 2]
    seen = x[:, layout.Z] / cos_tilt
    expected_range = np.where((seen >= 0.0) & (cos_tilt > 0), seen, np.nan)
    np.testing.assert_allclose(s["range"], expected_range, rtol=1e-15, atol=0)


def test_slower_sensors_fill_their_rows_only_and_seeds_repeat():
    sensors = Sensors(
        seed=7, imu=Imu(rate=500.0, accelerometer=Accelerometer(noise_density=1e-3)),
        barometer=Barometer(rate=50.0, noise=0.1), gps=Gps(rate=10.0, position_noise=(1, 1, 2)),
    )  # fmt: skip
    first, again = _fly(sensors), _fly(sensors)
    s = first.sensors
    assert s["t"][1] - s["t"][0] == pytest.approx(0.002)  # rows at the fastest rate
    assert np.isfinite(s["accel_x"]).all()
    assert np.flatnonzero(np.isfinite(s["baro_z"]))[:3].tolist() == [0, 10, 20]
    assert np.flatnonzero(np.isfinite(s["gps_x"]))[:3].tolist() == [0, 50, 100]
    assert "mag_x" not in s and "mocap_x" not in s
    for name in s:
        np.testing.assert_array_equal(again.sensors[name], s[name])
    other = _fly(dataclasses.replace(sensors, seed=8)).sensors
    assert not np.array_equal(other["accel_x"], s["accel_x"])
    # The noise does not reach the flight: the controllers still fly on the truth.
    np.testing.assert_array_equal(first.states, _fly(Sensors()).states)


def test_a_flight_without_sensors_has_none():
    assert _fly(Sensors()).sensors is None


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: Sensors(imu=Imu(rate=300.0)), "sensors.imu.rate"),
        (lambda: Sensors(gps=Gps(rate=7.0)), "sensors.gps.rate"),
    ],
)
def test_a_rate_that_is_not_whole_steps_is_refused_naming_it(make, key):
    with pytest.raises(ValueError, match=f"^{key}: .*whole number of plant steps"):
        _fly(make())


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: Gyroscope(noise_density=-1.0), "sensors.imu.gyroscope.noise_density"),
        (lambda: Barometer(noise=float("nan")), "sensors.barometer.noise"),
        (lambda: MotionCapture(dropout=1.0), "sensors.mocap.dropout"),
        (lambda: Rangefinder(min_range=5.0, max_range=4.0), "sensors.rangefinder.max_range"),
    ],
)
def test_bad_sensor_parameters_are_refused_naming_the_key(make, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        make()


# --- The noise, against its definitions, by the Allan deviation -------------------------
RATE = 100.0


def _adev(record, taus):
    """quadsim's overlapping Allan deviation and allantools' oadev at ``taus`` (s)."""
    ours = allan_deviation(record, RATE)
    (t2, theirs, _, _) = allantools.oadev(record, rate=RATE, data_type="freq", taus=taus)
    mine = np.interp(np.log(t2), np.log(ours.tau), ours.adev)
    return t2, mine, theirs


def test_white_noise_gives_the_noise_density_at_one_second():
    density = 0.014 * np.pi / 180  # the BMI088 gyroscope's (rad/s)/sqrt(Hz)
    imu = Imu(rate=RATE, gyroscope=Gyroscope(noise_density=density))
    record = stationary_imu(imu, 3600.0, seed=3)[:, 3:]
    for axis in range(3):
        taus, ours, theirs = _adev(record[:, axis], [0.1, 1.0, 10.0])
        np.testing.assert_allclose(ours, theirs, rtol=0.02)
        assert theirs[1] == pytest.approx(density, rel=0.05)
        slope = np.diff(np.log(theirs)) / np.diff(np.log(taus))
        np.testing.assert_allclose(slope, -0.5, atol=0.05)


def test_random_walk_rises_with_slope_one_half_at_its_coefficient():
    walk = 1e-4
    imu = Imu(rate=RATE, accelerometer=Accelerometer(random_walk=walk))
    record = stationary_imu(imu, 4 * 3600.0, seed=4)[:, :3] - np.array([0.0, 0.0, 9.81])
    taus, ours, theirs = _adev(record.mean(axis=1) * np.sqrt(3.0), [30.0, 100.0, 300.0])
    np.testing.assert_allclose(ours, theirs, rtol=0.02)
    # K sqrt(tau / 3) (IEEE 952 annex C), to the scatter of a few hours of data.
    np.testing.assert_allclose(theirs, walk * np.sqrt(taus / 3.0), rtol=0.25)
    slope = np.log(theirs[-1] / theirs[0]) / np.log(taus[-1] / taus[0])
    assert slope == pytest.approx(0.5, abs=0.15)


def test_bias_instability_is_the_floor_of_the_allan_deviation():
    floor, correlation = 2e-4, 20.0
    imu = Imu(rate=RATE, gyroscope=Gyroscope(bias_instability=floor, bias_time=correlation))
    record = stationary_imu(imu, 4 * 3600.0, seed=5)[:, 3:]
    # The Gauss-Markov term's Allan deviation peaks at 0.664 B (IEEE 952's floor of a bias
    # instability B) near tau = 1.89 T_c: averaged over three axes, within the scatter.
    peaks = []
    for axis in range(3):
        _, ours, theirs = _adev(record[:, axis], [1.89 * correlation])
        np.testing.assert_allclose(ours, theirs, rtol=0.02)
        peaks.append(theirs[0])
    assert np.mean(peaks) == pytest.approx(np.sqrt(2 * np.log(2) / np.pi) * floor, rel=0.08)
    assert pytest.approx(0.6174, abs=1e-4) == GM_PEAK


# --- The run folder -----------------------------------------------------------------------
SCENARIO = """
name = "sensed"
[simulation]
duration = 1.0
[sensors]
seed = 2
[sensors.imu]
rate = 500.0
[sensors.imu.gyroscope]
noise_density = 1e-3
[sensors.barometer]
rate = 100.0
noise = 0.1
"""


def test_quadsim_run_writes_sensors_csv_and_its_figure_and_quadsim_allan_reads_it(tmp_path):
    scenario = tmp_path / "sensed.toml"
    scenario.write_text(SCENARIO)
    out = tmp_path / "run"
    completed = run_cli("run", str(scenario), "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    assert (out / "sensors.png").is_file()
    header = (out / "sensors.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z", "baro_z"]
    table = np.genfromtxt(out / "sensors.csv", delimiter=",", skip_header=1)
    direct = load_scenario(scenario).simulate().sensors
    # Written in the shortest round-trip form: read back bit for bit, nan included.
    for i, name in enumerate(header):
        np.testing.assert_array_equal(table[:, i], direct[name])
    # The barometer's rows between its samples are left out: its record is at 100 Hz.
    record = read_sensor_record(out, "baro_z")
    assert record.path.name == "sensors.csv" and record.rate == pytest.approx(100.0)
    assert read_sensor_record(out, "gyro_x").rate == pytest.approx(500.0)
    allan = run_cli("allan", str(out), "--column", "gyro_x", "--unit", "rad/s")
    assert allan.returncode == 0, allan.stderr
    assert "noise_density" in allan.stdout


def test_a_rate_in_a_scenario_file_that_is_not_whole_steps_exits_2_naming_the_key(tmp_path):
    scenario = tmp_path / "bad.toml"
    scenario.write_text(SCENARIO.replace("rate = 100.0", "rate = 300.0"))
    completed = run_cli("run", str(scenario), "--out", str(tmp_path / "run"))
    assert completed.returncode == 2
    lines = stderr_lines(completed)
    assert len(lines) == 1 and "sensors.barometer.rate" in lines[0], completed.stderr
    assert "Traceback" not in completed.stderr
