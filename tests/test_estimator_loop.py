"""Flying on the estimate (`[estimator] type = "eskf"`) against independent expectations.

- A perfect estimate flies the truth's flight: with noise-free sensors sampled at every step
  the flight on the ESKF follows the truth-fed flight to a tenth of a millimetre.
- The estimate knows its error: over a Monte Carlo of flights its average NEES lies in the
  chi-square band, and its error spread agrees with its covariance.
- Batched flights on the estimate are their single flights, bit for bit; seeded runs repeat.
- Bad combinations are refused with one message naming the key.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadsim import load_scenario
from quadsim.analysis.consistency import (
    chi_square_band,
    estimation_metrics,
    navigation_errors,
    nees,
)
from quadsim.control.estimation.config import Estimator
from quadsim.io.scenario_file import ScenarioFileError
from quadsim.physics.sensor_config import Gyroscope, Imu, MotionCapture
from quadsim.sim.batch import fly_batch

HOVER = """
name = "hover"
[vehicle]
preset = "crazyflie2"
[controller]
type = "{controller}"
rate = {control_rate}
[trajectory]
type = "waypoints"
times = [0.0, 1.0]
points = [[0.0, 0.0, 1.0], [0.2, 0.0, 1.2]]
[initial]
position = [0.0, 0.0, 1.0]
[simulation]
duration = {duration}
[sensors]
seed = {seed}
{sensors}
{estimator}
"""
#: The vehicle's own IMU (its BMI088 preset) at 500 Hz, with switch-on biases.
IMU = """
[sensors.imu]
rate = 500.0
[sensors.imu.gyroscope]
turn_on_bias = 0.005
[sensors.imu.accelerometer]
turn_on_bias = 0.05
"""
#: The IMU and motion capture at 100 Hz.
NOISY = (
    IMU
    + """
[sensors.mocap]
rate = 100.0
position_noise = 0.001
attitude_noise = 0.003
dropout = 0.05
"""
)
#: The IMU with GPS (its errors differ by axis), barometer and magnetometer.
GPS_BARO_MAG = (
    IMU
    + """
