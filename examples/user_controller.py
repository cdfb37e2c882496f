"""A controller of your own, compiled into quadsim's loops: the seed's PD loops, written here.

The law is eqs. (25)-(28) of the seed report, the PD loops with the thrust of eq. (25)
as printed (the ``force`` thrust law): U1 = (Kp_z e_z + m g - Kd_z z') / (cos phi cos
theta) and U2..U4 the PD torques of roll, pitch and yaw, with the derivatives taken of
the measurement by backward differences (eq. (31)). Written here as a user writes any
law, it flies the same flight as the built-in ``seed-pd`` controller, to the bit
(``tests/test_user_controller.py``), and it is the template for your own: change the
parameters and the law, keep the shape.

Three parts (docs/control.md, "Your own controller"):

1. its parameters, declared once, as a frozen dataclass of ``param`` fields subclassing
   ``Configuration``: each with its default, unit, range and a line of doc. The
   scenario file's ``[controller.user-pd]`` table sets them, checked as the built-in
   controllers' are (``quadsim schema`` and the sweeps see them too);
2. the law, a numba function of one ``ControlInput`` (``c.state``, ``c.setpoint``,
   ``c.params``, ``c.vehicle``, ...) returning ``((U1, U2, U3, U4), memory)``. It reads
   its parameters from ``c.params`` at the indices ``block_of(...).at(CTRL_BLOCK)`` gives;
3. ``register(name, law, config)``: from then on ``controller.type = "user-pd"`` flies it,
   in single flights, batches and sweeps. A scenario file loads this module with
   ``[controller] plugin = "user_controller.py"`` (relative to the scenario file).

Run it::

    quadsim run examples/user_controller.toml
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from quadsim.control import (
    Configuration,
    backward_difference,
    block_of,
    cos,
    layout,
    param,
    register,
)  # fmt: skip

Z, PHI, THETA, PSI = layout.Z, layout.PHI, layout.THETA, layout.PSI


@dataclass(frozen=True)
class UserPD(Configuration):
    """The seed's PD gains (Table 2), as this controller's own parameters."""

    prefix: ClassVar[str] = "user-pd"
    doc: ClassVar[str] = "the PD gains of the user's controller (Table 2 by default)"

    kp_z: float = param(1.8, doc="altitude proportional gain", unit="N/m", nonnegative=True,
                        scale="mass")  # fmt: skip
    kd_z: float = param(2.0, doc="altitude derivative gain", unit="N s/m", nonnegative=True,
                        scale="mass")  # fmt: skip
    kp_angles: tuple[float, float, float] = param(
        (0.4, 0.6, 0.3), kind="vector", labels=("roll", "pitch", "yaw"), low=0.0,
        doc="roll, pitch and yaw proportional gains", unit="N m/rad", scale="inertia",
    )  # fmt: skip
    kd_angles: tuple[float, float, float] = param(
        (0.2, 0.2, 0.2), kind="vector", labels=("roll", "pitch", "yaw"), low=0.0,
        doc="roll, pitch and yaw derivative gains", unit="N m s/rad", scale="inertia",
    )  # fmt: skip


#: Where the law finds each parameter in ``c.params``.
P = block_of(UserPD).at(layout.CTRL_BLOCK)


@njit(cache=True)
def user_pd(c):
    """Eqs. (25)-(28): the thrust and the three PD torques at one control sample."""
    x, before, h, first = c.state, c.previous, c.h, c.first
    dz = backward_difference(x[Z], before[Z], h, first)
    rates = (
        backward_difference(x[PHI], before[PHI], h, first),
        backward_difference(x[THETA], before[THETA], h, first),
        backward_difference(x[PSI], before[PSI], h, first),
    )
    k = c.params
    tilt = cos(x[PHI]) * cos(x[THETA])
    mass, g = c.vehicle[layout.PAR_MASS], c.vehicle[layout.PAR_G]
    U1 = ((c.setpoint[0] - x[Z]) * k[P.kp_z] + mass * g - k[P.kd_z] * dz) / tilt
    U2 = (c.setpoint[1] - x[PHI]) * k[P.kp_angles] - k[P.kd_angles] * rates[0]
    U3 = (c.setpoint[2] - x[THETA]) * k[P.kp_angles + 1] - k[P.kd_angles + 1] * rates[1]
    U4 = (c.setpoint[3] - x[PSI]) * k[P.kp_angles + 2] - k[P.kd_angles + 2] * rates[2]
    return (U1, U2, U3, U4), c.memory


# replace=True: a notebook or a test may run this file again.
register(
    "user-pd", user_pd, UserPD, replace=True,
    summary="the seed's PD loops written as a user's controller (examples/user_controller.py)",
)  # fmt: skip
