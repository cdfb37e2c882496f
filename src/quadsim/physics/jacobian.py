"""Jacobians of the seed's Euler-angle rigid body, eqs. (16), (19), (24), about a point.

x' = f(x, u) becomes x' ≈ f(x0, u0) + A (x - x0) + B (u - u0). The Jacobians come
from central differences refined by Richardson extrapolation (Ridders' algorithm),
which also estimates their error; the model is the one compiled in
:func:`quadsim.physics.dynamics.euler_body_derivative`, not written again here.

This is the pure computation behind :func:`quadsim.analysis.linearisation.linearize`;
it lives here, below the controllers, so that a controller designed on the model
(the LQR of :mod:`quadsim.control.lqr`) can linearise it while its constants are packed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from quadsim._jit import layout
from quadsim._util.validation import require_floats
from quadsim.physics.dynamics import euler_body_derivative

#: Methods of :func:`body_jacobians`.
METHODS = ("richardson", "central")

# Ridders' algorithm (Numerical Recipes, dfridr): each step divides h by _SHRINK; the
# tableau stops when a new order is worse than the best by _SAFE.
_SHRINK = 1.4
_TABLEAU = 10
_SAFE = 2.0
# The first (largest) step, relative to max(1, |value|): large enough that the
# extrapolation, not rounding, sets the error (about 1e-12 here).
_FIRST_STEP = 0.1
# Plain central differences: the step that balances truncation and rounding for O(1) terms.
_CENTRAL_STEP = 1e-6
# An operating point this close to cos(theta) = 0 (rad) is refused: eq. (19) is singular there.
_GIMBAL_MARGIN = 1e-6


class BodyJacobians(NamedTuple):
    """A, B and the drift of the body at an operating point (see :func:`body_jacobians`)."""

    A: np.ndarray  #: (12, 12) ∂f/∂x
    B: np.ndarray  #: (12, 4) ∂f/∂u
    state: np.ndarray  #: (12,) the operating state
    inputs: np.ndarray  #: (4,) the operating inputs U1 (N), U2..U4 (N m)
    derivative: np.ndarray  #: (12,) f(state, inputs)
    A_error: np.ndarray  #: estimated absolute error of A (NaN for ``central``)
    B_error: np.ndarray  #: estimated absolute error of B


def _gimbal_distance(theta: float) -> float:
    """Distance (rad) from theta to the nearest pitch where cos(theta) = 0."""
    return abs(math.remainder(theta - math.pi / 2.0, math.pi))


def _ridders(f, point: np.ndarray, j: int, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Derivative of the vector function ``f`` along coordinate ``j``, with its error estimate.

    Central differences at steps ``step``, ``step/1.4``, ... are extrapolated
    to zero step in a Neville tableau (Ridders' algorithm); for each output the
    entry with the smallest estimated error is kept, and the tableau stops once
    higher orders only get worse.
    """
    n_out = f(point).size
    table = np.empty((_TABLEAU, _TABLEAU, n_out))
    best = np.zeros(n_out)
    error = np.full(n_out, np.inf)
    done = np.zeros(n_out, dtype=bool)
    h = step
    for i in range(_TABLEAU):
        if i:
            h /= _SHRINK
        up, down = point.copy(), point.copy()
        up[j] += h
        down[j] -= h
        # The step actually taken, after rounding of point +- h.
        table[0, i] = (f(up) - f(down)) / (up[j] - down[j])
        if i == 0:
            best[:] = table[0, 0]
            continue
        factor = _SHRINK * _SHRINK
        for k in range(1, i + 1):
            table[k, i] = (table[k - 1, i] * factor - table[k - 1, i - 1]) / (factor - 1.0)
            factor *= _SHRINK * _SHRINK
            estimate = np.maximum(
                np.abs(table[k, i] - table[k - 1, i]), np.abs(table[k, i] - table[k - 1, i - 1])
            )
            better = (estimate <= error) & ~done
            best[better] = table[k, i][better]
            error[better] = estimate[better]
        done |= np.abs(table[i, i] - table[i - 1, i - 1]) >= _SAFE * error
        if done.all():
            break
    return best, error


def body_jacobians(
    par: tuple[float, ...], state, inputs, method: str = "richardson"
) -> BodyJacobians:
    """A and B of the Euler-angle body with vehicle parameters ``par`` about (state, inputs).

    Parameters
    ----------
    par : tuple of float
        Vehicle parameters in the kernel layout (:meth:`VehicleParams.to_array`).
    state : sequence of 12 float
        Operating state (order :data:`quadsim._jit.layout.STATE_NAMES`; m, m/s, rad, rad/s).
    inputs : sequence of 4 float
        Operating inputs U1 (N), U2, U3, U4 (N m).
    method : {"richardson", "central"}
        See :func:`quadsim.analysis.linearisation.linearize`.

    Raises
    ------
    ValueError
        For an unknown method, a state or inputs of the wrong length or not finite,
        or a pitch at gimbal lock (cos θ = 0, where eq. (19) is singular).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}; got {method!r}")
    x0 = require_floats("state", state, layout.STATE_NAMES)
    u0 = require_floats("inputs", inputs, layout.INPUT_NAMES)
    distance = _gimbal_distance(x0[layout.THETA])
    if distance < _GIMBAL_MARGIN:
        raise ValueError(
            f"state.theta = {x0[layout.THETA]!r} is at gimbal lock (cos theta = 0): "
            "eq. (19) is singular there"
        )
    par = tuple(float(v) for v in par)
    n_x, n_u = layout.N_STATE, layout.N_INPUT

    def f(point: np.ndarray) -> np.ndarray:
        values = point.tolist()
        return np.array(euler_body_derivative(tuple(values[:n_x]), tuple(values[n_x:]), par))

    point = np.array((*x0, *u0))
    jacobian = np.empty((n_x, n_x + n_u))
    error = np.full((n_x, n_x + n_u), np.nan)
    for j in range(n_x + n_u):
        scale = max(1.0, abs(point[j]))
        if method == "central":
            h = _CENTRAL_STEP * scale
            up, down = point.copy(), point.copy()
            up[j] += h
            down[j] -= h
            jacobian[:, j] = (f(up) - f(down)) / (up[j] - down[j])
            continue
        step = _FIRST_STEP * scale
        if j == layout.THETA:
            # Keep every evaluation on this side of the singularity of eq. (19).
            step = min(step, 0.25 * distance)
        jacobian[:, j], error[:, j] = _ridders(f, point, j, step)
    return BodyJacobians(
        A=jacobian[:, :n_x],
        B=jacobian[:, n_x:],
        state=np.array(x0),
        inputs=np.array(u0),
        derivative=f(point),
        A_error=error[:, :n_x],
        B_error=error[:, n_x:],
    )
