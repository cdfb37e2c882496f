"""Flying on an attitude filter (`[estimator] type = "mahony"` or `"mekf"`).

- The loop runs the library's filter on the flight's own readings: stepping
  :func:`~quadsim.control.estimation.mahony.mahony_update_field` and the MEKF's predict and
  corrections over the logged sensor samples, in the order docs/estimation.md gives, yields
  the logged estimate to rounding.
- The controllers fly on the estimated attitude and on the true position: the flight differs
  from the truth-fed one by about the attitude error, and its position estimate is not one.
- Batched flights give their single flights' estimation metrics, computed in the loop, as
  the numpy metrics of the single flight's log; the flights are bit for bit the same.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim import load_scenario
from quadsim.analysis.consistency import estimation_metrics
from quadsim.control.estimation import mekf
from quadsim.control.estimation.mahony import mahony_update_field
from quadsim.control.estimation.parameters import MahonyGains, MekfNoise
from quadsim.io.scenario_file import ScenarioFileError
from quadsim.sim.batch import fly_batch

HOVER = """
name = "hover"
[vehicle]
preset = "crazyflie2"
[controller]
type = "cascade"
rate = 500.0
[trajectory]
type = "waypoints"
times = [0.0, 1.0]
points = [[0.0, 0.0, 1.0], [0.2, 0.0, 1.2]]
[initial]
position = [0.0, 0.0, 1.0]
[simulation]
duration = 1.5
[sensors]
seed = {seed}
[sensors.imu]
rate = 500.0
[sensors.imu.gyroscope]
turn_on_bias = 0.005
{magnetometer}
[estimator]
type = "{estimator}"
initial_attitude_std = 0.02
mahony_kp = 2.0
mahony_ki = 0.2
gravity_std = 0.03
"""
MAGNETOMETER = """
[sensors.magnetometer]
rate = 100.0
noise = 0.5
"""
#: The estimator's declared values above, for the replay.
KP, KI, GRAVITY_STD, MAG_STD = 2.0, 0.2, 0.03, 0.5


def _spec(tmp_path, estimator, *, seed=1, magnetometer=MAGNETOMETER):
    path = tmp_path / f"{estimator}_{seed}.toml"
    path.write_text(HOVER.format(seed=seed, estimator=estimator, magnetometer=magnetometer))
    return load_scenario(path)


def _readings(result):
    s = result.sensors
    accel = np.column_stack([s[f"accel_{a}"] for a in "xyz"])
    gyro = np.column_stack([s[f"gyro_{a}"] for a in "xyz"])
    # None fitted: a magnetometer that never sampled.
    field = np.column_stack([s.get(f"mag_{a}", np.full(s["t"].size, np.nan)) for a in "xyz"])
    return accel, gyro, field


def _logged(result):
    est = result.estimate
    q = np.column_stack([est[f"q{c}_est"] for c in "wxyz"])
    bias = np.column_stack([est[f"gyro_bias_{a}"] for a in "xyz"])
    return q, bias


@pytest.mark.parametrize("magnetometer", [MAGNETOMETER, ""], ids=["with_mag", "no_mag"])
def test_the_loops_mahony_is_the_librarys_on_the_flights_readings(tmp_path, magnetometer):
    spec = _spec(tmp_path, "mahony", magnetometer=magnetometer)
    result = spec.simulate()
    assert result.success
    accel, gyro, field = _readings(result)
    logged_q, logged_bias = _logged(result)
    dt = 1.0 / 500.0
    reference = np.array(spec.options.sensors.magnetometer.field) if magnetometer else (
        np.zeros(3)
    )  # fmt: skip
    q, bias = logged_q[0].copy(), np.zeros(3)
    np.testing.assert_array_equal(logged_bias[0], 0.0)
    gains = MahonyGains(KP, KI)
    for j in range(1, len(logged_q)):
        # Step j uses the IMU's sample j - 1 and the magnetometer's at j, if it sampled.
        sample = field[j] if not math.isnan(field[j, 0]) else np.zeros(3)
        mahony_update_field(q, bias, gyro[j - 1], accel[j - 1], sample, reference, dt, gains)
        np.testing.assert_allclose(q, logged_q[j], rtol=0, atol=1e-12, err_msg=f"sample {j}")
        np.testing.assert_allclose(bias, logged_bias[j], rtol=0, atol=1e-12)
    # The estimate moved: the filter corrected a start 0.02 rad off and learnt a bias.
    assert np.abs(logged_bias[-1]).max() > 1e-3


def test_the_loops_mekf_is_the_librarys_on_the_flights_readings(tmp_path):
    spec = _spec(tmp_path, "mekf")
    result = spec.simulate()
    assert result.success
    accel, gyro, field = _readings(result)
    logged_q, logged_bias = _logged(result)
    est = result.estimate
    imu = spec.options.sensors.imu
    dt = 1.0 / imu.rate
    reference = np.array(spec.options.sensors.magnetometer.field)
    # The accelerometer direction's std: the declared one and its noise per sample over g.
    direction_std = math.hypot(
        GRAVITY_STD, imu.accelerometer.noise_density * math.sqrt(imu.rate) / 9.80665
    )
    # From the logged estimate at sample 0 (after its magnetometer correction): its attitude
    # covariance as logged, the bias's its logged deviations; the correction of an attitude
    # measurement leaves the cross terms of a diagonal start zero.
    state, P, work = mekf.mekf_arrays()
    state[:4], state[4:] = logged_q[0], logged_bias[0]
    for a in range(3):
        for b in range(a + 1):
            P[a, b] = P[b, a] = est[f"P_{6 + a}_{6 + b}"][0]
        P[3 + a, 3 + a] = est[f"gyro_bias_{'xyz'[a]}_std"][0] ** 2
    noise = _mekf_noise(spec)
    for j in range(1, len(logged_q)):
        # The accelerometer's last sample corrects at its own time, then the gyroscope's
        # predicts to t_j; the magnetometer's sample at t_j corrects last.
        mekf.mekf_correct_gravity(state, P, work, accel[j - 1], direction_std)
        mekf.mekf_predict(state, P, work, gyro[j - 1], dt, noise)
        if not math.isnan(field[j, 0]):
            mekf.mekf_correct_magnetometer(state, P, work, field[j], reference, MAG_STD)
        np.testing.assert_allclose(state[:4], logged_q[j], rtol=0, atol=1e-11, err_msg=f"{j}")
        np.testing.assert_allclose(state[4:], logged_bias[j], rtol=0, atol=1e-11)
        for a in range(3):
            assert P[a, a] == pytest.approx(est[f"P_{6 + a}_{6 + a}"][j], rel=1e-9)
            assert math.sqrt(P[3 + a, 3 + a]) == pytest.approx(
                est[f"gyro_bias_{'xyz'[a]}_std"][j], rel=1e-9
            )
    # What an attitude filter does not estimate is not logged as estimated.
    for name in ("x_est", "vx_est", "x_err", "P_0_0", "accel_bias_x", "accel_bias_x_std"):
        assert np.isnan(est[name]).all(), name


def _mekf_noise(spec):
    """The MEKF's process noise from the flight's gyroscope declaration, as docs/estimation.md
    gives it: N_g, and the walk of K_g and of the bias instability's Gauss-Markov bias,
    √(K² + 2 σ² / T_c) with σ = 0.664 B / GM_PEAK (test_estimator_loop checks that one)."""
    from quadsim.physics.sensor_config import BIAS_FLOOR
    from quadsim.physics.sensors import GM_PEAK

    gyro = spec.options.sensors.imu.gyroscope
    steady = BIAS_FLOOR * gyro.bias_instability / GM_PEAK
    return MekfNoise(
        gyro.noise_density, math.sqrt(gyro.random_walk**2 + 2.0 * steady**2 / gyro.bias_time)
    )


@pytest.mark.parametrize("estimator", ["mahony", "mekf"])
def test_the_controllers_fly_on_the_estimated_attitude(tmp_path, estimator):
    result = _spec(tmp_path, estimator).simulate()
    truth = load_scenario(
        _write(tmp_path, HOVER.format(seed=1, estimator="truth", magnetometer=MAGNETOMETER))
    ).simulate()
    metrics = estimation_metrics(result.estimate)
    # The attitude is estimated to about a degree; position and velocity are not estimated.
    assert 1e-4 < metrics.attitude_rms < 0.03, metrics
    assert math.isnan(metrics.position_rms) and math.isnan(metrics.velocity_rms)
    assert metrics.nees_dimension == (0 if estimator == "mahony" else 3)
    # The attitude error moves the flight by millimetres, not more.
    gap = np.abs(result["x"] - truth["x"]).max()
    assert 1e-5 < gap < 0.02, gap


def _write(tmp_path, text):
    path = tmp_path / "truth.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("estimator", ["mahony", "mekf", "eskf"])
def test_batches_score_the_estimate_as_the_single_flights_log(tmp_path, estimator):
    magnetometer = MAGNETOMETER
    if estimator == "eskf":
        magnetometer += "[sensors.mocap]\nrate = 100.0\nposition_noise = 0.001\n"
    specs = [_spec(tmp_path, estimator, seed=seed, magnetometer=magnetometer) for seed in (2, 3)]
    batch = fly_batch(specs, record_every=1, threads=2)
    for i, spec in enumerate(specs):
        single = spec.simulate()
        np.testing.assert_array_equal(batch.trajectories[i], single.states)
        metrics = estimation_metrics(single.estimate)
        for name, value in (
            ("estimate_position_rms", metrics.position_rms),
            ("estimate_velocity_rms", metrics.velocity_rms),
            ("estimate_attitude_rms", metrics.attitude_rms),
            ("estimate_nees_mean", metrics.nees_mean),
        ):
            got = batch.metrics[name][i]
            if math.isnan(value):
                assert math.isnan(got), name
            else:
                assert got == pytest.approx(value, rel=1e-9), name


def test_a_batch_on_the_truth_has_no_estimation_metrics(tmp_path):
    spec = load_scenario(_write(tmp_path, HOVER.format(seed=1, estimator="truth", magnetometer="")))
    batch = fly_batch([spec, spec])
    assert np.isnan(batch.metrics["estimate_attitude_rms"]).all()


def test_an_attitude_filter_needs_an_imu_but_no_position_source(tmp_path):
    text = HOVER.format(seed=1, estimator="mekf", magnetometer="")
    imu = "[sensors.imu]\nrate = 500.0\n[sensors.imu.gyroscope]\nturn_on_bias = 0.005\n"
    no_imu = text.replace(imu, "[sensors.barometer]\nrate = 50.0\n")
    with pytest.raises((ScenarioFileError, ValueError), match=r'"mekf" needs \[sensors.imu\]'):
        load_scenario(_write(tmp_path, no_imu)).simulate()
    # A GPS at a rate the IMU's does not divide is no concern of an attitude filter's.
    gps = text + "[sensors.gps]\nrate = 333.3333333333333\n"
    assert load_scenario(_write(tmp_path, gps)).simulate().success


@pytest.mark.parametrize(("estimator", "panels"), [("mahony", 1), ("mekf", 2)])
def test_the_figure_draws_what_the_filter_estimates(tmp_path, estimator, panels):
    from quadsim.report.estimate_figure import estimate_figure

    figure = estimate_figure(_spec(tmp_path, estimator).simulate())
    # The attitude's errors, and the NEES of its three errors for the MEKF (none for
    # Mahony's, which has no covariance): no empty panels of position and velocity.
    assert [ax.get_ylabel() for ax in figure.axes][:1] == ["attitude error (deg)"]
    assert len(figure.axes) == panels
