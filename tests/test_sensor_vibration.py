"""The accelerometer's vibration from the rotors (``[sensors.imu.accelerometer] vibration``).

Against expectations computed here from the vehicle's parameters and the logged flight,
independently of the model's code:

- in a hover (every other error off) the accelerometer's spectrum (numpy's FFT of the sensor
  log, a flat-top window) has its line at the rotors' frequency w_hover / 2π, w_hover² =
  m g / (4 b), with the configured amplitude per axis; sampled below twice that frequency,
  at its alias |f - k f_s|; the vibration averages out: the mean reading is unchanged;
- through a manoeuvre (the rotors' speeds changing through their lag) the reading minus the
  same flight's reading without vibration is a Σ_i (b w_i² / (m g)) sin θ_i, with the logged
  rotor speeds w_i and θ_i their running sum w_i Δt: the amplitude grows as w², the phase is
  the integral of the speed;
- with the seed's ideal actuator, the same with the speeds its inputs need, w² = M⁻¹ U;
- with zero vibration the readings are those without the key, bit for bit;
- batched flights on the estimate (the ESKF reads the vibrating accelerometer) are their
  single flights, bit for bit;
- a negative or NaN amplitude is refused naming the key.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.signal.windows import flattop

from quadsim import load_scenario, simulate
from quadsim.io.scenario_file import ScenarioFileError
from quadsim.physics.params import preset
from quadsim.physics.sensor_config import Accelerometer, Gyroscope, Imu
from quadsim.sim.batch import fly_batch
from quadsim.sim.options import ModelOptions, Sensors
from quadsim.sim.scenario import StepScenario

HOVER = """
name = "vibration"
[vehicle]
preset = "crazyflie2"
[controller]
type = "cascade"
rate = 500.0
[trajectory]
type = "waypoints"
times = [0.0, {move}]
points = [[0.0, 0.0, 1.0], [{x}, 0.0, {z}]]
[initial]
position = [0.0, 0.0, 1.0]
[simulation]
duration = {duration}
[sensors]
seed = {seed}
[sensors.imu]
rate = {rate}
[sensors.imu.gyroscope]
noise_density = 0.0
resolution = 0.0
range = 1e9
{gyro_vibration}
[sensors.imu.accelerometer]
noise_density = 0.0
resolution = 0.0
range = 1e9
{vibration}
{more}
"""
#: The amplitude of the line per axis (m/s², rad/s): different on each, to catch a swapped axis.
AMPLITUDE = (0.3, 0.2, 0.5)
GYRO_AMPLITUDE = (0.02, 0.03, 0.01)
ESKF = """
[sensors.mocap]
rate = 100.0
position_noise = 0.001
attitude_noise = 0.003
[estimator]
type = "eskf"
"""


def _spec(tmp_path, *, vibration=AMPLITUDE, gyro=GYRO_AMPLITUDE, rate=1000.0, duration=2.0,
          moving=False, more="", seed=1):  # fmt: skip
    """A Crazyflie hovering at 1 m (or moving 0.2 m over and up) with a noise-free IMU, its
    accelerometer's and gyroscope's vibration ``vibration`` and ``gyro`` (None: no key)."""
    text = HOVER.format(
        vibration="" if vibration is None else f"vibration = {list(vibration)}",
        gyro_vibration="" if gyro is None else f"vibration = {list(gyro)}",
        rate=rate, duration=duration, more=more, seed=seed,
        move=1.0 if moving else 10.0, x=0.2 if moving else 0.0, z=1.2 if moving else 1.0,
    )  # fmt: skip
    path = tmp_path / f"vibration_{abs(hash(text))}.toml"
    path.write_text(text)
    return load_scenario(path)


def _readings(result, name="accel") -> np.ndarray:
    """The triad ``name``'s readings (n, 3) at its samples."""
    s = result.sensors
    keep = np.isfinite(s[f"{name}_x"])
    return np.column_stack([s[f"{name}_x"], s[f"{name}_y"], s[f"{name}_z"]])[keep]


def _expected(w_sq, p, amplitude, gyro_amplitude, dt):
    """The accelerometer's and the gyroscope's vibration (m/s², rad/s) from the rotors'
    squared speeds ``w_sq`` (n, 4) of the vehicle ``p`` at the IMU's samples ``dt`` apart:
    shares s_i = b w_i² / (m g), angles θ_i(j) = Σ_(l<j) w_i(l) Δt; the gyroscope, sampled
    before the controller sets the rotors, with the shares of the interval before (0 at first)."""
    share = p.thrust_factor * w_sq / (p.mass * p.g)
    angle = np.vstack([np.zeros(4), np.cumsum(np.sqrt(w_sq) * dt, axis=0)[:-1]])
    before = np.vstack([np.zeros(4), share[:-1]])
    accel = (share * np.sin(angle)).sum(axis=1)[:, None] * np.array(amplitude)
    gyro = (before * np.sin(angle)).sum(axis=1)[:, None] * np.array(gyro_amplitude)
    return accel, gyro, angle


