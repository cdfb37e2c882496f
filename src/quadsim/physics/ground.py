"""The ground: a plane at z = 0 that the vehicle rests on, slides on with friction,
takes off from and lands on (or crashes into).

The contact acts on the centre of mass after each plant step, as an impulse (a
velocity-level projection, the usual way rigid contact is handled in a
fixed-step simulator):

1. If the step took the centre of mass below the plane (z < 0), it is put back
   on it (z = 0): there is no penetration, whatever the step size.
2. The downward velocity is removed: the normal impulse per unit mass is
   ``J = -vz`` (> 0), and ``vz = 0``. At rest with thrust below weight, ``J`` is
   (g - T_z/m) h each step, the normal force N = m (g - T_z/m) times h.
3. Coulomb friction: the horizontal speed drops by at most ``mu J`` toward 0,
   i.e. by mu N / m h per step at rest, and stops there (no reversal).

A vehicle resting on the plane (or starting on it) stays there until its thrust
exceeds its weight; nothing pulls it down when it lifts off. The attitude and
rates are left free: the model has no legs.

A *touchdown* is a step that starts above the plane (z > 0) and ends on or below
it descending faster than :data:`REST_SPEED`: the flight stops with status
``landed`` if that descent speed is at most the touchdown speed limit, else
``crashed``. Slower contact (a vehicle settling on the plane within rounding)
is resting, not a touchdown.
"""

from __future__ import annotations

from numba import njit

from quadsim._jit import layout
from quadsim._jit.precision import real

#: Descent speed (m/s) below which contact from above is resting, not a touchdown.
REST_SPEED = 1e-3
#: :func:`ground_contact`'s events.
CONTACT_NONE, CONTACT_LANDED, CONTACT_CRASHED = 0, 1, 2


@njit(cache=True, inline="always")
def ground_contact(x, z_before, touchdown_speed, friction):
    """The plant state after the ground's impulse, the event and the descent speed.

    Parameters
    ----------
    x : tuple of float
        Plant state after a step (either body: position and velocity lead it).
    z_before : float
        Height at the start of the step (m).
    touchdown_speed : float
        Highest descent speed of a landing (m/s); faster is a crash.
    friction : float
        Coulomb friction coefficient mu (-).

    Returns
    -------
    x : tuple of float
        ``x`` itself if above the plane, else projected onto it (see the module).
    event : int
        ``CONTACT_NONE``, ``CONTACT_LANDED`` or ``CONTACT_CRASHED``.
    descent : float
        The downward speed the step ended with (m/s), 0 if none.
    """
    # The constants in the state's precision (quadsim._jit.precision).
    zero = real(0.0, x[0])
    if x[layout.Z] > zero:
        return x, CONTACT_NONE, zero
    descent = max(-x[layout.VZ], zero)
    event = CONTACT_NONE
    if z_before > zero and descent > real(REST_SPEED, zero):
        event = CONTACT_LANDED if descent <= touchdown_speed else CONTACT_CRASHED
    vx, vy = x[layout.VX], x[layout.VY]
    speed = (vx * vx + vy * vy) ** real(0.5, zero)
    # Friction takes at most mu J off the horizontal speed, and never reverses it.
    keep = max(speed - friction * descent, zero) / speed if speed > zero else zero
    body = (x[0], x[1], zero, vx * keep, vy * keep, max(x[layout.VZ], zero))
    return body + x[6:], event, descent