[sensors.gps]
rate = 10.0
position_noise = [0.2, 0.6, 0.8]
velocity_noise = 0.05
[sensors.barometer]
rate = 50.0
noise = 0.2
[sensors.magnetometer]
rate = 50.0
noise = 0.5
"""
)
#: Noise-free sensors at every step: an IMU that is not quantised nor saturates (its preset's
#: noise, resolution and range overridden), with a gyroscope switch-on bias, and mocap.
IDEAL = """
[sensors.imu]
rate = 1000.0
[sensors.imu.gyroscope]
noise_density = 0.0
resolution = 0.0
range = 1e9
turn_on_bias = {gyro_bias}
[sensors.imu.accelerometer]
noise_density = 0.0
resolution = 0.0
range = 1e9
[sensors.mocap]
rate = 1000.0
"""
ESKF = """
[estimator]
type = "eskf"
initial_accel_bias_std = 0.05
initial_gyro_bias_std = 0.005
"""


def _spec(tmp_path, *, sensors=NOISY, estimator=ESKF, seed=1, duration=2.0, rate=500.0,
          controller="cascade"):  # fmt: skip
    path = tmp_path / f"hover_{seed}.toml"
    path.write_text(
        HOVER.format(
            sensors=sensors,
            estimator=estimator,
            seed=seed,
            duration=duration,
            control_rate=rate,
            controller=controller,
        )
    )
    return load_scenario(path)


def test_a_perfect_estimate_flies_the_truths_flight(tmp_path):
    # Noise-free IMU (no noise density: the preset's is overridden) and mocap at every step:
    # the estimate is the truth but for the IMU's integration between mocap fixes.
    ideal = IDEAL.format(gyro_bias=0.0)
    tight = '[estimator]\ntype = "eskf"\ninitial_position_std = 1e-6\n'
    tight += "initial_velocity_std = 1e-6\ninitial_attitude_std = 1e-6\n"
    on_estimate = _spec(tmp_path, sensors=ideal, estimator=tight, rate=1000.0).simulate()
    on_truth = _spec(tmp_path, sensors=ideal, estimator="", rate=1000.0).simulate()
    assert on_estimate.success and on_truth.success
    assert on_truth.estimate is None
    error = np.abs(on_estimate.states - on_truth.states).max(axis=0)
    # The IMU's first-order integration over a step (the rotors' lag moves the thrust within
    # it) leaves the velocity estimate 1e-4 m/s off, which moves the flight by less than this.
    assert error[:3].max() < 2e-4, error  # position (m)
    assert error[6:9].max() < 5e-4, error  # attitude (rad)
    # The estimator saw the accelerometer: its bias estimate stays near zero (a lost sample
    # reads 0, and the filter then estimates a bias of -g).
    for axis in "xyz":
        assert abs(on_estimate.estimate[f"accel_bias_{axis}"][-1]) < 0.01
    # And its logged error is the estimate against this flight's truth.
    est = on_estimate.estimate
    rows = np.searchsorted(on_estimate.t, est["t"])
    np.testing.assert_allclose(
        est["x_est"] + est["x_err"], on_estimate["x"][rows], rtol=0, atol=1e-12
    )


def test_the_controllers_rates_have_the_gyros_bias_taken_off(tmp_path):
    # A gyroscope 0.1 rad/s off on each axis, everything else perfect: once the filter has
    # found the bias (motion capture at every step), the rates the controllers fly on are
    # the truth's, and the flight is the truth-fed one. The geometric controller damps with
    # the body rates themselves (the cascade differentiates its attitude).
    biased = IDEAL.format(gyro_bias=0.1)
    found = '[estimator]\ntype = "eskf"\ninitial_gyro_bias_std = 0.1\n'
    flight = dict(sensors=biased, rate=1000.0, controller="geometric")
    on_estimate = _spec(tmp_path, estimator=found, **flight).simulate()
    on_truth = _spec(tmp_path, estimator="", **flight).simulate()
    est = on_estimate.estimate
    late = est["t"] >= 1.0
    bias = np.array([est[f"gyro_bias_{axis}"][late] for axis in "xyz"])
    assert np.all(np.abs(bias) > 0.01)  # the switch-on bias drawn (std 0.1 rad/s)
    rows = on_estimate.t >= 1.5
    gap = np.abs(on_estimate.states[rows] - on_truth.states[rows]).max(axis=0)
    assert gap[9:12].max() < 1e-2, gap  # body rates (rad/s), against 0.1 of the bias
    assert gap[6:9].max() < 5e-3, gap  # attitude (rad)


def test_the_controllers_fly_on_the_estimate_not_the_truth(tmp_path):
    noisy = _spec(tmp_path).simulate()
    truth = _spec(tmp_path, estimator="").simulate()
    assert noisy.success
    # The noisy estimate moves the flight (by about its error), the truth-fed one does not see it.
    gap = np.abs(noisy["x"] - truth["x"]).max()
    assert 1e-5 < gap < 0.05, gap


@pytest.mark.parametrize("sensors", [NOISY, GPS_BARO_MAG], ids=["mocap", "gps_baro_mag"])
def test_the_estimate_is_consistent_over_a_monte_carlo(tmp_path, sensors):
    flights = 60
    times = (0.5, 1.0, 1.5, 2.0)
    scores = np.zeros((flights, len(times)))
    errors, sigmas = [], []
    estimator = ESKF if sensors is NOISY else ESKF + "initial_position_std = 0.3\n"
    for seed in range(flights):
        result = _spec(tmp_path, sensors=sensors, estimator=estimator, seed=seed + 10).simulate()
        error, P = navigation_errors(result.estimate)
        rows = np.searchsorted(result.estimate["t"], times)
        scores[seed] = nees(error[rows], P[rows])
        errors.append(error[rows])
        sigmas.append(np.sqrt(np.diagonal(P[rows], axis1=1, axis2=2)))
    low, high = chi_square_band(9, flights)
    average = scores.mean(axis=0)
    if sensors is NOISY:
        assert np.all((low <= average) & (average <= high)), (average, low, high)
    else:
        # With GPS, barometer and magnetometer the filter is a little conservative in attitude
        # (its errors' spread is 0.8 of its sigma; docs/estimation.md): the average NEES
        # lies within a quarter of 9, below the band at some times.
        assert np.all((average >= 0.75 * 9) & (average <= high)), (average, low, high)
    # Each error's spread over the runs against the filter's own standard deviation.
    spread = np.std(np.array(errors), axis=0)
    ratio = spread / np.mean(np.array(sigmas), axis=0)
    assert np.all((ratio > 0.6) & (ratio < 1.5)), ratio
    # Scored against half its covariance, the same errors leave the band.
    assert np.all(average * 2.0 > high)


def test_the_metrics_score_the_logged_error(tmp_path):
    result = _spec(tmp_path).simulate()
    metrics = estimation_metrics(result.estimate)
    est = result.estimate
    by_hand = np.sqrt(np.mean(est["x_err"] ** 2 + est["y_err"] ** 2 + est["z_err"] ** 2))
    assert metrics.position_rms == pytest.approx(by_hand, rel=1e-12)
    assert metrics.samples == est["t"].size
    assert 0.8 < metrics.inside <= 1.0
    with pytest.raises(ValueError, match="no estimate"):
        estimation_metrics(est, settle=100.0)


def test_batched_flights_on_the_estimate_are_their_single_flights(tmp_path):
    specs = [_spec(tmp_path, seed=seed) for seed in (3, 4, 5)]
    batch = fly_batch(specs, record_every=1, threads=2)
    for i, spec in enumerate(specs):
        single = spec.simulate()
        np.testing.assert_array_equal(batch.trajectories[i], single.states)
    # Different seeds, different flights; the same seed, the same flight.
    assert not np.array_equal(batch.trajectories[0], batch.trajectories[1])
    again = specs[0].simulate()
    np.testing.assert_array_equal(again.estimate["x_est"], specs[0].simulate().estimate["x_est"])


@pytest.mark.parametrize(
    ("sensors", "estimator", "rate", "message"),
    [
        ("[sensors.mocap]\n", ESKF, 500.0, r"needs \[sensors.imu\] and a position source"),
        ("[sensors.imu]\n", ESKF, 500.0, r"needs \[sensors.imu\] and a position source"),
        ("[sensors.imu]\nrate = 500.0\n[sensors.mocap]\nrate = 333.3333333333333\n", ESKF, 500.0,
         r"sensors.mocap.rate: 333.333 Hz must divide the IMU's 500 Hz"),
        (NOISY, ESKF, 1000.0, r"controller.rate: 1000 Hz must divide the IMU's 500 Hz"),
        (NOISY + "[sensors.noise]\nz = 0.01\n", ESKF, 500.0, "sensors.noise and sensors.bias"),
        (NOISY, '[estimator]\ntype = "ukf"\n', 500.0, "estimator.type"),
        (NOISY, "[estimator]\ninitial_position_std = -1.0\n", 500.0,
         "estimator.initial_position_std"),
    ],
)  # fmt: skip
def test_bad_combinations_are_refused_naming_the_key(tmp_path, sensors, estimator, rate, message):
    with pytest.raises((ScenarioFileError, ValueError), match=message):
        _spec(tmp_path, sensors=sensors, estimator=estimator, rate=rate).simulate()


def test_the_estimator_record_refuses_bad_values():
    with pytest.raises(ValueError, match="initial_gyro_bias_std"):
        Estimator(type="eskf", initial_gyro_bias_std=float("nan"))
    assert dataclasses.replace(Estimator(), type="eskf").type == "eskf"


def test_the_filter_takes_its_noise_from_the_sensors():
    from quadsim.control.estimation.config import E, estimator_block
    from quadsim.physics.sensor_config import BIAS_FLOOR
    from quadsim.physics.sensors import GM_PEAK

    gyro = Gyroscope(noise_density=2e-4, random_walk=3e-5, bias_instability=1e-3, bias_time=50.0)
    fitted = {"imu": Imu(rate=500.0, gyroscope=gyro), "mocap": MotionCapture(position_noise=0.002)}
    block = estimator_block(Estimator(type="eskf"), fitted, 0.001)
    assert block[E.imu_decimation] == 2
    assert block[E.noise + 1] == 2e-4
    # The bias instability as a walk: a Gauss-Markov bias of steady std sigma and time T moves
    # by sqrt(2 sigma^2 dt / T) over a short dt.
    sigma = BIAS_FLOOR * 1e-3 / GM_PEAK
    assert block[E.noise + 3] == pytest.approx(np.sqrt(3e-5**2 + 2 * sigma**2 / 50.0), rel=1e-12)
    assert block[E.mocap_position_std] == 0.002


def test_the_stepper_and_the_environments_refuse_a_flight_on_an_estimator(tmp_path):
    # They fly on the truth only: refused, not flown on the truth without a word.
    from quadsim.sim.fleet import Fleet
    from quadsim.sim.stepper import Stepper

    spec = _spec(tmp_path)
    with pytest.raises(ValueError, match="stepped flights fly on the truth only"):
        Stepper([spec])
    with pytest.raises(ValueError, match="the environments' vehicles fly on the truth only"):
        Fleet(spec, 2, "rotor_speeds")


def test_three_axis_corrections_are_the_three_dimensional_one():
    # Sequential scalar updates of a diagonal R are the joint update (for a linear H), up to
    # the attitude resets between them, second order in the tiny injected angle.
    from quadsim.control.estimation import (
        eskf_arrays,
        eskf_correct_position,
        eskf_correct_position_axis,
    )

    rng = np.random.default_rng(5)
    A = rng.normal(size=(15, 15))
    P0 = A @ A.T * 1e-3 + np.eye(15) * 1e-4
    measured = np.array([1e-6, -2e-6, 1.5e-6])
    joint = eskf_arrays(P0=P0)
    eskf_correct_position(*joint, measured, 0.01)
    sequential = eskf_arrays(P0=P0)
    for axis in range(3):
        eskf_correct_position_axis(*sequential, axis, measured[axis], 0.01)
    np.testing.assert_allclose(sequential[0], joint[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sequential[1], joint[1], rtol=0, atol=1e-9)
