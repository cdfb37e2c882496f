"""Rotors as actuators: speed limits, a documented allocation when a request is
infeasible, and a first-order speed lag.

The seed's actuator is ideal: U1..U4 act as commanded, whatever rotor speeds
they would need. With the ``rotors`` actuator the request goes through
:func:`allocate`, which keeps every rotor within its speed limits and, when
the request cannot be met, gives up the least important parts first:

1. total thrust U1 is clipped to what all rotors between their limits can give;
2. the roll and pitch torques U2, U3 are scaled down together, keeping their
   direction, by the largest factor in [0, 1] that fits;
3. the yaw torque U4 is scaled down by the largest factor that still fits.

This is the usual priority for a multirotor: altitude and attitude before
heading.
"""

from __future__ import annotations

import math

from numba import njit

from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.precision import real


@njit(cache=True, inline="always")
def mix(matrix, w_sq):
    """``matrix @ w_sq`` for a 4x4 matrix given as a tuple of row tuples."""
    m, w = matrix, w_sq
    return (
        m[0][0] * w[0] + m[0][1] * w[1] + m[0][2] * w[2] + m[0][3] * w[3],
        m[1][0] * w[0] + m[1][1] * w[1] + m[1][2] * w[2] + m[1][3] * w[3],
        m[2][0] * w[0] + m[2][1] * w[1] + m[2][2] * w[2] + m[2][3] * w[3],
        m[3][0] * w[0] + m[3][1] * w[1] + m[3][2] * w[2] + m[3][3] * w[3],
    )


@njit(cache=True, inline="always")
def _largest_fraction(base, step, low, high):
    """Largest a in [0, 1] with low <= base_i + a step_i <= high for every rotor i."""
    fraction = 1.0
    for i in range(4):
        if step[i] > 0.0:
            fraction = min(fraction, (high - base[i]) / step[i])
        elif step[i] < 0.0:
            fraction = min(fraction, (low - base[i]) / step[i])
    return max(fraction, 0.0)


@compiled_once(python=True)
def allocate(mixer, mixer_inv, u, w_min, w_max):
    """Squared rotor speeds within the limits that realise ``u`` as far as possible.

    Parameters
    ----------
    mixer, mixer_inv : tuple of tuple of float
        The allocation matrix (4 x 4, row by row) and its inverse.
    u : tuple of float
        Requested U1 (N), U2, U3, U4 (N m).
    w_min, w_max : float
        Rotor speed limits (rad/s), 0 <= w_min < w_max.

    Returns
    -------
    w_sq : tuple of float
        Squared rotor speeds (rad^2/s^2), each within [w_min^2, w_max^2].
    saturated : bool
        True if any part of the request had to be cut (see the module docstring).
    """
    inline_in_llvm()  # compiled once, not copied by numba into every loop variant
    low, high = w_min * w_min, w_max * w_max
    thrust_per_w_sq = mixer[0][0] + mixer[0][1] + mixer[0][2] + mixer[0][3]
    thrust = min(max(u[0], thrust_per_w_sq * low), thrust_per_w_sq * high)
    base = mix(mixer_inv, (thrust, 0.0, 0.0, 0.0))
    roll_pitch = mix(mixer_inv, (0.0, u[1], u[2], 0.0))
    a = _largest_fraction(base, roll_pitch, low, high)
    base = (
        base[0] + a * roll_pitch[0],
        base[1] + a * roll_pitch[1],
        base[2] + a * roll_pitch[2],
        base[3] + a * roll_pitch[3],
    )
    yaw = mix(mixer_inv, (0.0, 0.0, 0.0, u[3]))
    c = _largest_fraction(base, yaw, low, high)
    w_sq = (
        min(max(base[0] + c * yaw[0], low), high),
        min(max(base[1] + c * yaw[1], low), high),
        min(max(base[2] + c * yaw[2], low), high),
        min(max(base[3] + c * yaw[3], low), high),
    )
    saturated = thrust != u[0] or a < 1.0 or c < 1.0
    return w_sq, saturated


@njit(cache=True, inline="always")
def rotor_speeds(w_sq):
    """Rotor speeds (rad/s) from non-negative squared speeds."""
    return (math.sqrt(w_sq[0]), math.sqrt(w_sq[1]), math.sqrt(w_sq[2]), math.sqrt(w_sq[3]))


@njit(cache=True, inline="always")
def motor_lag_rates(w, w_command, time_constant):
    """First-order motor response dw/dt = (w_command - w) / tau (rad/s^2); 0 without lag."""
    zero = real(0.0, time_constant)
    if time_constant <= zero:
        return (zero, zero, zero, zero)
    return (
        (w_command[0] - w[0]) / time_constant,
        (w_command[1] - w[1]) / time_constant,
        (w_command[2] - w[2]) / time_constant,
        (w_command[3] - w[3]) / time_constant,
    )
