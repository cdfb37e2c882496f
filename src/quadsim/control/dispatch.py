"""The compiled switch over the feedback controllers: one function for every loop.

The time loops pick their controller at run time, by its layout.CONTROLLER_*
code, instead of compiling one loop per controller. The seed's PD, which the
seed's own flights run on every sample, is inlined into the loops; every other
controller is reached through :func:`feedback_control`, a function compiled on
its own, once, and called once per control sample; each controller is compiled on its own
too, and LLVM inlines it into this switch. Every loop variant (both
bodies, with and without the options beyond the seed's model) calls the same
machine code, so a controller costs its compile time once, not once per variant
(``benchmarks/bench_compile.py``). A call per control sample costs a few
nanoseconds against a sample's hundred or more.
"""

from __future__ import annotations

from numba import njit

from quadsim._jit import layout
from quadsim.control.controllers import pid_control
from quadsim.control.lqr import lqr_control
from quadsim.control.position import cascade_control, geometric_control


@njit(cache=True, no_cpython_wrapper=True)
def feedback_control(controller, measured, previous, first, setpoint, reference, memory, ctrl,
                     par, h):  # fmt: skip
    """U1..U4 and the new memory of the controller with code ``controller`` (not the seed PD).

    Parameters
    ----------
    controller : int
        layout.CONTROLLER_PID, CONTROLLER_CASCADE, CONTROLLER_GEOMETRIC or CONTROLLER_LQR.
    measured, previous : tuple of float
        The measured Euler-angle state now and at the previous control sample (12 each).
    first : bool
        True on the first sample (derivatives are zero).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired now (PID and LQR).
    reference : tuple of float
        The reference trajectory's row now (layout.REF_*; cascade and geometric).
    memory : tuple of float
        The controller's own state, layout.N_CONTROLLER_STATE entries.
    ctrl : tuple of float
        Controller parameters (layout.CTRL_*).
    par : tuple of float
        The vehicle as the controllers assume it (layout.PARAM_FIELDS, their mass).
    h : float
        Control interval (s).

    Returns
    -------
    tuple
        (U1..U4, new memory); NaN inputs for an unknown code, which the loop stops on.
    """
    if controller == layout.CONTROLLER_PID:
        return pid_control(measured, previous, first, setpoint, memory, ctrl, h)
    if controller == layout.CONTROLLER_CASCADE:
        return cascade_control(measured, previous, first, reference, memory, ctrl, par, h)
    if controller == layout.CONTROLLER_GEOMETRIC:
        return geometric_control(measured, reference, ctrl, par), memory
    if controller == layout.CONTROLLER_LQR:
        return lqr_control(measured, setpoint, ctrl, par), memory
    nan = float("nan")
    return (nan, nan, nan, nan), memory
