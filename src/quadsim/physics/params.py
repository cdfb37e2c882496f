"""Vehicle parameters, PD gains and the two presets of the seed report.

The seed report prints one set of numbers (Table 1 and eq. (25)); the author's
script that produced the report's figures used another (see
``shared/seed/script-facts.md``). Both are kept as presets so a user can run
either and see where the published numbers come from:

``report``
    Table 1 as printed (Iz = 7.5e-3 kg m^2) and the thrust law of eq. (25),
    whose PD output is a force.
``script``
    What produced the published numbers: Iz = 1.3e-2 kg m^2 and a thrust law
    whose PD output is an acceleration, scaled by the mass.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import Enum

import numpy as np

from quadsim._jit import layout
from quadsim._util.validation import require_float

#: The range [low, high] of each vehicle parameter, in its unit (kg, m, N s², N m s², kg m²,
#: m/s²): far wider than any multirotor (a 27 g Crazyflie to a 10 t vehicle, ten times the
#: heaviest passenger multirotors; millimetre to 100 m arms; gravity from a small moon's to
#: the Sun's), and narrow enough that nothing computed from them overflows: the inverses
#: 1/m and 1/I the loops use, the hover speed sqrt(m g / (4 b)) and its square, the
#: mixer's entries b l, and what ``quadsim animate`` draws at the arm's length. The
#: scenario schema (``quadsim.io.schema``) declares its keys' ranges from these.
PARAM_RANGES = {
    "mass": (1e-6, 1e4),
    "arm_length": (1e-4, 100.0),
    "thrust_factor": (1e-15, 1.0),
    "torque_factor": (1e-18, 1.0),
    "Ix": (1e-12, 1e6),
    "Iy": (1e-12, 1e6),
    "Iz": (1e-12, 1e6),
    "g": (1e-2, 300.0),
}
#: The principal moments' names, in the order of :func:`inertia_triangle`.
INERTIA_FIELDS = ("Ix", "Iy", "Iz")
#: Relative slack of the triangle inequality: a flat plate (Iz = Ix + Iy exactly, as
#: typed in decimal) is a rigid body, and its sum's rounding must not refuse it.
TRIANGLE_SLACK = 1e-12


def inertia_triangle(Ix, Iy, Iz, prefix: str = "") -> str | None:
    """Why principal moments of inertia ``Ix``, ``Iy``, ``Iz`` (kg m²) are no rigid body's,
    or None.

    Every rigid body's principal moments satisfy the triangle inequality: each is at most
    the sum of the other two (Ix + Iy = 2 integral of z² dm + Iz >= Iz, and so on). Moments
    that break it make the Euler equations gain energy from nothing (a Crazyflie with
    Ix = 1 tumbles to 1e93 rad/s).

    Parameters
    ----------
    Ix, Iy, Iz : float
        The moments (kg m²).
    prefix : str
        Put before each name in the reason (``"vehicle."`` names the scenario keys).

    Returns
    -------
    str or None
        One line naming the moment that exceeds the sum of the others, with the values.
    """
    if inertia_triangle_holds(Ix, Iy, Iz):
        return None
    # Only the largest moment can exceed the sum of the other two.
    moments = (Ix, Iy, Iz)
    i = max(range(3), key=moments.__getitem__)
    name, others = INERTIA_FIELDS[i], [INERTIA_FIELDS[j] for j in range(3) if j != i]
    total = sum(moments[j] for j in range(3) if j != i)
    return (
        f"{prefix}{name} = {moments[i]:g} kg m² exceeds {prefix}{others[0]} + "
        f"{prefix}{others[1]} = {total:g} kg m²: the principal moments of inertia of "
        "a rigid body satisfy the triangle inequality (each at most the sum of the "
        "other two)"
    )


def inertia_triangle_holds(Ix, Iy, Iz):
    """Whether moments (floats, or numpy arrays of them: one bool per entry) satisfy the
    triangle inequality of :func:`inertia_triangle`."""
    scale = 1.0 + TRIANGLE_SLACK
    return (Ix <= (Iy + Iz) * scale) & (Iy <= (Iz + Ix) * scale) & (Iz <= (Ix + Iy) * scale)


def out_of_range(name: str, value: float) -> str | None:
    """Why the parameter ``name`` = ``value`` is outside :data:`PARAM_RANGES`, or None."""
    low, high = PARAM_RANGES[name]
    if value < low:
        return f"must be at least {low:g}, got {value!r}"
    if value > high:
        return f"must be at most {high:g}, got {value!r}"
    return None


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of a "+" quadcopter (Table 1 of the seed report).

    Parameters
    ----------
    mass : float
        Vehicle mass m (kg).
    arm_length : float
        Distance l from the centre of gravity to each rotor axis (m).
    thrust_factor : float
        b in F_i = b w_i^2, eq. (1) (N s^2, i.e. N per (rad/s)^2).
    torque_factor : float
        d in T_i = d w_i^2, eq. (2) (N m s^2).
    Ix, Iy, Iz : float
        Principal moments of inertia about the body axes, eq. (22) (kg m^2;
        Table 1's "N s^2" is a unit slip).
    g : float
        Gravitational acceleration (m/s^2).

    Raises
    ------
    ValueError
        If any value is not a positive finite number within :data:`PARAM_RANGES`, or the
        moments of inertia break the triangle inequality (:func:`inertia_triangle`); the
        message names the fields.
    """

    mass: float
    arm_length: float
    thrust_factor: float
    torque_factor: float
    Ix: float
    Iy: float
    Iz: float
    g: float

    def __post_init__(self) -> None:
        for field in fields(self):
            value = require_float(
                f"VehicleParams.{field.name}", getattr(self, field.name), positive=True
            )
            if (reason := out_of_range(field.name, value)) is not None:
                raise ValueError(f"VehicleParams.{field.name} {reason}")
            object.__setattr__(self, field.name, value)
        if (reason := inertia_triangle(self.Ix, self.Iy, self.Iz, "VehicleParams.")) is not None:
            raise ValueError(reason)

    def to_array(self) -> np.ndarray:
        """Return the parameters in the kernel layout of :mod:`quadsim._jit.layout`.

        That is the fields of ``layout.PARAM_FIELDS``, then 1/m, 1/Ix, 1/Iy, 1/Iz.
        """
        physical = [getattr(self, name) for name in layout.PARAM_FIELDS]
        inverse = [1.0 / value for value in (self.mass, self.Ix, self.Iy, self.Iz)]
        return np.array(physical + inverse)


