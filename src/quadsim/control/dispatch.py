"""The compiled switch over the feedback controllers: one function for every loop.

The time loops pick their controller at run time, by its layout.CONTROLLER_*
code, instead of compiling one loop per controller; a user's registered law
(CONTROLLER_LAW) is called through the function pointer its flight carries. The
seed's PD, which the seed's own flights run on every sample, is inlined into the loops; every other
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
def feedback_control(controller, c, law):
    """U1..U4 and the new memory of the controller with code ``controller`` (not the seed PD).

    Parameters
    ----------
    controller : int
        layout.CONTROLLER_PID, CONTROLLER_CASCADE, CONTROLLER_GEOMETRIC, CONTROLLER_LQR or
        CONTROLLER_LAW.
    c : quadsim.control.custom.ControlInput
        What the controller reads at this sample (measurement, setpoint, reference row,
        memory, parameters, the vehicle as it assumes it, interval).
    law : quadsim.control.custom.CompiledLaw
        The flight's registered law, called for CONTROLLER_LAW (a function pointer).

    Returns
    -------
    tuple
        (U1..U4, new memory); NaN inputs for an unknown code, which the loop stops on.
    """
    if controller == layout.CONTROLLER_PID:
        return pid_control(c.state, c.previous, c.first, c.setpoint, c.memory, c.params, c.h)
    if controller == layout.CONTROLLER_CASCADE:
        return cascade_control(c.state, c.previous, c.first, c.reference, c.memory, c.params,
                               c.vehicle, c.h)  # fmt: skip
    if controller == layout.CONTROLLER_GEOMETRIC:
        return geometric_control(c.state, c.reference, c.params, c.vehicle), c.memory
    if controller == layout.CONTROLLER_LQR:
        return lqr_control(c.state, c.setpoint, c.params, c.vehicle), c.memory
    if controller == layout.CONTROLLER_LAW:
        return law(c)
    nan = float("nan")
    return (nan, nan, nan, nan), c.memory