def _hover_speed(spec) -> float:
    """w_hover (rad/s): four rotors of thrust b w² carry the weight m g."""
    p = spec.preset.vehicle
    return float(np.sqrt(p.mass * p.g / (4.0 * p.thrust_factor)))


def _line(record: np.ndarray, rate: float) -> tuple[float, float]:
    """The strongest line of ``record`` (its mean removed): its frequency (Hz, to the bin)
    and amplitude, by a flat-top window, whose gain is flat to 0.1 % across a bin."""
    window = flattop(record.size, sym=False)
    spectrum = np.abs(np.fft.rfft((record - record.mean()) * window)) * 2.0 / window.sum()
    peak = int(np.argmax(spectrum))
    return float(np.fft.rfftfreq(record.size, 1.0 / rate)[peak]), float(spectrum[peak])


@pytest.fixture(scope="module")
def hover(tmp_path_factory):
    """The hover with vibration at 1000 Hz and at 500 Hz, and without it at 1000 Hz."""
    tmp = tmp_path_factory.mktemp("vibration")
    spec = _spec(tmp)
    return {
        "spec": spec,
        "on": spec.simulate(),
        "alias": _spec(tmp, rate=500.0).simulate(),
        "off": _spec(tmp, vibration=None, gyro=None).simulate(),
    }


def test_the_spectrum_has_the_line_at_the_rotor_frequency_with_its_amplitude(hover):
    spec, on, off = hover["spec"], hover["on"], hover["off"]
    assert on.success
    # Truth-fed: the vibration changes the readings only, not the flight.
    np.testing.assert_array_equal(on.states, off.states)
    # The rotors turn at the hover speed throughout (the controller holds the hover).
    w = on.motor_speeds
    frequency = _hover_speed(spec) / (2.0 * np.pi)
    assert np.abs(w / _hover_speed(spec) - 1.0).max() < 1e-3
    accel = _readings(on)
    resolution = 1.0 / spec.scenario.duration
    gyro = _readings(on, "gyro")
    for record, amplitudes in ((accel, AMPLITUDE), (gyro, GYRO_AMPLITUDE)):
        for axis, amplitude in enumerate(amplitudes):
            f, a = _line(record[:, axis], 1000.0)
            assert abs(f - frequency) <= resolution, (axis, f, frequency)
            assert a == pytest.approx(amplitude, rel=0.02), axis
    # Vibration averages out: the mean reading is the one without it.
    for name, amplitudes in (("accel", AMPLITUDE), ("gyro", GYRO_AMPLITUDE)):
        shift = _readings(on, name).mean(axis=0) - _readings(off, name).mean(axis=0)
        assert np.all(np.abs(shift) < 1e-3 * np.array(amplitudes)), (name, shift)


def test_sampled_below_twice_its_frequency_the_line_is_at_its_alias(hover):
    spec, alias = hover["spec"], hover["alias"]
    rate = 500.0
    frequency = _hover_speed(spec) / (2.0 * np.pi)
    assert rate < 2.0 * frequency  # the line is above the Nyquist frequency
    expected = abs(frequency - rate * round(frequency / rate))
    for name, amplitudes in (("accel", AMPLITUDE), ("gyro", GYRO_AMPLITUDE)):
        record = _readings(alias, name)
        for axis, amplitude in enumerate(amplitudes):
            f, a = _line(record[:, axis], rate)
            assert abs(f - expected) <= 1.0 / spec.scenario.duration, (name, axis, f, expected)
            assert a == pytest.approx(amplitude, rel=0.02), (name, axis)


