"""Configuration of the PID, cascade and geometric controllers: frozen dataclasses
with units and defaults, checked when built, and their packing into the kernel
layout (layout.CTRL_*). Their records are in :mod:`quadsim.control.registry`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from quadsim._jit import layout
from quadsim._util.validation import require_choice, require_float, require_floats, require_limit

#: PID anti-windup schemes.
ANTI_WINDUP = (
    ("none", layout.ANTI_WINDUP_NONE),
    ("clamping", layout.ANTI_WINDUP_CLAMPING),
    ("back-calculation", layout.ANTI_WINDUP_BACK_CALCULATION),
)


@dataclass(frozen=True)
class PIDChannel:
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

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    derivative_filter: float = 0.0
    output_min: float = -math.inf
    output_max: float = math.inf
    anti_windup: str = "clamping"
    tracking_time: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "derivative_filter"):
            require_float(f"pid.{name}", getattr(self, name), nonnegative=True)
        low, high = (
            require_limit("pid.output_min", self.output_min),
            require_limit("pid.output_max", self.output_max),
        )
        if not low < high:
            raise ValueError(f"pid.output_min ({low}) must be below pid.output_max ({high})")
        require_choice("pid.anti_windup", self.anti_windup, tuple(name for name, _ in ANTI_WINDUP))
        require_float("pid.tracking_time", self.tracking_time, positive=True)

    def scaled(self, factor: float) -> PIDChannel:
        """The channel with its gains and output limits times ``factor`` (the mass or the
        inertia of another vehicle over this one's): the same loop, in acceleration."""
        return dataclasses.replace(
            self, kp=self.kp * factor, ki=self.ki * factor, kd=self.kd * factor,
            output_min=self.output_min * factor, output_max=self.output_max * factor,
        )  # fmt: skip

    def block(self, integral0: float = 0.0) -> list[float]:
        """The channel's parameters in kernel order (layout.PID_*)."""
        return [
            self.kp, self.ki, self.kd, self.derivative_filter, self.output_min, self.output_max,
            float(dict(ANTI_WINDUP)[self.anti_windup]), self.tracking_time, integral0,
        ]  # fmt: skip


@dataclass(frozen=True)
class PIDController:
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

    altitude: PIDChannel = field(default_factory=lambda: PIDChannel(kp=2.8, ki=1.1, kd=2.3))
    roll: PIDChannel = field(default_factory=lambda: PIDChannel(kp=0.4, kd=0.2))
    pitch: PIDChannel = field(default_factory=lambda: PIDChannel(kp=0.6, kd=0.2))
    yaw: PIDChannel = field(default_factory=lambda: PIDChannel(kp=0.3, kd=0.2))

    def __post_init__(self) -> None:
        for name in ("altitude", "roll", "pitch", "yaw"):
            if not isinstance(getattr(self, name), PIDChannel):
                raise ValueError(f"pid.{name} must be a PIDChannel, got {getattr(self, name)!r}")

    def scaled(self, mass: float, inertia: tuple[float, float, float]) -> PIDController:
        """The loops for a vehicle ``mass`` times as heavy, with ``inertia`` times the
        moments of inertia about x, y, z: altitude's force gains times the mass ratio, each
        angle's torque gains times its inertia ratio. With an ideal actuator that vehicle
        then flies exactly this one's closed loop (``tests/test_vehicle_scaling.py``)."""
        return PIDController(
            altitude=self.altitude.scaled(mass), roll=self.roll.scaled(inertia[0]),
            pitch=self.pitch.scaled(inertia[1]), yaw=self.yaw.scaled(inertia[2]),
        )  # fmt: skip


@dataclass(frozen=True)
class CascadeController:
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
    """

    kp_xy: float = 1.0
    kp_z: float = 1.5
    kv_xy: float = 2.0
    kv_z: float = 3.0
    ki_xy: float = 0.5
    ki_z: float = 0.5
    integral_limit: float = 3.0
    max_tilt_deg: float = 30.0
    thrust_min: float = 0.0
    thrust_max: float = math.inf
    kp_attitude: tuple[float, float, float] = (1.0, 1.0, 0.3)
    kd_attitude: tuple[float, float, float] = (0.15, 0.15, 0.2)

    def __post_init__(self) -> None:
        for name in ("kp_xy", "kp_z", "kv_xy", "kv_z", "ki_xy", "ki_z", "integral_limit",
                     "thrust_min"):  # fmt: skip
            require_float(f"cascade.{name}", getattr(self, name), nonnegative=True)
        tilt = require_float("cascade.max_tilt_deg", self.max_tilt_deg, positive=True)
        if tilt >= 90.0:
            raise ValueError(f"cascade.max_tilt_deg must be below 90, got {tilt}")
        if not require_limit("cascade.thrust_max", self.thrust_max) > self.thrust_min:
            raise ValueError("cascade.thrust_max must exceed cascade.thrust_min")
        for name in ("kp_attitude", "kd_attitude"):
            values = require_floats(
                f"cascade.{name}", getattr(self, name), ("roll", "pitch", "yaw")
            )
            object.__setattr__(self, name, values)

    def scaled(self, mass: float, inertia: tuple[float, float, float]) -> CascadeController:
        """The controller for a vehicle ``mass`` times as heavy with ``inertia`` times the
        moments of inertia (x, y, z): the position and velocity loops command accelerations
        and stay; the thrust limits scale with the mass, the attitude gains (torques) with
        each axis's inertia. With an ideal actuator the same closed loop."""
        return dataclasses.replace(
            self, thrust_min=self.thrust_min * mass, thrust_max=self.thrust_max * mass,
            kp_attitude=tuple(k * r for k, r in zip(self.kp_attitude, inertia, strict=True)),
            kd_attitude=tuple(k * r for k, r in zip(self.kd_attitude, inertia, strict=True)),
        )  # fmt: skip

    def block(self) -> list[float]:
        """The parameters in kernel order (layout.CAS_*)."""
        return [
            self.kp_xy, self.kp_z, self.kv_xy, self.kv_z, self.ki_xy, self.ki_z,
            self.integral_limit, math.radians(self.max_tilt_deg), self.thrust_min,
            self.thrust_max, *self.kp_attitude, *self.kd_attitude,
        ]  # fmt: skip


@dataclass(frozen=True)
class GeometricController:
    """The geometric SE(3) tracking controller (Lee, Leok and McClamroch, 2010).

    Parameters
    ----------
    kx, kv : float
        Position (N/m) and velocity (N s/m) gains.
    kr, kw : float
        Attitude (N m/rad) and angular-rate (N m s/rad) gains.
    thrust_max : float
        Thrust limit (N); thrust is never negative.
    """

    kx: float = 5.0
    kv: float = 3.2
    kr: float = 0.8
    kw: float = 0.14
    thrust_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ("kx", "kv", "kr", "kw"):
            require_float(f"geometric.{name}", getattr(self, name), positive=True)
        if not require_limit("geometric.thrust_max", self.thrust_max) > 0.0:
            raise ValueError("geometric.thrust_max must be positive")

    def scaled(self, mass: float, inertia: tuple[float, float, float]) -> GeometricController:
        """The controller for a vehicle ``mass`` times as heavy with ``inertia`` times the
        moments of inertia (x, y, z): kx, kv and the thrust limit times the mass ratio; kr
        and kw, one gain for the three axes, times the mean of the roll and pitch ratios.
        With an ideal actuator and the three ratios equal, the same closed loop."""
        tilt = 0.5 * (inertia[0] + inertia[1])
        return GeometricController(
            kx=self.kx * mass, kv=self.kv * mass, kr=self.kr * tilt, kw=self.kw * tilt,
            thrust_max=self.thrust_max * mass,
        )  # fmt: skip

    def block(self) -> list[float]:
        """The parameters in kernel order (layout.GEO_*)."""
        return [self.kx, self.kv, self.kr, self.kw, self.thrust_max]
