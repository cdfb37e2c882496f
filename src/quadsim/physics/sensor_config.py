"""The onboard sensors' parameters, each declared once (:func:`quadsim._util.declare.param`).

A scenario file's ``[sensors.imu]``, ``[sensors.barometer]``, ``[sensors.magnetometer]``,
``[sensors.gps]``, ``[sensors.mocap]`` and ``[sensors.rangefinder]`` tables are these
records; a table left out is a sensor the vehicle does not carry. Their compiled models
are :mod:`quadsim.physics.sensors`, which reads each record's kernel block
(:func:`quadsim._util.declare.block_of`) at the offsets these declarations give.

The noise parameters follow the definitions of IEEE Std 952-1997 and MATLAB's
``imuSensor`` (docs/sensors.md): a white-noise *density* N (unit/√Hz) gives samples of
standard deviation N √f_s at the sample rate f_s (so that the Allan deviation at τ = 1 s
is N); a *random walk* K (unit·√Hz, i.e. unit/√s) adds K √Δt per sample to the bias (Allan
deviation K √(τ/3)); the *bias instability* B sets the floor of the Allan deviation at
:data:`BIAS_FLOOR` B ≈ 0.664 B (the flicker convention of IEEE 952, which
:func:`quadsim.analysis.allan.fit_noise` reads back), made by a first-order Gauss–Markov bias of
correlation time T_c whose Allan deviation peaks there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from quadsim._util.declare import Declared, param

#: The Allan deviation's floor per unit of bias instability, sqrt(2 ln 2 / π) ≈ 0.664 (IEEE Std
#: 952-1997, annex C: the flicker floor of a bias instability B is this times B).
BIAS_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)

_XYZ = ("x", "y", "z")


def _rate(default: float, what: str):
    return param(
        default, unit="Hz", positive=True,
        doc=f"sample rate of the {what}; a whole number of plant steps per sample",
    )  # fmt: skip


def _latency(what: str):
    return param(
        0.0, unit="s", nonnegative=True,
        doc=f"age of the truth a {what} sample reports; rounded to whole plant steps",
    )  # fmt: skip


def _triad(unit: str, density_unit: str, walk_unit: str, what: str) -> dict:
    """The declarations shared by the accelerometer and the gyroscope (in their units)."""
    return dict(
        noise_density=param(
            0.0,
            unit=density_unit,
            nonnegative=True,
            doc=f"white-noise density N of the {what}: samples of std N √f_s",
        ),
        bias_instability=param(
            0.0,
            unit=unit,
            nonnegative=True,
            doc="bias instability B: the Allan deviation's floor is 0.664 B (a Gauss-Markov "
            "bias whose Allan deviation peaks there)",
        ),
        bias_time=param(
            100.0,
            unit="s",
            positive=True,
            doc="correlation time T_c of the bias-instability process; its Allan "
            "deviation peaks near τ = 1.89 T_c",
        ),
        random_walk=param(
            0.0,
            unit=walk_unit,
            nonnegative=True,
            doc="bias random walk K: the bias moves by K √Δt per sample",
        ),
        turn_on_bias=param(
            0.0,
            unit=unit,
            nonnegative=True,
            doc="standard deviation of the constant bias drawn per axis at switch-on",
        ),
        scale_factor=param(
            (0.0, 0.0, 0.0),
            kind="vector",
            labels=_XYZ,
            doc="scale-factor error per axis (0.01 reads 1 % high)",
        ),
        misalignment=param(
            (0.0, 0.0, 0.0),
            kind="vector",
            labels=_XYZ,
            unit="rad",
            doc="small rotation of the sensor axes from the body axes",
        ),
        range=param(
            float("inf"),
            unit=unit,
            positive=True,
            limit=True,
            doc="full scale: readings saturate at ± this value",
        ),
        resolution=param(
            0.0,
            unit=unit,
            nonnegative=True,
            doc="one count (LSB) of the output; 0: not quantised",
        ),
    )


def _declared_class(name: str, doc: str, prefix: str, fields: dict) -> type:
    """A frozen :class:`Declared` dataclass ``name`` with the declared ``fields``."""
    namespace = {"__doc__": doc, "prefix": prefix, "__annotations__": {}}
    for field_name, value in fields.items():
        kind = value.metadata["quadsim"].key["kind"]
        namespace["__annotations__"][field_name] = (
            "tuple[float, float, float]" if kind == "vector" else "float"
        )
        namespace[field_name] = value
    namespace["__annotations__"]["prefix"] = "ClassVar[str]"
    cls = type(name, (Declared,), namespace)
    cls.__module__ = __name__
    return dataclass(frozen=True)(cls)


def _vibration(unit: str):
    """A triad's vibration from the rotors (docs/sensors.md, "Vibration from the rotors"):
    the amplitude of the line a hover puts in its spectrum, which a log's spectrum shows."""
    return param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, unit=unit, low=0.0,
        doc="amplitude per axis of the rotors' line in a hover (at the rotor frequency); each "
        "rotor adds a quarter of it times its thrust over the hover thrust, at its own angle",
    )  # fmt: skip


