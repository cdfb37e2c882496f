"""Compiled time loops: the only hot loops in quadsim.

Each loop runs the per-step pipeline of the design (sense -> control -> mix ->
dynamics -> integrate) by calling the one implementation of each equation in
:mod:`quadsim.dynamics`, :mod:`quadsim.controllers` and
:mod:`quadsim.integrators`. State, inputs and parameters travel as tuples of
floats, so the loop body works in registers; arrays appear only as the
caller's preallocated logs. Loops never allocate their outputs or read files,
which keeps them usable from a batched driver and portable to other backends.
"""

from __future__ import annotations

import math

from numba import njit

from . import layout
from .controllers import seed_pd_control
from .dynamics import euler_body_derivative
from .integrators import explicit_euler_step
from .layout import N_GAIN, N_PARAM, N_STATE
from .tuples import as_tuple


@njit(cache=True, inline="always")
def first_nonfinite(values):
    """Index of the first non-finite entry of a tuple of floats, or -1 if all are finite."""
    for i in range(len(values)):
        if not math.isfinite(values[i]):
            return i
    return -1


@njit(cache=True, inline="always")
def store_row(log, k, values):
    """Copy a tuple of floats into row ``k`` of a 2-D log array."""
    for i in range(len(values)):
        log[k, i] = values[i]


@njit(cache=True, inline="always")
def motor_speeds_squared(mixer_inv, u):
    """Squared rotor speeds that realise the inputs, ``mixer_inv @ u`` (rad^2/s^2).

    ``mixer_inv`` is the inverse of eq. (7) computed from it (the report's
    eq. (8) has sign errors). A negative entry means the request is not
    realisable by rotors that spin one way only; it is returned as is for the
    caller to report.
    """
    return (
        mixer_inv[0, 0] * u[0]
        + mixer_inv[0, 1] * u[1]
        + mixer_inv[0, 2] * u[2]
        + mixer_inv[0, 3] * u[3],
        mixer_inv[1, 0] * u[0]
        + mixer_inv[1, 1] * u[1]
        + mixer_inv[1, 2] * u[2]
        + mixer_inv[1, 3] * u[3],
        mixer_inv[2, 0] * u[0]
        + mixer_inv[2, 1] * u[1]
        + mixer_inv[2, 2] * u[2]
        + mixer_inv[2, 3] * u[3],
        mixer_inv[3, 0] * u[0]
        + mixer_inv[3, 1] * u[1]
        + mixer_inv[3, 2] * u[2]
        + mixer_inv[3, 3] * u[3],
    )


@njit(cache=True)
def fly_seed_pd(x0, setpoints, par, gains, thrust_law, mixer_inv, h, states, inputs, w_sq):
    """Fly the seed's PD-controlled Euler-angle model with explicit Euler steps.

    At every sample k the controller reads the state at k (and at k - 1 for its
    backward differences), the inputs are logged with the squared rotor speeds,
    and the state at k + 1 follows from the state at k alone (eq. (30)).

    Parameters
    ----------
    x0 : numpy.ndarray
        Initial state, shape (12,).
    setpoints : numpy.ndarray
        Setpoints per sample, shape (n, 4): z (m), phi, theta, psi (rad).
    par, gains : numpy.ndarray
        Vehicle parameters (8,) and PD gains (8,) in the kernel layout.
    thrust_law : int
        Altitude thrust law code from :mod:`quadsim.layout`.
    mixer_inv : numpy.ndarray
        Inverse of the allocation matrix, shape (4, 4).
    h : float
        Step size of both the plant and the controller (s).
    states, inputs, w_sq : numpy.ndarray
        Preallocated outputs of shapes (n, 12), (n, 4), (n, 4): the state, the
        control inputs and the squared rotor speeds at each sample.

    Returns
    -------
    status : int
        ``layout.STATUS_OK`` or ``layout.STATUS_NONFINITE``.
    n_valid : int
        Number of leading samples whose state, inputs and rotor speeds are all valid.
    bad_index : int
        On failure, the state index that became non-finite,
        ``layout.N_STATE + j`` for input j, or ``layout.N_STATE + layout.N_INPUT + j``
        for the squared speed of rotor j; -1 on success.
    """
    n = setpoints.shape[0]
    par_t = as_tuple(par, N_PARAM)
    gains_t = as_tuple(gains, N_GAIN)
    state = as_tuple(x0, N_STATE)
    previous = state
    for k in range(n):
        setpoint = (setpoints[k, 0], setpoints[k, 1], setpoints[k, 2], setpoints[k, 3])
        u = seed_pd_control(state, previous, k == 0, setpoint, gains_t, par_t, thrust_law, h)
        store_row(states, k, state)
        bad = first_nonfinite(u)
        if bad >= 0:
            return layout.STATUS_NONFINITE, k, layout.N_STATE + bad
        store_row(inputs, k, u)
        # Finite but huge inputs can still overflow through the large entries of the inverse mixer.
        motors = motor_speeds_squared(mixer_inv, u)
        bad = first_nonfinite(motors)
        if bad >= 0:
            return layout.STATUS_NONFINITE, k, layout.N_STATE + layout.N_INPUT + bad
        store_row(w_sq, k, motors)
        if k == n - 1:
            break
        previous = state
        state = explicit_euler_step(state, euler_body_derivative(state, u, par_t), h)
        bad = first_nonfinite(state)
        if bad >= 0:
            return layout.STATUS_NONFINITE, k + 1, bad
    return layout.STATUS_OK, n, -1
