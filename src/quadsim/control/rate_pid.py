"""Attitude control as a flight stack does it: an angle loop over a body-rate PID loop.

PX4's multicopter attitude controller (and Betaflight's) closes two loops per axis:
the angle error times a gain gives a body-rate setpoint, and a PID on the rate error
gives an angular acceleration, which the vehicle's inertia (as the controller assumes
it) turns into a torque. Per axis i (roll, pitch, yaw, with Euler angle a_i, desired
angle d_i and body rate w_i: p, q, r) at each control sample:

    w_des,i = K_angle,i (d_i - a_i)
    e_i     = w_des,i - w_i
    alpha_i = Kp_i e_i + I_i - Kd_i dw_i/dt        (dw/dt of the measurement, eq. (31))
    U_{2+i} = J_i alpha_i,   J = (Ix, Iy, Iz)
    I_i    <- clip(I_i + Ki_i e_i h, -I_max, I_max)  (for the next sample)

and the thrust is the altitude PD as an acceleration with gravity fed forward, tilted
as eq. (25): U1 = m (g + Kp_z (z_des - z) - Kd_z dz/dt) / (cos phi cos theta). The
angle error drives the body rate directly (p = phi', q = theta', r = psi' near level
flight), so the law is for moderate attitudes, as a flight stack's rate loop is.

Every gain is an acceleration gain, so the same numbers give the same closed loop on
any vehicle: the torques and the thrust scale with its inertia and mass through ``J``
and ``m`` (nothing to scale per vehicle; docs/vehicles.md). The law is one
registry record flown through its function pointer (:mod:`quadsim.control.custom`),
the way a user's controller flies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from quadsim._jit import layout
from quadsim._jit.trig import cos
from quadsim._util.declare import block_of, param
from quadsim.control.config import Configuration
from quadsim.control.controllers import backward_difference

_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class RatePIDController(Configuration):
    """Gains of the angle and body-rate loops and of the altitude loop (accelerations).

    Parameters
    ----------
    kp_z, kd_z : float
        Altitude gains (1/s^2, 1/s).
    angle_gain : tuple of 3 float
        Body-rate setpoint per radian of angle error, roll, pitch, yaw (1/s).
    rate_kp, rate_ki, rate_kd : tuple of 3 float
        The rate PID's gains (1/s, 1/s^2, dimensionless), roll, pitch, yaw.
    integral_limit : float
        Bound of each rate integral (rad/s^2).
    """

    prefix: ClassVar[str] = "rate-pid"
    doc: ClassVar[str] = "the angle and body-rate loops' gains (accelerations: any vehicle)"

    kp_z: float = param(4.0, doc="altitude proportional gain", unit="1/s²", nonnegative=True)
    kd_z: float = param(3.0, doc="altitude derivative gain", unit="1/s", nonnegative=True)
    angle_gain: tuple[float, float, float] = param(
        (6.0, 6.0, 3.0), kind="vector", labels=_AXES, low=0.0, unit="1/s",
        doc="body-rate setpoint per radian of angle error",
    )  # fmt: skip
    rate_kp: tuple[float, float, float] = param(
        (20.0, 20.0, 10.0), kind="vector", labels=_AXES, low=0.0, unit="1/s",
        doc="rate loop proportional gain (angular acceleration per rad/s of rate error)",
    )  # fmt: skip
    rate_ki: tuple[float, float, float] = param(
        (5.0, 5.0, 2.0), kind="vector", labels=_AXES, low=0.0, unit="1/s²",
        doc="rate loop integral gain",
    )  # fmt: skip
    rate_kd: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_AXES, low=0.0, unit="",
        doc="rate loop derivative gain, on the measured rate",
    )  # fmt: skip
    integral_limit: float = param(10.0, doc="bound of each rate integral", unit="rad/s²",
                                  nonnegative=True)  # fmt: skip


#: Where the law reads its gains in the controller array.
_K = block_of(RatePIDController).at(layout.CTRL_BLOCK)
_ANGLES = (layout.PHI, layout.THETA, layout.PSI)
_RATES = (layout.P, layout.Q, layout.R)
_INERTIA = (layout.PAR_IX, layout.PAR_IY, layout.PAR_IZ)


@njit(cache=True, inline="always")
def _axis(c, i):
    """(torque, new integral) of axis i (0 roll, 1 pitch, 2 yaw); see the module docstring."""
    k = c.params
    rate = c.state[_RATES[i]]
    desired = k[_K.angle_gain + i] * (c.setpoint[1 + i] - c.state[_ANGLES[i]])
    error = desired - rate
    acceleration = (
        k[_K.rate_kp + i] * error + c.memory[i]
        - k[_K.rate_kd + i] * backward_difference(rate, c.previous[_RATES[i]], c.h, c.first)
    )  # fmt: skip
    limit = k[_K.integral_limit]
    integral = min(max(c.memory[i] + k[_K.rate_ki + i] * error * c.h, -limit), limit)
    return c.vehicle[_INERTIA[i]] * acceleration, integral


@njit(cache=True)
def rate_pid_law(c):
    """U1..U4 and the new memory (the three rate integrals first) at one control sample."""
    k, x = c.params, c.state
    dz = backward_difference(x[layout.Z], c.previous[layout.Z], c.h, c.first)
    error = c.setpoint[0] - x[layout.Z]
    vertical = c.vehicle[layout.PAR_G] + k[_K.kp_z] * error - k[_K.kd_z] * dz
    U1 = c.vehicle[layout.PAR_MASS] * vertical / (cos(x[layout.PHI]) * cos(x[layout.THETA]))
    U2, i_roll = _axis(c, 0)
    U3, i_pitch = _axis(c, 1)
    U4, i_yaw = _axis(c, 2)
    return (U1, U2, U3, U4), (i_roll, i_pitch, i_yaw) + c.memory[3:]


#: What the docs and ``quadsim --help`` say about it, in one line.
SUMMARY = "angle loops over body-rate PID loops (as PX4's), gains [controller.rate-pid]"