Accelerometer = _declared_class(
    "Accelerometer",
    "The IMU's accelerometer: specific force along the sensor axes (m/s²).",
    "sensors.imu.accelerometer",
    _triad("m/s²", "(m/s²)/√Hz", "(m/s²)√Hz", "accelerometer") | {"vibration": _vibration("m/s²")},
)
Gyroscope = _declared_class(
    "Gyroscope",
    "The IMU's gyroscope: body rates along the sensor axes (rad/s).",
    "sensors.imu.gyroscope",
    _triad("rad/s", "(rad/s)/√Hz", "(rad/s)√Hz", "gyroscope") | {"vibration": _vibration("rad/s")},
)


@dataclass(frozen=True)
class Imu(Declared):
    """An inertial measurement unit: an accelerometer and a gyroscope at one rate.

    Parameters
    ----------
    rate : float
        Sample rate (Hz).
    lever_arm : tuple of float
        Position of the accelerometer from the centre of mass, body frame (m).
    cutoff : float
        Corner frequency of a first-order anti-alias low-pass on both (Hz); 0: none.
    accelerometer, gyroscope : Accelerometer, Gyroscope
        Their error models.
    """

    prefix: ClassVar[str] = "sensors.imu"
    doc: ClassVar[str] = "an accelerometer and a gyroscope at one rate"

    rate: float = _rate(500.0, "IMU")
    lever_arm: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, unit="m",
        doc="the accelerometer's position from the centre of mass, body frame",
    )  # fmt: skip
    cutoff: float = param(
        0.0, unit="Hz", nonnegative=True,
        doc="corner of a first-order anti-alias low-pass on both; 0: none",
    )  # fmt: skip
    accelerometer: Accelerometer = param(
        doc="the accelerometer's errors", kind="table", default_factory=Accelerometer
    )
    gyroscope: Gyroscope = param(
        doc="the gyroscope's errors", kind="table", default_factory=Gyroscope
    )


@dataclass(frozen=True)
class Barometer(Declared):
    """A barometric altimeter: the altitude z with noise, a drifting bias and a lag."""

    prefix: ClassVar[str] = "sensors.barometer"
    doc: ClassVar[str] = "altitude with noise, a drifting bias and a lag"

    rate: float = _rate(50.0, "barometer")
    noise: float = param(0.0, unit="m", nonnegative=True, doc="standard deviation of a sample")
    bias_walk: float = param(
        0.0, unit="m/√s", nonnegative=True, doc="random walk of the bias: K √Δt per sample"
    )
    time_constant: float = param(
        0.0, unit="s", nonnegative=True, doc="first-order lag of the reading; 0: none"
    )


#: The Earth's field at Zurich (47.38 N, 8.54 E, sea level) by the World Magnetic Model 2025
#: for 2025.0 (NOAA NCEI's calculator): north 21.6 µT, east 1.1 µT, down 43.1 µT. quadsim's
#: Earth frame has z up (docs/model.md); with x taken north, y points west, so the field
#: reads (21.6, -1.1, -43.1) there.
DEFAULT_FIELD = (21.6, -1.1, -43.1)


