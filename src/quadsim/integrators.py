"""Time-stepping rules for the compiled loops.

Only the seed's explicit Euler method (eq. (30)) exists so far. Each rule takes
the state and its derivative already evaluated, as tuples, so the same rule
serves any body model.
"""

from __future__ import annotations

from numba import njit

from .tuples import add_scaled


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
