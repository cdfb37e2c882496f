"""What the controllers fly on: the estimator's record, declared once, and its kernel block.

A scenario's ``[estimator]`` table is :class:`Estimator`. ``type = "truth"`` (the default)
feeds every controller the true state, as the seed's flights do; ``type = "eskf"`` feeds it
the error-state EKF's estimate (:mod:`quadsim.control.estimation.eskf`), which predicts with
the IMU and corrects with the aiding sensors the vehicle carries, each at its rate. The
attitude filters, ``"mahony"`` (:mod:`~quadsim.control.estimation.mahony`) and ``"mekf"``
(:mod:`~quadsim.control.estimation.mekf`), estimate the attitude and the gyroscope's bias
from the IMU and the magnetometer if fitted; with them the controllers fly on the estimated
attitude and body rates, and on the true position and velocity, which no attitude filter
estimates. A filter knows its sensors by their declarations: its process noise is the IMU's
noise densities and bias random walks, each measurement's standard deviation that sensor's
noise (:func:`estimator_block`, which derives them once, before the flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from quadsim._util.declare import Declared, param
from quadsim.physics.sensor_config import BIAS_FLOOR


class EstimatorRecord(NamedTuple):
    """An estimator the loop can fly on (``estimator.type``)."""

    name: str  #: its name in files and options
    code: int  #: the loop's code (:data:`E_TYPE` of the block)
    summary: str  #: one line for the docs


#: Every estimator, one record each.
ESTIMATORS = (
    EstimatorRecord("truth", 0, "the true state (the seed's flights): no estimator"),
    EstimatorRecord(
        "eskf",
        1,
        "error-state EKF of position, velocity, attitude and IMU biases (Solà 2017): the IMU "
        "predicts; GPS or motion capture, barometer and magnetometer correct",
    ),
    EstimatorRecord(
        "mahony",
        2,
        "Mahony's complementary filter of attitude and gyroscope bias (Mahony et al. 2008) "
        "from the accelerometer and the magnetometer if fitted; position and velocity true",
    ),
    EstimatorRecord(
        "mekf",
        3,
        "multiplicative EKF of attitude and gyroscope bias (Markley 2003): the gyroscope "
        "predicts, the accelerometer's direction and the magnetometer if fitted correct; "
        "position and velocity true",
    ),
)
ESTIMATOR_CODES = {record.name: record.code for record in ESTIMATORS}
ESTIMATOR_ESKF = ESTIMATOR_CODES["eskf"]
ESTIMATOR_MAHONY = ESTIMATOR_CODES["mahony"]
ESTIMATOR_MEKF = ESTIMATOR_CODES["mekf"]
#: Standard gravity (m/s²): the accelerometer's noise as a direction is its noise over g.
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Estimator(Declared):
    """What the controllers fly on, and the estimator's initial uncertainty.

    Parameters
    ----------
    type : {"truth", "eskf", "mahony", "mekf"}
        The true state, or an estimator's estimate (:data:`ESTIMATORS`).
    initial_position_std, initial_velocity_std, initial_attitude_std : float
        Standard deviations of the initial estimate's error (m, m/s, rad per axis): the
        estimate starts at the truth plus an error drawn from them, and its covariance
        starts at their squares (the attitude filters use the attitude's alone).
    initial_accel_bias_std, initial_gyro_bias_std : float
        Standard deviations of the IMU's biases at the start (m/s², rad/s): the bias
        estimates start at zero with these.
    mahony_kp, mahony_ki : float
        The Mahony filter's proportional (1/s) and integral (1/s²) gains, k_P and k_I of
        Mahony et al. (2008), eq. (32).
    gravity_std : float
        What the MEKF allows the accelerometer's direction to differ from the Earth's up by
        the vehicle's own acceleration (dimensionless, per component of the unit vector);
        the accelerometer's noise over g adds to it.
    """

    prefix: ClassVar[str] = "estimator"
    doc: ClassVar[str] = (
        "what the controllers fly on: the truth, or an estimate from the onboard sensors "
        "(docs/estimation.md)"
    )

    type: str = param(
        "truth", kind="choice", choices=tuple(record.name for record in ESTIMATORS),
        doc="`truth`: the controllers see the true state. `eskf`: they fly on the error-state "
        "EKF's estimate from `[sensors.imu]` and a position source (`[sensors.gps]` or "
        "`[sensors.mocap]`), with `[sensors.barometer]` and `[sensors.magnetometer]` if fitted. "
        "`mahony`, `mekf`: on an attitude filter's attitude and rates from `[sensors.imu]` (and "
        "`[sensors.magnetometer]` if fitted), and on the true position and velocity",
        library="estimator.type",
    )  # fmt: skip
    initial_position_std: float = param(
        0.01, unit="m", positive=True, doc="std of the initial position error, per axis"
    )
    initial_velocity_std: float = param(
        0.01, unit="m/s", positive=True, doc="std of the initial velocity error, per axis"
    )
    initial_attitude_std: float = param(
        0.01, unit="rad", positive=True, doc="std of the initial attitude error, per axis"
    )
    initial_accel_bias_std: float = param(
        0.05, unit="m/s²", positive=True,
        doc="std of the accelerometer's bias at the start (its estimate starts at 0)",
    )  # fmt: skip
    initial_gyro_bias_std: float = param(
        0.005, unit="rad/s", positive=True,
        doc="std of the gyroscope's bias at the start (its estimate starts at 0)",
    )  # fmt: skip
    mahony_kp: float = param(
        1.0, unit="1/s", nonnegative=True,
        doc="`mahony`: proportional gain k_P on the attitude error (Mahony et al. 2008, eq. 32)",
    )  # fmt: skip
    mahony_ki: float = param(
        0.3, unit="1/s²", nonnegative=True,
        doc="`mahony`: integral gain k_I of the gyroscope bias estimate",
    )  # fmt: skip
    gravity_std: float = param(
        0.02, nonnegative=True,
        doc="`mekf`: std of the accelerometer's direction as a measurement of the Earth's up "
        "that the vehicle's own acceleration adds, per component (the accelerometer's noise "
        "over g adds to it)",
    )  # fmt: skip


# --- The estimator's block: what the loop reads, derived once ------------------------------
#: A measurement declared noise-free is trusted to this standard deviation (its unit): the
#: innovation covariance stays positive definite.
STD_FLOOR = 1e-6


class _Offsets(NamedTuple):
    type: int
    imu_decimation: int  #: plant steps per IMU sample
    initial_std: int  #: 5: position, velocity, attitude, accelerometer bias, gyroscope bias
    noise: int  #: 4: EskfNoise's fields
    gps_position_std: int  #: 3, per Earth axis
    gps_velocity_std: int
    baro_std: int
    mag_std: int
    mocap_position_std: int
    mocap_attitude_std: int
    field: int  #: 3: the magnetometer's reference field (µT, Earth frame)
    gains: int  #: 2: the Mahony filter's k_P, k_I
    gravity_std: int  #: the MEKF's accelerometer direction std
    size: int


def _offsets() -> _Offsets:
    widths = dict(initial_std=5, noise=4, gps_position_std=3, field=3, gains=2)
    at, start = {}, 0
    for name in _Offsets._fields[:-1]:
        at[name] = start
        start += widths.get(name, 1)
    return _Offsets(**at, size=start)


#: Offsets in the estimator's block (FlightInputs.estimator_block).
E = _offsets()


def _bias_walk(triad) -> float:
    """The random walk (unit/√s) an ESKF gives a triad's bias: its declared random walk K,
    and its bias instability's Gauss–Markov bias as a walk, 2 σ² / T_c (the increment
    variance of that process over Δt ≪ T_c), σ = 0.664 B / GM_PEAK its steady std."""
    from quadsim.physics.sensors import GM_PEAK

    steady = BIAS_FLOOR * triad.bias_instability / GM_PEAK
    return math.sqrt(triad.random_walk**2 + 2.0 * steady**2 / triad.bias_time)


def _std(value: float) -> float:
    return max(float(value), STD_FLOOR)


def estimator_block(estimator: Estimator, fitted: dict, dt: float) -> np.ndarray:
    """The loop's block of ``estimator`` for the sensors ``fitted`` (key -> record) at plant
    step ``dt`` (s): the noise the filter assumes, from those sensors' declarations.

    Raises
    ------
    ValueError
        For an estimator without an IMU, an ESKF without a position source, or an aiding
        sensor whose rate does not divide the IMU's (the filter corrects at IMU samples);
        the message names the key.
    """
    block = np.zeros(E.size)
    if estimator.type == "truth":
        return block
    imu = fitted.get("imu")
    if estimator.type == "eskf" and (imu is None or not ({"gps", "mocap"} & set(fitted))):
        raise ValueError(
            f'estimator.type: "{estimator.type}" needs [sensors.imu] and a position source, '
            "[sensors.gps] or [sensors.mocap]"
        )
    if imu is None:
        raise ValueError(f'estimator.type: "{estimator.type}" needs [sensors.imu]')
    imu_steps = round(1.0 / (imu.rate * dt))
    # The sensors it corrects with: the attitude filters read the magnetometer alone.
    aiding = ("barometer", "magnetometer", "gps", "mocap") if estimator.type == "eskf" else (
        "magnetometer",
    )  # fmt: skip
    for name in aiding:
        if name in fitted and round(1.0 / (fitted[name].rate * dt)) % imu_steps:
            raise ValueError(
                f"sensors.{name}.rate: {fitted[name].rate:g} Hz must divide the IMU's "
                f"{imu.rate:g} Hz (the estimator corrects at IMU samples)"
            )
    block[E.type] = ESTIMATOR_CODES[estimator.type]
    block[E.imu_decimation] = imu_steps
    block[E.initial_std : E.initial_std + 5] = (
        estimator.initial_position_std, estimator.initial_velocity_std,
        estimator.initial_attitude_std, estimator.initial_accel_bias_std,
        estimator.initial_gyro_bias_std,
    )  # fmt: skip
    accel, gyro = imu.accelerometer, imu.gyroscope
    block[E.noise : E.noise + 4] = (
        _std(accel.noise_density),
        _std(gyro.noise_density),
        _bias_walk(accel),
        _bias_walk(gyro),
    )
    gps = fitted.get("gps")
    if gps is not None:
        block[E.gps_position_std : E.gps_position_std + 3] = [
            _std(math.hypot(white, wander))
            for white, wander in zip(gps.position_noise, gps.position_error, strict=True)
        ]
        block[E.gps_velocity_std] = _std(gps.velocity_noise)
    if "barometer" in fitted:
        block[E.baro_std] = _std(fitted["barometer"].noise)
    if "magnetometer" in fitted:
        block[E.mag_std] = _std(fitted["magnetometer"].noise)
        block[E.field : E.field + 3] = fitted["magnetometer"].field
    if "mocap" in fitted:
        block[E.mocap_position_std] = _std(fitted["mocap"].position_noise)
        block[E.mocap_attitude_std] = _std(fitted["mocap"].attitude_noise)
    block[E.gains : E.gains + 2] = estimator.mahony_kp, estimator.mahony_ki
    # One sample's noise of the unit direction: the density over √(sample period), over g.
    accel_direction = accel.noise_density * math.sqrt(imu.rate) / STANDARD_GRAVITY
    block[E.gravity_std] = _std(math.hypot(estimator.gravity_std, accel_direction))
    return block