@dataclass(frozen=True)
class Magnetometer(Declared):
    """A three-axis magnetometer: the Earth's field in body axes, with iron offsets and noise."""

    prefix: ClassVar[str] = "sensors.magnetometer"
    doc: ClassVar[str] = "the Earth's field in body axes, with iron offsets and noise"

    rate: float = _rate(100.0, "magnetometer")
    field: tuple[float, float, float] = param(
        DEFAULT_FIELD, kind="vector", labels=_XYZ, unit="µT",
        doc="the Earth's field in the Earth frame (default: Zurich, WMM2025)",
    )  # fmt: skip
    noise: float = param(0.0, unit="µT", nonnegative=True, doc="standard deviation per axis")
    hard_iron: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, unit="µT",
        doc="constant offset in body axes (hard iron)",
    )  # fmt: skip
    soft_iron: tuple[float, float, float] = param(
        (1.0, 1.0, 1.0), kind="vector", labels=_XYZ, positive=True,
        doc="gain per body axis (soft iron, diagonal)",
    )  # fmt: skip


@dataclass(frozen=True)
class Gps(Declared):
    """A GNSS receiver: position and velocity, late, with white and Gauss–Markov errors."""

    prefix: ClassVar[str] = "sensors.gps"
    doc: ClassVar[str] = "position and velocity, late, with white and correlated errors"

    rate: float = _rate(10.0, "GPS")
    latency: float = _latency("GPS")
    position_noise: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, unit="m", low=0.0,
        doc="white noise on position, per Earth axis",
    )  # fmt: skip
    position_error: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, unit="m", low=0.0,
        doc="steady standard deviation of the slowly wandering (Gauss-Markov) position error",
    )  # fmt: skip
    error_time: float = param(60.0, unit="s", positive=True, doc="correlation time of that error")
    velocity_noise: float = param(
        0.0, unit="m/s", nonnegative=True, doc="white noise on velocity, per axis"
    )


@dataclass(frozen=True)
class MotionCapture(Declared):
    """A motion-capture system: position and attitude, late, with noise and dropouts."""

    prefix: ClassVar[str] = "sensors.mocap"
    doc: ClassVar[str] = "position and attitude, late, with noise and dropouts"

    rate: float = _rate(100.0, "motion capture")
    latency: float = _latency("motion capture")
    position_noise: float = param(
        0.0, unit="m", nonnegative=True, doc="standard deviation per axis"
    )
    attitude_noise: float = param(
        0.0, unit="rad", nonnegative=True,
        doc="standard deviation of a small rotation per axis",
    )  # fmt: skip
    dropout: float = param(
        0.0, low=0.0, high=1.0, high_open=True,
        doc="probability that a sample is lost (its row reads NaN)",
    )  # fmt: skip


@dataclass(frozen=True)
class Rangefinder(Declared):
    """A downward rangefinder: the distance along body -z to the ground plane z = 0."""

    prefix: ClassVar[str] = "sensors.rangefinder"
    doc: ClassVar[str] = "distance along body -z to the ground plane z = 0"

    rate: float = _rate(50.0, "rangefinder")
    noise: float = param(0.0, unit="m", nonnegative=True, doc="standard deviation of a sample")
    min_range: float = param(0.0, unit="m", nonnegative=True, doc="nearer reads NaN")
    max_range: float = param(
        10.0, unit="m", positive=True, doc="farther (or beam upward) reads NaN"
    )

    def validate(self) -> None:
        if self.max_range <= self.min_range:
            raise ValueError(
                f"sensors.rangefinder.max_range ({self.max_range}) must exceed min_range "
                f"({self.min_range})"
            )


#: Every sensor: (the key of its table under [sensors], its record). The order is the
#: kernel's: each sensor's block follows the one before in the flight's sensor block.
SENSORS = (
    ("imu", Imu),
    ("barometer", Barometer),
    ("magnetometer", Magnetometer),
    ("gps", Gps),
    ("mocap", MotionCapture),
    ("rangefinder", Rangefinder),
)
