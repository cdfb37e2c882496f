"""Configuration of the PID, cascade and geometric controllers: frozen dataclasses whose
fields are declared once (:func:`quadsim._util.declare.param`: default, unit, range,
doc, kernel slot, scaling). Their checks, schema tables, kernel blocks and scaling to
another vehicle all come from those declarations; their records are in
:mod:`quadsim.control.registry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from quadsim._jit import layout
from quadsim._util import declare
from quadsim._util.declare import param

#: PID anti-windup schemes.
ANTI_WINDUP = (
    ("none", layout.ANTI_WINDUP_NONE),
    ("clamping", layout.ANTI_WINDUP_CLAMPING),
    ("back-calculation", layout.ANTI_WINDUP_BACK_CALCULATION),
)


#: The base of a controller's configuration (and of a user's): fields declared with
#: :func:`quadsim._util.declare.param`, checked on construction, scaled by declaration.
Configuration = declare.Declared


_GAIN = "u = kp e + I \N{MINUS SIGN} kd y\N{PRIME}_f, derivative on the measurement: {} gain"
_PID_UNITS = (
    "altitude N/m, N/(m s), N s/m (output: vertical force); angles N m/rad, N m/(rad s), N m s/rad"
)


@dataclass(frozen=True)
class PIDChannel(Configuration):
    """One PID loop: u = Kp e + I - Kd y'_f, clipped, with anti-windup.

    Parameters
    ----------
    kp, ki, kd : float
        Gains (altitude: N/m, N/(m s), N s/m, output a vertical force;
        attitude: N m/rad, N m/(rad s), N m s/rad).
    derivative_filter : float
        Time constant of a first-order filter on the measured rate (s); 0 = none.
    output_min, output_max : float
        Output limits (N or N m); +-inf for none.
    anti_windup : {"none", "clamping", "back-calculation"}
        How the integral is kept from winding up while the output is clipped.
    tracking_time : float
        Back-calculation time constant T_t (s).
    """

    prefix: ClassVar[str] = "pid"
    #: The integral's value at the first sample (the altitude loop's: the weight).
    kernel_extra: ClassVar[tuple[tuple[str, int], ...]] = (("integral0", 1),)

    kp: float = param(doc=_GAIN.format("proportional"), unit=_PID_UNITS, nonnegative=True,
                      scale="factor")  # fmt: skip
    ki: float = param(0.0, doc=_GAIN.format("integral"), unit=_PID_UNITS, nonnegative=True,
                      scale="factor")  # fmt: skip
    kd: float = param(0.0, doc=_GAIN.format("derivative"), unit=_PID_UNITS, nonnegative=True,
                      scale="factor")  # fmt: skip
    derivative_filter: float = param(
        0.0, doc="time constant of a first-order filter on the measured rate; 0 = none",
        unit="s", nonnegative=True,
    )  # fmt: skip
    output_min: float = param(
        -math.inf, doc="lower output limit; give the limits for anti-windup to act",
        unit="N or N m", limit=True, scale="factor",
    )  # fmt: skip
    output_max: float = param(math.inf, doc="upper output limit", unit="N or N m", limit=True,
                              scale="factor")  # fmt: skip
    anti_windup: str = param(
        "clamping", kind="choice", choices=tuple(name for name, _ in ANTI_WINDUP),
        doc="conditional integration while clipped, or back-calculation with `tracking_time`",
        kernel=lambda name: dict(ANTI_WINDUP)[name],
    )  # fmt: skip
    tracking_time: float = param(1.0, doc="back-calculation time constant", unit="s",
                                 positive=True)  # fmt: skip

    def validate(self) -> None:
        if not self.output_min < self.output_max:
            raise ValueError(
                f"pid.output_min ({self.output_min}) must be below pid.output_max "
                f"({self.output_max})"
            )

    def scaled(self, factor: float) -> PIDChannel:  # type: ignore[override]
        """The channel with its gains and output limits times ``factor`` (the mass or the
        inertia of another vehicle over this one's): the same loop, in acceleration."""
        return declare.scaled(self, 1.0, (1.0, 1.0, 1.0), factor=factor)

    def block(self, integral0: float = 0.0) -> list[float]:
        """The channel's kernel block (:data:`PID`), its integral starting at ``integral0``."""
        return declare.pack(self, integral0=integral0)


@dataclass(frozen=True)
class PIDController(Configuration):
    """PID loops for altitude, roll, pitch and yaw; the altitude integral replaces m g.

    The altitude output is the vertical force; divided by cos(phi) cos(theta)
    it is the thrust, as in eq. (25). Its integral starts at the weight the
    controllers assume (``ModelOptions.controller_mass`` times g), so the
    flight starts in hover; a mass error is then integrated away, the point
    of the seed's conclusion. Default altitude gains put the three poles of
    m s^3 + Kd s^2 + Kp s + Ki at -1.2 rad/s for the seed's 0.65 kg
    (Kp = 3 a^2 m, Ki = a^3 m, Kd = 3 a m, rounded); the angle loops keep
    Table 2's PD gains with no integral.
    """

    prefix: ClassVar[str] = "pid"
    doc: ClassVar[str] = "the PID loops, per channel"

    altitude: PIDChannel = param(
        kind="table", doc="the altitude PID loop", scale="mass",
        default_factory=lambda: PIDChannel(kp=2.8, ki=1.1, kd=2.3),
    )  # fmt: skip
    roll: PIDChannel = param(kind="table", doc="the roll PID loop", scale="roll",
                             default_factory=lambda: PIDChannel(kp=0.4, kd=0.2))  # fmt: skip
    pitch: PIDChannel = param(kind="table", doc="the pitch PID loop", scale="pitch",
                              default_factory=lambda: PIDChannel(kp=0.6, kd=0.2))  # fmt: skip
    yaw: PIDChannel = param(kind="table", doc="the yaw PID loop", scale="yaw",
                            default_factory=lambda: PIDChannel(kp=0.3, kd=0.2))  # fmt: skip


@dataclass(frozen=True)
class CascadeController(Configuration):
    """Cascaded position control (see :func:`quadsim.control.position.cascade_control`).

    Parameters
    ----------
    kp_xy, kp_z : float
        Position gains (1/s).
    kv_xy, kv_z : float
        Velocity gains (1/s).
    ki_xy, ki_z : float
        Velocity-loop integral gains (1/s^2); they hold position against steady wind.
    integral_limit : float
        Bound of each velocity-loop integral (m/s^2).
    max_tilt_deg : float
        Largest tilt of the thrust from vertical (deg).
    thrust_min, thrust_max : float
        Thrust limits (N).
    kp_attitude, kd_attitude : tuple of float
        Attitude PD gains about roll, pitch, yaw (N m/rad, N m s/rad); stiffer
        than Table 2's so the inner loop is faster than the outer ones.

    The position and velocity loops command accelerations and stay the same for another
    vehicle; the thrust limits scale with the mass, the attitude gains (torques) with
    each axis's inertia.
    """

    prefix: ClassVar[str] = "cascade"
    doc: ClassVar[str] = "cascaded position control's gains and limits"

    kp_xy: float = param(1.0, doc="horizontal position gain", unit="1/s", nonnegative=True)
    kp_z: float = param(1.5, doc="vertical position gain", unit="1/s", nonnegative=True)
    kv_xy: float = param(2.0, doc="horizontal velocity gain", unit="1/s", nonnegative=True)
    kv_z: float = param(3.0, doc="vertical velocity gain", unit="1/s", nonnegative=True)
    ki_xy: float = param(0.5, doc="horizontal integral gain", unit="1/s²", nonnegative=True)
    ki_z: float = param(0.5, doc="vertical integral gain", unit="1/s²", nonnegative=True)
    integral_limit: float = param(3.0, doc="limit of the velocity loop's integral",
                                  unit="m/s²", nonnegative=True)  # fmt: skip
    max_tilt_deg: float = param(
        30.0, doc="largest tilt the position loops command", unit="deg", positive=True,
        high=90.0, high_open=True, kernel=math.radians,
    )  # fmt: skip
    thrust_min: float = param(0.0, doc="lowest thrust", unit="N", nonnegative=True,
                              scale="mass")  # fmt: skip
    thrust_max: float = param(math.inf, doc="highest thrust", unit="N", nonnegative=True,
                              limit=True, scale="mass")  # fmt: skip
    kp_attitude: tuple[float, float, float] = param(
        (1.0, 1.0, 0.3), kind="vector", labels=("roll", "pitch", "yaw"),
        doc="attitude proportional gains", unit="N m/rad", low=0.0, scale="inertia",
    )  # fmt: skip
    kd_attitude: tuple[float, float, float] = param(
        (0.15, 0.15, 0.2), kind="vector", labels=("roll", "pitch", "yaw"),
        doc="attitude derivative gains", unit="N m s/rad", low=0.0, scale="inertia",
    )  # fmt: skip

    def validate(self) -> None:
        if not self.thrust_max > self.thrust_min:
            raise ValueError("cascade.thrust_max must exceed cascade.thrust_min")


@dataclass(frozen=True)
class GeometricController(Configuration):
    """The geometric SE(3) tracking controller (Lee, Leok and McClamroch, 2010).

    Parameters
    ----------
    kx, kv : float
        Position (N/m) and velocity (N s/m) gains.
    kr, kw : float
        Attitude (N m/rad) and angular-rate (N m s/rad) gains.
    thrust_max : float
        Thrust limit (N); thrust is never negative.

    For another vehicle kx, kv and the thrust limit scale with the mass; kr and kw, one
    gain for the three axes, with the mean of the roll and pitch inertia ratios.
    """

    prefix: ClassVar[str] = "geometric"
    doc: ClassVar[str] = "the geometric SE(3) controller's gains (Lee, Leok and McClamroch 2010)"

    kx: float = param(5.0, doc="position gain", unit="N/m", positive=True, scale="mass")
    kv: float = param(3.2, doc="velocity gain", unit="N s/m", positive=True, scale="mass")
    kr: float = param(0.8, doc="attitude gain", unit="N m/rad", positive=True, scale="tilt")
    kw: float = param(0.14, doc="angular-rate gain", unit="N m s/rad", positive=True,
                      scale="tilt")  # fmt: skip
    thrust_max: float = param(math.inf, doc="highest thrust", unit="N", positive=True,
                              limit=True, scale="mass")  # fmt: skip


#: Kernel blocks of the configurations: where the compiled laws read each field,
#: counted from the start of the flying controller's block (layout.CTRL_BLOCK).
PID_CHANNEL = declare.block_of(PIDChannel)
PID = declare.block_of(PIDController)
CASCADE = declare.block_of(CascadeController)
GEOMETRIC = declare.block_of(GeometricController)
