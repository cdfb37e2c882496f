"""Time-stepping rules for the compiled loops.

Every rule advances a plant state (a tuple of floats) by one step ``h`` given a
derivative function ``f(x, t, context)``; the control inputs and the held
disturbances travel in ``context`` and stay constant over the step ("control
held"). The rules are generic over the body model: numba specialises them for
each derivative function they are given.

* explicit Euler, eq. (30): first order, the seed's method;
* semi-implicit (symplectic) Euler: first order; velocities first, then
  positions and angles with the new velocities;
* classic fourth-order Runge-Kutta (RK4).
"""

from __future__ import annotations

from numba import njit

from quadsim._jit.precision import real
from quadsim._jit.tuples import add_scaled, add_scaled_where, rk4_combination


@njit(cache=True, inline="always")
def explicit_euler_step(state, derivative, h):
    """Explicit Euler, eq. (30): the state one step of ``h`` seconds later.

    Every new value uses the previous sample only: positions advance with the
    previous velocity and angles with the previous body rates, as in the
    author's script.

    Parameters
    ----------
    state, derivative : tuple of float
        State and its time derivative at the current sample.
    h : float
        Step size (s).

    Returns
    -------
    tuple of float
        ``state + h * derivative``.
    """
    return add_scaled(state, h, derivative)


@njit(cache=True, inline="always")
def euler_step(f, x, t, h, context):
    """One explicit Euler step of ``x' = f(x, t, context)``, eq. (30)."""
    return explicit_euler_step(x, f(x, t, context), h)


@njit(cache=True, inline="always")
def semi_implicit_euler_step(f, x, t, h, context, velocity_mask, position_mask):
    """One semi-implicit (symplectic) Euler step.

    Entries flagged in ``velocity_mask`` (velocities, body rates, rotor speeds)
    advance first with the derivative at ``x``; those flagged in
    ``position_mask`` (positions and attitude) then advance with the
    derivative evaluated at the new velocities. The two masks partition the state.
    """
    velocities_first = add_scaled_where(velocity_mask, x, h, f(x, t, context))
    return add_scaled_where(position_mask, velocities_first, h, f(velocities_first, t, context))


@njit(cache=True, inline="always")
def rk4_step(f, x, t, h, context):
    """One classic fourth-order Runge-Kutta step with the context held over the step."""
    half = real(0.5, h) * h
    k1 = f(x, t, context)
    k2 = f(add_scaled(x, half, k1), t + half, context)
    k3 = f(add_scaled(x, half, k2), t + half, context)
    k4 = f(add_scaled(x, h, k3), t + h, context)
    return rk4_combination(x, h, k1, k2, k3, k4)