def test_through_a_manoeuvre_the_vibration_is_the_rotors_thrust_at_their_integrated_angle(
    tmp_path,
):
    on = _spec(tmp_path, moving=True).simulate()
    off = _spec(tmp_path, moving=True, vibration=None, gyro=None).simulate()
    assert on.success
    np.testing.assert_array_equal(on.states, off.states)
    p = _spec(tmp_path, moving=True).preset.vehicle
    w = on.motor_speeds  # logged at every plant step, the IMU's samples (1000 Hz)
    # The speeds change (the lag follows the manoeuvre's commands).
    assert (w.max(axis=0) - w.min(axis=0)).min() > 50.0
    accel, gyro, angle = _expected(w**2, p, AMPLITUDE, GYRO_AMPLITUDE, 1.0 / 1000.0)
    np.testing.assert_allclose(_readings(on) - _readings(off), accel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_readings(on, "gyro") - _readings(off, "gyro"), gyro, rtol=0,
                               atol=1e-12)  # fmt: skip
    # The phase is the speed's integral, not the speed times the time: they differ here.
    assert np.abs(np.sin(angle) - np.sin(w * on.t[:, None])).max() > 0.5


def test_with_the_ideal_actuator_the_speeds_are_those_its_inputs_need():
    # The seed's manoeuvre (its ideal actuator): the speeds are w_i² = (M⁻¹ U)_i, which the
    # log holds as the requested squares, negative ones taken as 0.
    def fly(vibration, gyro):
        imu = Imu(rate=1000.0, accelerometer=Accelerometer(vibration=vibration),
                  gyroscope=Gyroscope(vibration=gyro))  # fmt: skip
        options = ModelOptions(sensors=Sensors(imu=imu))
        return simulate(scenario=StepScenario(duration=3.0, dt=0.001), options=options)

    on, off = fly(AMPLITUDE, GYRO_AMPLITUDE), fly((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert on.success
    squares = np.maximum(on.motor_speed_sq, 0.0)
    assert (squares.max(axis=0) - squares.min(axis=0)).min() > 0.1 * squares.max()
    assert (on.motor_speed_sq < 0.0).any()  # the step asks for more than a rotor can give
    p = preset("script").vehicle
    accel, gyro, _ = _expected(squares, p, AMPLITUDE, GYRO_AMPLITUDE, 0.001)
    np.testing.assert_allclose(_readings(on) - _readings(off), accel, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_readings(on, "gyro") - _readings(off, "gyro"), gyro, rtol=0,
                               atol=1e-12)  # fmt: skip


def test_zero_vibration_reads_as_without_it_bit_for_bit(hover, tmp_path):
    zero = _spec(tmp_path, vibration=(0.0, 0.0, 0.0), gyro=(0.0, 0.0, 0.0)).simulate()
    for name, column in hover["off"].sensors.items():
        # As integers: a -0.0 turned to 0.0 would differ.
        assert np.array_equal(zero.sensors[name].view(np.int64), column.view(np.int64)), name


def test_batched_flights_on_the_estimate_with_vibration_are_their_single_flights(tmp_path):
    specs = [_spec(tmp_path, rate=500.0, duration=1.0, more=ESKF, seed=seed) for seed in (3, 4)]
    batch = fly_batch(specs, record_every=1, threads=2)
    for i, spec in enumerate(specs):
        np.testing.assert_array_equal(batch.trajectories[i], spec.simulate().states)
    # The estimator reads the vibrating accelerometer: the flight differs without it.
    quiet = _spec(tmp_path, rate=500.0, duration=1.0, more=ESKF, seed=3, vibration=None,
                  gyro=None)  # fmt: skip
    assert not np.array_equal(batch.trajectories[0], quiet.simulate().states)


@pytest.mark.parametrize(
    ("vibration", "message"),
    [
        ((-0.1, 0.0, 0.0), r"sensors\.imu\.accelerometer\.vibration\.x must be non-negative"),
        ((0.0, float("nan"), 0.0), r"sensors\.imu\.accelerometer\.vibration\.y must not be NaN"),
    ],
)
def test_a_negative_or_nan_amplitude_is_refused_naming_the_key(vibration, message):
    with pytest.raises(ValueError, match=message):
        Accelerometer(vibration=vibration)
    with pytest.raises(ValueError, match=message.replace("accelerometer", "gyroscope")):
        Gyroscope(vibration=vibration)


def test_a_negative_amplitude_in_a_scenario_file_is_refused_naming_the_key(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"sensors\.imu\.accelerometer\.vibration"):
        _spec(tmp_path, vibration=(0.0, 0.0, -1.0))


@pytest.mark.parametrize(("triad", "unit"), [(Accelerometer, "m/s²"), (Gyroscope, "rad/s")])
def test_the_vibration_is_declared_once_with_its_unit(triad, unit):
    field = {f.name: f for f in dataclasses.fields(triad)}["vibration"]
    key = field.metadata["quadsim"].key
    assert key["unit"] == unit and key["kind"] == "vector" and key["low"] == 0.0
    assert triad().vibration == (0.0, 0.0, 0.0)
