"""An adaptive reference solution, for validation only: scipy's DOP853 at rtol 1e-10.

The plant is integrated by :func:`scipy.integrate.solve_ivp` between control
samples, with the control held, so the result differs from the compiled
integrators only by their truncation error: the order-of-convergence tests
measure against it. Control, sensing, allocation and logging are the very
functions of the compiled loop (:mod:`quadsim.engine.kernels`), called from Python.

It is slow (a Python call per right-hand-side evaluation) and deterministic:
turbulence and sensor noise are refused. Deterministic wind is evaluated at
the solver's own times rather than held over plant steps.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadsim._jit import layout
from quadsim.engine import kernels
from quadsim.engine.kernels import command_rotors, complete_log, ended, initial_state
from quadsim.engine.plant import (
    PlantContext,
    finish_step,
    observe,
    plant_derivative,
    rotors_of,
    store_quaternion,
)
from quadsim.physics.params import Preset
from quadsim.physics.wind import deterministic_wind
from quadsim.sim.flight_arrays import build_result, kernel_arguments
from quadsim.sim.options import ModelOptions
from quadsim.sim.result import SimulationResult
from quadsim.sim.scenario import StepScenario

# The loop's own functions, callable from Python. The loops compile them without a
# CPython wrapper (unboxing a FlightSetup is seconds of compiling), so these twins
# are compiled only when the reference integrator runs.


@njit(cache=True)
def _prepare(inputs, h, general):
    return kernels.prepare(inputs, h, general)


@njit(cache=True)
def _control_update(k, t, observed, memory, setup, setpoint, reference, open_loop, law):
    return kernels.control_update(
        k, t, observed, memory, setup, setpoint, reference, open_loop, law
    )


@njit(cache=True)
def _log_sample(log, k, observed, rotors, u, w_sq, saturated, wind, mixer, rotors_model,
                has_wind):  # fmt: skip
    kernels.log_sample(log, k, observed, rotors, u, w_sq, saturated, wind, mixer, rotors_model,
                       has_wind)  # fmt: skip


#: Tolerances of the reference solution.
REFERENCE_RTOL = 1e-10
REFERENCE_ATOL = 1e-12


def simulate_reference(
    chosen: Preset,
    scenario: StepScenario,
    options: ModelOptions,
    rtol: float = REFERENCE_RTOL,
    atol: float = REFERENCE_ATOL,
) -> SimulationResult:
    """Fly ``scenario`` with the adaptive reference integrator; see the module docstring.

    Raises
    ------
    ValueError
        If scipy is missing. (ModelOptions already refuses turbulence and sensor
        noise with this integrator.)
    """
    try:
        from scipy.integrate import solve_ivp
    except ImportError as error:  # pragma: no cover - scipy is a test dependency
        raise ValueError("integrator 'reference' needs scipy: pip install scipy") from error
    call = kernel_arguments(chosen, scenario, options)
    inputs, tables, log = call.inputs, call.tables, call.log
    setpoints = call.setpoints  # every sample: this integrator logs them all
    general = len(call.variant.general)
    h = call.h
    setup = _prepare(inputs, h, general)
    has_wind = tables.wind_events.shape[0] > 0
    decimation = int(inputs.options[layout.OPT_CONTROL_DECIMATION])
    n = log.shape[0]

    x = tuple(float(v) for v in inputs.x0)
    # The compiled loop's own start: its controller memory (no turbulence: refused here).
    start = initial_state(x, setup, inputs.initial_euler, tables)
    observed, memory = start.observed, start.memory
    status, n_valid, bad = layout.STATUS_OK, n, -1
    for k0 in range(0, n, decimation):
        t0 = k0 * h
        observed = observe(x, observed)
        bad, u, w_sq, saturated, memory = _control_update(
            k0,
            t0,
            observed,
            memory,
            setup,
            tuple(float(v) for v in setpoints[k0]),
            tables.reference,
            tables.open_loop,
            call.law,
        )
        if bad >= 0:
            status, n_valid = layout.STATUS_NONFINITE, k0
            break
        x = command_rotors(x, memory.w_command, setup, k0)
        command = u + memory.w_command
        k_end = min(k0 + decimation, n)

        def context_at(t, command=command):
            wind = deterministic_wind(tables.wind_events, t) if has_wind else (0.0, 0.0, 0.0)
            return PlantContext(
                command=command, wind=wind, par=setup.par, phys=setup.phys,
                options=setup.options, mixer=setup.mixer, general=call.variant.general,
            )  # fmt: skip

        solution = None
        if k0 < n - 1:
            solution = solve_ivp(
                lambda t, y, context_at=context_at: np.array(
                    plant_derivative(tuple(y), t, context_at(t))
                ),
                (t0, k_end * h if k_end < n else (n - 1) * h),
                np.array(x),
                method="DOP853",
                rtol=rtol,
                atol=atol,
                dense_output=True,
            )
        observed_k = observed
        for k in range(k0, k_end):
            xk = x
            if k > k0:
                xk = tuple(solution.sol(k * h))
                observed_k = observe(xk, observed_k)
            wind = context_at(k * h)[1]
            _log_sample(log, k, observed_k, rotors_of(xk), u, w_sq, saturated, wind, setup.mixer,
                        setup.rotors_model, has_wind)  # fmt: skip
            store_quaternion(log, k, layout.LOG_QUATERNION, xk)
        if solution is None:
            break
        end = solution.y[:, -1]
        if not solution.success or not np.all(np.isfinite(end)):
            status, n_valid = layout.STATUS_NONFINITE, k_end
            bad = int(np.flatnonzero(~np.isfinite(end))[0]) if not np.all(np.isfinite(end)) else 0
            break
        x, out_of_domain = finish_step(tuple(float(v) for v in end), setup.phys)
        if out_of_domain:
            status, n_valid, bad = layout.STATUS_GIMBAL_LOCK, k_end, layout.THETA
            break
        if k_end >= n:
            break
    complete_log(log, n_valid, inputs.options[layout.OPT_ACTUATOR] == layout.ACTUATOR_IDEAL)
    return build_result(chosen, call, ended(status, n_valid, bad))