@dataclass(frozen=True)
class PDGains:
    """Proportional and derivative gains of the seed's four PD loops (Table 2).

    Units depend on the thrust law for altitude: with the ``force`` law Kp_z is
    in N/m and Kd_z in N s/m; with the ``acceleration`` law in 1/s^2 and 1/s.
    Attitude gains are in N m/rad (Kp) and N m s/rad (Kd).

    Raises
    ------
    ValueError
        If any gain is negative or not finite; the message names it.
    """

    kp_z: float
    kp_phi: float
    kp_theta: float
    kp_psi: float
    kd_z: float
    kd_phi: float
    kd_theta: float
    kd_psi: float

    def __post_init__(self) -> None:
        for field in fields(self):
            value = require_float(
                f"PDGains.{field.name}", getattr(self, field.name), nonnegative=True
            )
            object.__setattr__(self, field.name, value)

    def to_array(self) -> np.ndarray:
        """Return the gains in the kernel layout of :mod:`quadsim._jit.layout`."""
        return np.array([getattr(self, name) for name in layout.GAIN_FIELDS])


class ThrustLaw(Enum):
    """How the altitude PD output becomes the total thrust U1.

    ``FORCE``
        Eq. (25) as printed: U1 = (Kp e_z + m g - Kd z') / (cos phi cos theta).
        Closed loop z'' = (Kp e - Kd z') / m.
    ``ACCELERATION``
        The author's script: U1 = m (g + Kp e_z - Kd z') / (cos phi cos theta).
        Closed loop z'' = Kp e - Kd z'.
    """

    FORCE = "force"
    ACCELERATION = "acceleration"

    @property
    def code(self) -> int:
        """Integer the compiled kernel switches on (:mod:`quadsim._jit.layout`)."""
        if self is ThrustLaw.FORCE:
            return layout.THRUST_LAW_FORCE
        return layout.THRUST_LAW_ACCELERATION


@dataclass(frozen=True)
class Preset:
    """A named, complete configuration: vehicle, gains and thrust law."""

    name: str
    description: str
    vehicle: VehicleParams
    gains: PDGains
    thrust_law: ThrustLaw


def _table1(Iz: float) -> VehicleParams:
    """Table 1 of the seed report, with the yaw inertia given."""
    return VehicleParams(
        mass=0.65,
        arm_length=0.23,
        thrust_factor=3.13e-5,
        torque_factor=7.5e-7,
        Ix=7.5e-3,
        Iy=7.5e-3,
        Iz=Iz,
        g=9.81,
    )


def _table2() -> PDGains:
    """Table 2 of the seed report."""
    return PDGains(
        kp_z=1.8,
        kp_phi=0.4,
        kp_theta=0.6,
        kp_psi=0.3,
        kd_z=2.0,
        kd_phi=0.2,
        kd_theta=0.2,
        kd_psi=0.2,
    )


#: The author's script's motor limit (rad/s), the default maximum rotor speed.
SCRIPT_MAX_ROTOR_SPEED = 1000.0
#: The author's script's rotor inertia J_R (kg m^2).
SCRIPT_ROTOR_INERTIA = 6.5e-5

#: Names accepted by :func:`preset`, in the order ``quadsim reproduce`` runs them.
PRESET_NAMES = ("script", "report")


def preset(name: str) -> Preset:
    """Return the preset called ``name`` (one of :data:`PRESET_NAMES`).

    Raises
    ------
    ValueError
        If ``name`` is not a known preset.
    """
    if name == "report":
        return Preset(
            name="report",
            description="Table 1 as printed (Iz = 7.5e-3 kg m^2) and the thrust law of eq. (25)",
            vehicle=_table1(Iz=7.5e-3),
            gains=_table2(),
            thrust_law=ThrustLaw.FORCE,
        )
    if name == "script":
        return Preset(
            name="script",
            description=(
                "the author's script: Iz = 1.3e-2 kg m^2, U1 = m (g + Kp e - Kd z') / (c c)"
            ),
            vehicle=_table1(Iz=1.3e-2),
            gains=_table2(),
            thrust_law=ThrustLaw.ACCELERATION,
        )
    raise ValueError(f"preset must be one of {', '.join(PRESET_NAMES)}; got {name!r}")
