"""Compiled time loops: the only hot loops in quadsim.

:func:`fly_euler` and :func:`fly_quaternion` run one flight of the Euler-angle
or the quaternion plant. Both call the one compiled loop :func:`fly`, which numba
specialises for each plant's state (see the end of :mod:`quadsim.engine.plant`),
so every option (integrator, control rate, controller, actuator,
aerodynamics, wind, sensors) exists once, in one loop, for both bodies. Per sample k the loop

1. observes the plant (the Euler-angle state and the quaternion), samples the onboard
   sensors that read the state and, if the controllers fly on an estimate, runs the
   estimator (:mod:`quadsim.engine.onboard`);
2. on control samples: adds sensor noise to what the controller sees, runs the
   controller (or reads the open-loop table), and turns U1..U4 into rotor
   speed commands (ideal actuator, or allocation within the speed limits), then samples
   the accelerometer, which reads the specific force of those inputs;
3. logs the sample (every ``record_every``-th sample into the next row of the
   log) and, when asked, accumulates its step metrics
   (:mod:`quadsim.engine.accumulators`), so that a decimated log loses no metric;
4. advances the turbulence and integrates the plant one step with the control
   held, then checks that the state is finite and within its body's domain.

The entry points take the named bundles of :mod:`quadsim.engine.inputs`
(``fly_euler(variant, inputs, tables, settings, out)``), built by field name.
Inside, state, inputs and parameters travel as tuples of floats, so the loop
body works in registers; arrays appear only as read-only tables and the
caller's preallocated log. Loops never allocate their outputs or read files,
which keeps them usable from a batched driver and portable to other backends.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.core.errors import TypingError
from numba.extending import overload

from quadsim._jit import layout
from quadsim._jit.layout import (
    N_CTRL,
    N_EULER_PLANT,
    N_GAIN,
    N_OPTION,
    N_PARAM,
    N_PHYS,
    N_QUATERNION_PLANT,
    N_ROTOR,
    N_SETPOINT,
    N_STATE,
)
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.rng import normal_pair, stream_key
from quadsim._jit.tuples import all_finite, as_rows, as_tuple, first_nonfinite
from quadsim.control.config import PID, PID_CHANNEL
from quadsim.control.controllers import (
    attitude_thrust_control,
    seed_pd_control,
    thrust_rates_control,
)
from quadsim.control.custom import ControlInput, law_at
from quadsim.control.dispatch import feedback_control
from quadsim.control.estimation.config import E
from quadsim.engine.accumulators import (
    MEASURE_NONE,
    MEASURE_SEED,
    accumulate,
    accumulate_seed,
    accumulate_tracking,
    start_accumulators,
)
from quadsim.engine.integrators import euler_step, rk4_step, semi_implicit_euler_step
from quadsim.engine.onboard import SENSING, after_control, before_control
from quadsim.engine.plant import (
    PlantStep,
    applied_inputs,
    euler_plant_derivative,
    finish_step,
    observe,
    pick_by_body,
    plant_context,
    plant_derivative,
    position_mask,
    quaternion_plant_derivative,
    rotors_of,
    store_quaternion,
    velocity_mask,
    with_rotors,
)
from quadsim.engine.sensing import NO_SENSOR_KEYS, NO_SENSOR_STATE, sensor_keys
from quadsim.physics.actuators import allocate, mix, rotor_speeds
from quadsim.physics.dynamics import quaternion_from_euler
from quadsim.physics.ground import CONTACT_LANDED, CONTACT_NONE, ground_contact
from quadsim.physics.sensors import EVERY
from quadsim.physics.wind import (
    TURBULENCE_STREAM,
    deterministic_wind,
    dryden_initial,
    dryden_output,
    dryden_step,
)

#: Random stream of the sensor noise (turbulence uses wind.TURBULENCE_STREAM).
SENSOR_STREAM = 1
#: Where the PID's altitude integral starts (its block's integral0, quadsim.control.config).
_ALTITUDE_INTEGRAL0 = layout.CTRL_BLOCK + PID["altitude"] + PID_CHANNEL["integral0"]


class FlightSetup(NamedTuple):
    """The constants of one flight, as the loop's functions take them (tuples and numbers)."""

    options: tuple  #: layout.OPT_* integer options
    par: tuple  #: vehicle parameters, layout.PAR_*
    control_par: tuple  #: the vehicle as the controllers assume it (their mass)
    ctrl: tuple  #: the assumed mass, then the flying controller's block (layout.CTRL_BLOCK)
    gains: tuple  #: PD gains, layout.KP_* / KD_*
    phys: tuple  #: further physical constants, layout.PHYS_*
    mixer: tuple  #: allocation matrix, row by row
    mixer_inv: tuple  #: its inverse
    step: tuple  #: z (m), phi, theta, psi (rad) desired from the step's sample on
    h_control: float  #: control interval (s)
    controller: int  #: layout.CONTROLLER_* code
    tracking: bool  #: the controller tracks the reference trajectory
    integrator: int  #: layout.INTEGRATOR_* code
    general: bool  #: the loop's ``general`` tag is 1: options beyond the seed's may be on
    rotors_model: bool  #: the rotor actuator (not the seed's ideal one)
    lag: bool  #: rotors with a first-order lag
    gyroscopic: bool  #: gyroscopic torque on
    use_sensors: bool  #: sensor noise or bias on
    sensors: tuple  #: (noise std, bias) per state
    sensor_key: int  #: key of the sensor noise stream
    turbulence: bool  #: Dryden turbulence on
    turbulence_key: int  #: key of the turbulence's random stream
    sensing: bool  #: onboard sensors fitted (quadsim.engine.sensing; their block: FlightLog)
    sensor_keys: tuple  #: the sensors' streams and the estimator's (sensing.sensor_keys)
    estimating: bool  #: the controllers fly on an estimate (quadsim.engine.estimating)


class ControllerMemory(NamedTuple):
    """What :func:`control_update` keeps from one control sample to the next."""

    measured: tuple  #: the measurement at the last control sample (12 floats)
    table_row: int  #: the open-loop table's row
    w_command: tuple  #: the rotor speed command (rad/s), held like U1..U4
    controller_state: tuple  #: the controller's own state, layout.N_CONTROLLER_STATE floats


class FlightEnd(NamedTuple):
    """How a flight's loop ended: what :func:`fly_euler` returns and each batched vehicle
    reports."""

    status: int  #: layout.STATUS_*
    #: valid samples from sample 0 (complete and valid; the log holds those logged)
    samples: int
    #: on STATUS_NONFINITE or STATUS_GIMBAL_LOCK, the state index concerned,
    #: layout.N_STATE + j for input j, or layout.N_STATE + layout.N_INPUT + j for the
    #: squared speed of rotor j; else -1
    bad_index: int
    touchdown_time: float  #: s, of the touchdown that ended a landed or crashed flight; else NaN
    touchdown_speed: float  #: m/s, the descent speed of that touchdown; else NaN


@njit(cache=True, inline="always")
def ended(status, samples, bad_index):
    """The :class:`FlightEnd` of a flight that did not end at a touchdown."""
    return FlightEnd(
        status=status, samples=samples, bad_index=bad_index, touchdown_time=math.nan,
        touchdown_speed=math.nan,
    )  # fmt: skip


def replaced(bundle, changes):
    """``bundle`` (a named tuple) with the fields that the named tuple ``changes`` has
    taken from it: ``bundle._replace(**changes._asdict())``, which numba 0.68 lacks.

    Lets a compiled caller derive a bundle from another without listing its fields.
    """
    return bundle._replace(**changes._asdict())


@overload(replaced, inline="always")
def _replaced(bundle, changes):
    if not isinstance(bundle, types.BaseNamedTuple) or not isinstance(
        changes, types.BaseNamedTuple
    ):
        raise TypingError("replaced(bundle, changes) takes two named tuples")
    unknown = set(changes.fields) - set(bundle.fields)
    if unknown:
        raise TypingError(f"replaced: {bundle.instance_class.__name__} has no {sorted(unknown)}")
    # The constructor's arguments, generated from the two types' field names: numba takes
    # no ** in compiled code.
    arguments = ", ".join(
        f"{name}=changes.{name}" if name in changes.fields else f"{name}=bundle.{name}"
        for name in bundle.fields
    )
    scope = {"cls": bundle.instance_class}
    exec(f"def impl(bundle, changes):\n    return cls({arguments})\n", scope)
    return scope["impl"]


def switch_tag(code: int) -> tuple:
    """A tuple of length ``code``: how a compile-time switch is passed to the loop."""
    return (0,) * int(code)


@njit(cache=True, inline="always")
def store(log, k, column, values):
    """Copy a tuple of floats into row ``k`` of ``log`` from ``column`` on."""
    for i in range(len(values)):
        log[k, column + i] = values[i]


@njit(cache=True, inline="always")
def signed_sqrt(values):
    """sign(v) sqrt(|v|) of a 4-tuple: a rotor speed that shows an infeasible request."""
    return (
        math.copysign(math.sqrt(abs(values[0])), values[0]),
        math.copysign(math.sqrt(abs(values[1])), values[1]),
        math.copysign(math.sqrt(abs(values[2])), values[2]),
        math.copysign(math.sqrt(abs(values[3])), values[3]),
    )


@njit(cache=True, inline="always")
def table_row(table, t, row):
    """Advance ``row`` to the last row of ``table`` whose time (column 0) is <= t."""
    while row + 1 < table.shape[0] and table[row + 1, 0] <= t + 1e-12:
        row += 1
    return row


@njit(cache=True, inline="always")
def noisy(state, sigma, bias, key, sample):
    """What the sensors report: the state plus bias and seeded Gaussian noise.

    Draw i of control sample j uses counter 6 j + i // 2 of the sensor stream,
    so the noise of a sample is a pure function of (seed, j).
    """
    n = (
        normal_pair(key, 6 * sample), normal_pair(key, 6 * sample + 1),
        normal_pair(key, 6 * sample + 2), normal_pair(key, 6 * sample + 3),
        normal_pair(key, 6 * sample + 4), normal_pair(key, 6 * sample + 5),
    )  # fmt: skip
    return (
        state[0] + bias[0] + sigma[0] * n[0][0], state[1] + bias[1] + sigma[1] * n[0][1],
        state[2] + bias[2] + sigma[2] * n[1][0], state[3] + bias[3] + sigma[3] * n[1][1],
        state[4] + bias[4] + sigma[4] * n[2][0], state[5] + bias[5] + sigma[5] * n[2][1],
        state[6] + bias[6] + sigma[6] * n[3][0], state[7] + bias[7] + sigma[7] * n[3][1],
        state[8] + bias[8] + sigma[8] * n[4][0], state[9] + bias[9] + sigma[9] * n[4][1],
        state[10] + bias[10] + sigma[10] * n[5][0], state[11] + bias[11] + sigma[11] * n[5][1],
    )  # fmt: skip


@njit(cache=True, inline="always")
def control_parameters(par, mass):
    """The vehicle parameters a controller sees: the eight physical entries
    (layout.PARAM_FIELDS), with the mass it assumes (kg) in place of the vehicle's."""
    return (mass, par[1], par[2], par[3], par[4], par[5], par[6], par[7])


@njit(cache=True, inline="always")
def has_lag(rotors_model, phys):
    """True for rotors with a first-order lag (a positive time constant)."""
    return rotors_model and phys[layout.PHYS_MOTOR_TAU] > 0.0


@compiled_once()
def prepare(inputs, h, general):
    """The per-flight constants of the loop as a :class:`FlightSetup`.

    Compiled once for every body and variant and inlined by LLVM, which then
    drops the loads of the constants a flight's loop never reads (the stepper
    prepares each vehicle at every period).

    ``inputs`` is the flight's :class:`~quadsim.engine.inputs.FlightInputs`, ``h``
    the plant step (s) and ``general`` the code of the ``general`` tag.
    """
    inline_in_llvm()
    options = as_tuple(inputs.options, N_OPTION)
    par = as_tuple(inputs.par, N_PARAM)
    phys = as_tuple(inputs.phys, N_PHYS)
    ctrl = as_tuple(inputs.ctrl, N_CTRL)
    controller = options[layout.OPT_CONTROLLER]
    # Computed before the call: numba takes no control flow inside keyword arguments.
    rotors_model = general != 0 and options[layout.OPT_ACTUATOR] == layout.ACTUATOR_ROTORS
    lag = has_lag(rotors_model, phys)
    gyroscopic = general != 0 and options[layout.OPT_GYROSCOPIC] != 0
    use_sensors = general != 0 and options[layout.OPT_SENSORS] != 0
    turbulence = general != 0 and options[layout.OPT_TURBULENCE] != 0
    sensing = general >= SENSING and inputs.sensor_block[EVERY] > 0.0
    estimating = sensing and inputs.estimator_block[E.type] != 0.0
    # The streams' keys only where sensors sample (the stepper prepares every period).
    keys = sensor_keys(options[layout.OPT_SENSOR_SEED]) if sensing else NO_SENSOR_KEYS
    return FlightSetup(
        options=options,
        par=par,
        control_par=control_parameters(par, ctrl[layout.CTRL_MASS]),
        ctrl=ctrl,
        gains=as_tuple(inputs.gains, N_GAIN),
        phys=phys,
        mixer=as_rows(inputs.mixer, N_ROTOR, N_ROTOR),
        mixer_inv=as_rows(inputs.mixer_inv, N_ROTOR, N_ROTOR),
        step=as_tuple(inputs.step, N_SETPOINT),
        h_control=h * options[layout.OPT_CONTROL_DECIMATION],
        controller=controller,
        tracking=options[layout.OPT_TRACKING] != 0,
        integrator=options[layout.OPT_INTEGRATOR],
        general=general != 0,
        rotors_model=rotors_model,
        lag=lag,
        gyroscopic=gyroscopic,
        use_sensors=use_sensors,
        sensors=(as_tuple(inputs.sensors[0], N_STATE), as_tuple(inputs.sensors[1], N_STATE)),
        sensor_key=stream_key(options[layout.OPT_SENSOR_SEED], SENSOR_STREAM),
        turbulence=turbulence,
        turbulence_key=stream_key(options[layout.OPT_TURBULENCE_SEED], TURBULENCE_STREAM),
        sensing=sensing,
        sensor_keys=keys,
        estimating=estimating,
    )


@njit(cache=True, inline="always")
def initial_controller_state(setup, controller):
    """A controller's memory at t = 0; the PID's altitude integral starts at its initial value."""
    start = 0.0
    if controller == layout.CONTROLLER_PID:
        start = setup.ctrl[_ALTITUDE_INTEGRAL0]
    return (start, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def reference_row(reference, k):
    """Row k of the reference table as a tuple (layout.REF_*); row 0 if the table is a stub."""
    i = min(k, reference.shape[0] - 1)
    return (reference[i, 0], reference[i, 1], reference[i, 2], reference[i, 3],
            reference[i, 4], reference[i, 5], reference[i, 6], reference[i, 7],
            reference[i, 8], reference[i, 9])  # fmt: skip


@compiled_once()
def control_update(k, t, observed, memory, setup, setpoint, reference, open_loop, law):
    """Sense, control and allocate at control sample ``k`` (time ``t``).

    Compiled once for every body and variant (nothing here depends on either)
    and inlined by LLVM: not copied by numba into each loop, which took most
    of a loop's compile time.

    Parameters
    ----------
    k : int
        Sample index of the control sample.
    t : float
        Its time (s).
    observed : tuple of float
        What the controllers fly on now: the plant's Euler-angle state, or the
        estimator's estimate of it (:mod:`quadsim.engine.onboard`).
    memory : ControllerMemory
        What the controller keeps between samples.
    setup : FlightSetup
        :func:`prepare` of the flight (its controller among them).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired now (seed PD, PID and LQR).
    reference, open_loop : numpy.ndarray
        The flight's reference trajectory (n, 10) and open-loop tables.
    law : quadsim.control.custom.CompiledLaw
        The flight's registered control law, for CONTROLLER_LAW (NO_LAW if none).

    Returns
    -------
    tuple
        (bad_index or -1, u, w_sq, saturated, memory): the inputs U1..U4, the
        squared rotor speeds they ask for (inverse of eq. (7)), whether the
        allocation cut the request and the new memory, whose ``w_command``
        :func:`command_rotors` gives to the plant. A
        bad index >= 0 names a non-finite input (layout.N_STATE + j) or squared
        rotor speed (+ layout.N_INPUT).
    """
    inline_in_llvm()
    measured_before, table = memory.measured, memory.table_row
    w_command, controller_state = memory.w_command, memory.controller_state
    measured = sensed(observed, setup, k)
    first = k == 0
    controller = setup.controller
    if controller == layout.CONTROLLER_SEED_PD:
        # Not through closed_loop_inputs: the seed's loop ran 15 % slower that way (measured
        # with benchmarks/bench_seed_flight.py), LLVM inlining the call less well.
        u = seed_pd_inputs(measured, measured_before, first, setpoint, setup)
    elif controller != layout.CONTROLLER_NONE:
        u, controller_state = closed_loop_inputs(
            t, first, measured, measured_before, setpoint, reference_row(reference, k),
            controller_state, setup, law,
        )  # fmt: skip
    else:
        table = table_row(open_loop, t, table)
        row = (open_loop[table, 1], open_loop[table, 2], open_loop[table, 3],
               open_loop[table, 4])  # fmt: skip
        u = open_loop_inputs(row, measured, measured_before, first, setup)
    bad, w_sq, saturated, w_command = command_of(u, w_command, setup)
    new_memory = ControllerMemory(
        measured=measured, table_row=table, w_command=w_command,
        controller_state=controller_state,
    )  # fmt: skip
    return bad, u, w_sq, saturated, new_memory


@njit(cache=True, inline="always")
def seed_pd_inputs(measured, measured_before, first, setpoint, setup):
    """U1..U4 of the seed's PD loops, eqs. (25)-(28), with the flight's gains, assumed
    vehicle, thrust law and control interval."""
    return seed_pd_control(
        measured, measured_before, first, setpoint, setup.gains, setup.control_par,
        setup.options[layout.OPT_THRUST_LAW], setup.h_control,
    )  # fmt: skip


@compiled_once()
def closed_loop_inputs(t, first, measured, measured_before, setpoint, reference, controller_state,
                       setup, law):  # fmt: skip
    """U1..U4 of the flight's controller (any but open loop) at one control sample, and the
    controller's new memory: the one call of a controller, from the flight loop
    (:func:`control_update`, which calls the seed's PD itself) and the environments'
    (``setpoints`` action mode).

    Parameters
    ----------
    t : float
        Time of the sample (s).
    first : bool
        The flight's first sample (no previous measurement).
    measured, measured_before : tuple of float
        The measured state now and at the previous control sample (12 each).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired now.
    reference : tuple of float
        The reference trajectory's row now (layout.REF_*).
    controller_state : tuple of float
        The controller's memory (layout.N_CONTROLLER_STATE).
    setup : FlightSetup
        The flight's constants (its controller's code and block among them).
    law : quadsim.control.custom.CompiledLaw
        The flight's law, for CONTROLLER_LAW.
    """
    inline_in_llvm()
    if setup.controller == layout.CONTROLLER_SEED_PD:
        return seed_pd_inputs(measured, measured_before, first, setpoint, setup), controller_state
    sample = ControlInput(
        t=t, h=setup.h_control, first=first, state=measured, previous=measured_before,
        setpoint=setpoint, reference=reference, memory=controller_state, params=setup.ctrl,
        vehicle=setup.control_par,
    )  # fmt: skip
    return feedback_control(setup.controller, sample, law)


@njit(cache=True, inline="always")
def sensed(observed, setup, k):
    """What the controller measures at control sample k: ``observed`` with the sensors'
    noise and bias when the flight has them."""
    if setup.use_sensors:
        decimation = setup.options[layout.OPT_CONTROL_DECIMATION]
        noise, bias = setup.sensors
        return noisy(observed, noise, bias, setup.sensor_key, k // decimation)
    return observed


@njit(cache=True, inline="always")
def open_loop_inputs(row, measured, measured_before, first, setup):
    """U1..U4 of an open-loop row of the flight's kind (layout.OPEN_LOOP_*): the row
    itself, the rotor speeds' loads (eq. (7)), or the thrust-and-rates or the
    thrust-and-attitude inner loop on the measured state."""
    kind = setup.options[layout.OPT_OPEN_LOOP_KIND]
    u = row
    if kind == layout.OPEN_LOOP_ROTOR_SPEEDS:
        u = mix(setup.mixer, (row[0] * row[0], row[1] * row[1], row[2] * row[2],
                              row[3] * row[3]))  # fmt: skip
    elif kind == layout.OPEN_LOOP_THRUST_RATES:
        u = thrust_rates_control(measured, row, setup.gains)
    elif kind == layout.OPEN_LOOP_ATTITUDE_THRUST:
        u = attitude_thrust_control(measured, measured_before, first, row, setup.gains,
                                    setup.h_control)  # fmt: skip
    return u


@njit(cache=True, inline="always")
def command_of(u, w_command, setup):
    """The rotors' command for inputs ``u``: (bad index or -1, the squared rotor speeds
    they ask for, whether the allocation cut them, the rotor speed command).

    ``w_command`` (the previous command) is kept where the actuator needs none.
    """
    phys, mixer, mixer_inv = setup.phys, setup.mixer, setup.mixer_inv
    saturated = False
    # The inverse of eq. (7) (the report's eq. (8) has sign errors).
    w_sq = mix(mixer_inv, u)
    if not all_finite(u):
        return N_STATE + first_nonfinite(u), w_sq, saturated, w_command
    if not all_finite(w_sq):
        return N_STATE + layout.N_INPUT + first_nonfinite(w_sq), w_sq, saturated, w_command
    if setup.rotors_model:
        allocated, saturated = allocate(
            mixer, mixer_inv, u, phys[layout.PHYS_MOTOR_MIN], phys[layout.PHYS_MOTOR_MAX]
        )
        w_command = rotor_speeds(allocated)
    elif setup.gyroscopic:
        # The seed's ideal actuator needs no rotor speeds; the gyroscopic torque does.
        w_command = rotor_speeds((max(w_sq[0], 0.0), max(w_sq[1], 0.0),
                                  max(w_sq[2], 0.0), max(w_sq[3], 0.0)))  # fmt: skip
    return -1, w_sq, saturated, w_command


@njit(cache=True, inline="always")
def command_rotors(x, w_command, setup, k):
    """The plant state ``x`` after control sample ``k`` commanded its rotors ``w_command``.

    Without a lag the rotors follow at once; with one they start at the first command.
    The seed's ideal actuator needs no rotor speeds; the gyroscopic torque does.
    """
    if (setup.rotors_model or setup.gyroscopic) and (not setup.lag or k == 0):
        return with_rotors(x, w_command)
    return x


@compiled_once()
def log_sample(log, k, observed, rotors, u, w_sq, saturated, wind, mixer, rotors_model, has_wind):
    """Log what only the loop knows at sample k; :func:`complete_log` derives the rest.

    The same for both bodies (the loop logs the quaternion plant's quaternion),
    so compiled once and inlined by LLVM.
    """
    inline_in_llvm()
    store(log, k, 0, observed)
    store(log, k, layout.LOG_U, u)
    store(log, k, layout.LOG_W_SQ, w_sq)
    if rotors_model:
        applied = applied_inputs(rotors, u, mixer, layout.ACTUATOR_ROTORS)
        store(log, k, layout.LOG_U_APPLIED, applied)
        store(log, k, layout.LOG_W, rotors)
        log[k, layout.LOG_SATURATED] = 1.0 if saturated else 0.0
    if has_wind:
        store(log, k, layout.LOG_WIND, wind)


@compiled_once()
def current_wind(gust_state, wind_events, dryden_c, t, turbulence):
    """The wind at time t (m/s, Earth frame): the event table's plus the turbulence's."""
    inline_in_llvm()
    gust = (0.0, 0.0, 0.0)
    if turbulence:
        gust = dryden_output(gust_state, dryden_c)
    steady = deterministic_wind(wind_events, t)
    return steady[0] + gust[0], steady[1] + gust[1], steady[2] + gust[2]


@njit(cache=True, inline="always")
def integrate_with_code(code, derivative, x, t, h, context):
    """One step of the rule with layout.INTEGRATOR_* code ``code``, chosen at run time."""
    if code == layout.INTEGRATOR_RK4:
        return rk4_step(derivative, x, t, h, context)
    if code == layout.INTEGRATOR_SEMI_IMPLICIT:
        return semi_implicit_euler_step(
            derivative, x, t, h, context, velocity_mask(x), position_mask(x)
        )
    return euler_step(derivative, x, t, h, context)


def integrate(integrator, derivative, x, t, h, context):
    """One step of the rule with layout.INTEGRATOR_* code ``integrator``.

    ``integrator`` is the code itself, read at run time (the single-flight
    loops), or its :func:`switch_tag`, fixed while compiling (the vectorised
    batch, whose loop over vehicles must not branch).
    """
    code = integrator if isinstance(integrator, int) else len(integrator)
    return integrate_with_code(code, derivative, x, t, h, context)


@overload(integrate, inline="always")
def _integrate(integrator, derivative, x, t, h, context):
    if isinstance(integrator, types.Integer):
        # A branch per step, on a value that never changes: predicted, and cheaper
        # than compiling the loop once per rule.
        return lambda integrator, derivative, x, t, h, context: integrate_with_code(
            integrator, derivative, x, t, h, context
        )
    # A tag: picked while compiling, so only the rule that runs is compiled into the loop.
    code = len(integrator)
    if code == layout.INTEGRATOR_RK4:
        return lambda integrator, derivative, x, t, h, context: rk4_step(
            derivative, x, t, h, context
        )
    if code == layout.INTEGRATOR_SEMI_IMPLICIT:
        return lambda integrator, derivative, x, t, h, context: semi_implicit_euler_step(
            derivative, x, t, h, context, velocity_mask(x), position_mask(x)
        )
    return lambda integrator, derivative, x, t, h, context: euler_step(derivative, x, t, h, context)


@njit(cache=True, inline="always")
def advance_plant(x, t, h, command, wind, plant, derivative=plant_derivative):
    """The plant state one step of ``h`` later, inputs and wind held over the step.

    ``command`` is U1..U4 followed by the four rotor speed commands (rad/s),
    ``wind`` the wind (m/s, Earth frame) and ``plant`` the
    :class:`~quadsim.engine.plant.PlantStep` of the vehicle, whose ``integrator``
    is the rule's code or its :func:`switch_tag` (see :func:`integrate`).
    ``derivative`` is :func:`quadsim.engine.plant.plant_derivative` or its inlined twin.
    """
    context = plant_context(command, wind, plant)
    return integrate(plant.integrator, derivative, x, t, h, context)


@compiled_once()
def _step_euler_plant(x, t, h, command, wind, plant):
    """One step of the Euler-angle plant (see :func:`step_plant`)."""
    inline_in_llvm()
    context = plant_context(command, wind, plant)
    return integrate_with_code(plant.integrator, euler_plant_derivative, x, t, h, context)


@compiled_once()
def _step_quaternion_plant(x, t, h, command, wind, plant):
    """One step of the quaternion plant (see :func:`step_plant`)."""
    inline_in_llvm()
    context = plant_context(command, wind, plant)
    return integrate_with_code(plant.integrator, quaternion_plant_derivative, x, t, h, context)


def step_plant(x, t, h, command, wind, plant):
    """The plant state one step of ``h`` later (see :func:`advance_plant`), for the
    single-flight loops: the derivative is called, not inlined.

    Compiled once per body and ``general`` tag, with every integrator, and inlined
    by LLVM into the loop.
    """
    return advance_plant(x, t, h, command, wind, plant)


@overload(step_plant, inline="always")
def _step_plant(x, t, h, command, wind, plant):
    def euler(x, t, h, command, wind, plant):
        return _step_euler_plant(x, t, h, command, wind, plant)

    def quaternion(x, t, h, command, wind, plant):
        return _step_quaternion_plant(x, t, h, command, wind, plant)

    return pick_by_body(x, euler, quaternion)


@compiled_once()
def measure_sample(acc, v, k, k0, observed, stepped, thresholds, reference, tracking, measure):
    """Accumulate sample k's step metrics (and the seed's, and tracking's) into column v.

    The same for every body and variant: compiled once, inlined by LLVM.
    """
    inline_in_llvm()
    accumulate(acc, v, k, k0, observed, stepped, thresholds, reference, tracking)
    if measure == MEASURE_SEED:
        accumulate_seed(acc, v, k, observed, stepped, thresholds)
        if tracking:
            accumulate_tracking(acc, v, k, observed, reference)


@compiled_once()
def turbulence_step(gust, phi, chol, key, k):
    """:func:`quadsim.physics.wind.dryden_step`, compiled once and inlined by LLVM."""
    inline_in_llvm()
    return dryden_step(gust, phi, chol, key, k)


class LoopState(NamedTuple):
    """What the time loop carries from one sample to the next: the whole state of a flight.

    :func:`fly_samples` takes one and gives the next; the stepper
    (:mod:`quadsim.engine.stepping`) keeps it in an array between calls.
    """

    x: tuple  #: the plant state (body and rotor speeds)
    observed: tuple  #: the Euler-angle state at the last sample (angle continuity)
    memory: ControllerMemory  #: what control_update keeps
    u: tuple  #: U1..U4 of the last control sample
    w_sq: tuple  #: the squared rotor speeds they ask for
    saturated: bool  #: whether the allocation cut that request
    gust: tuple  #: the Dryden filter's state
    sensors: tuple  #: the onboard sensors' state (quadsim.engine.sensing)


@njit(cache=True, inline="always")
def initial_state(x, setup, initial_euler, tables):
    """The :class:`LoopState` of a flight at sample 0, from its plant state ``x`` (a tuple)."""
    gust = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if setup.turbulence:
        gust = dryden_initial(tables.dryden[3], setup.turbulence_key)
    observed = as_tuple(initial_euler, N_STATE)
    controller_state = initial_controller_state(setup, setup.controller)
    return LoopState(
        x=x,
        observed=observed,
        memory=ControllerMemory(
            measured=observed,
            table_row=0,
            w_command=(0.0, 0.0, 0.0, 0.0),
            controller_state=controller_state,
        ),
        u=(0.0, 0.0, 0.0, 0.0),
        w_sq=(0.0, 0.0, 0.0, 0.0),
        saturated=False,
        gust=gust,
        sensors=NO_SENSOR_STATE,  # started at sample 0 by sensing.sensors_at
    )


@njit(cache=True, inline="always")
def fly_samples(state, k_begin, k_end, variant, setup, tables, law, settings, out):
    """Fly samples ``k_begin`` .. ``k_end - 1`` from ``state``: the one time loop of quadsim.

    Each sample is observed, controlled (on control samples), logged and
    measured as asked, then integrated, except the flight's last (sample
    ``settings.n - 1``), which is only observed. The whole-flight loop
    (:func:`fly`) calls it once for samples 0 .. n - 1; the stepper calls it for
    one period at a time, with the state kept in between, and gets the same
    numbers bit for bit.

    Two things are fixed while compiling, because they change what every step
    computes: the body (the length of ``state.x``) and whether any option beyond
    the seed's model is on (``variant.general``): with ``general = 0`` (the seed's
    ideal actuator, no drag, wind, gyroscopic torque or sensor model) the loop does
    only what the seed's model needs. The controller and the integrator are read
    from ``setup`` at run time, a branch that always goes the same way.

    Parameters
    ----------
    state : LoopState
        The flight at sample ``k_begin``.
    k_begin, k_end : int
        The samples to fly.
    variant, tables, settings
        As for :func:`fly_euler`; ``settings.record_every`` 0 logs nothing.
    setup : FlightSetup
        :func:`prepare` of the flight.
    out : quadsim.engine.inputs.FlightLog
        Where samples are logged (from row 0 at sample 0) and metrics accumulated.

    Returns
    -------
    end : FlightEnd
        How the samples ended; ``end.samples`` is ``k_end`` (at most n) unless the
        flight stopped.
    state : LoopState
        The state at the next sample (at the failing one if it stopped).
    """
    h, n, k0 = settings.h, settings.n, settings.k0
    record_every, measure, thresholds = settings.record_every, settings.measure, settings.thresholds
    reference, open_loop, wind_events = tables.reference, tables.open_loop, tables.wind_events
    dryden_phi, dryden_chol, dryden_c, _ = tables.dryden
    log, acc, v = out.log, out.acc, out.column
    options, phys = setup.options, setup.phys
    decimation = options[layout.OPT_CONTROL_DECIMATION]
    tracking, stepped = setup.tracking, setup.step
    turbulence = setup.turbulence
    has_wind = setup.general and (turbulence or wind_events.shape[0] > 0)
    still = (0.0, 0.0, 0.0, 0.0)
    x, observed, memory = state.x, state.observed, state.memory
    u, w_sq, saturated, gust = state.u, state.w_sq, state.saturated, state.gust
    sensors = state.sensors
    wind = (0.0, 0.0, 0.0)
    # The log's next row, and the sample it is for (logging starts at sample 0). int64,
    # not the literal 0: numba would compile log_sample for each type the row takes.
    row = np.int64(0)
    row_sample = np.int64(0)
    plant = PlantStep(
        par=setup.par, phys=phys, options=options, mixer=setup.mixer,
        integrator=setup.integrator, general=variant.general,
    )  # fmt: skip
    ground = len(variant.general) > 0 and options[layout.OPT_GROUND] != 0
    end = ended(layout.STATUS_OK, min(k_end, n), -1)
    for k in range(k_begin, k_end):
        t = k * h
        observed = observe(x, observed)
        # The sensors that read the state, and the estimate the controllers fly on, if any
        # (quadsim.engine.onboard): the truth where the flight has no estimator.
        sensors, flown_on = before_control(variant.general, k, t, h, x, observed,
                                           memory.measured, sensors, plant, setup, out)  # fmt: skip
        if k % decimation == 0:
            setpoint = stepped if k >= k0 else still
            bad, u, w_sq, saturated, memory = control_update(
                k, t, flown_on, memory, setup, setpoint, reference, open_loop, law
            )
            if bad >= 0:
                end = ended(layout.STATUS_NONFINITE, k, bad)
                break
            x = command_rotors(x, memory.w_command, setup, k)
        if has_wind:
            wind = current_wind(gust, wind_events, dryden_c, t, turbulence)
        sensors = after_control(variant.general, k, t, h, x, observed, u + memory.w_command, wind,
                                plant, sensors, setup, out)  # fmt: skip
        if record_every > 0 and k == row_sample:
            log_sample(log, row, observed, rotors_of(x), u, w_sq, saturated, wind, setup.mixer,
                       setup.rotors_model, has_wind)  # fmt: skip
            store_quaternion(log, row, layout.LOG_QUATERNION, x)
            row += 1
            row_sample += record_every
        if measure != MEASURE_NONE:
            # The sample is valid: its control was finite (a step that fails counts from k + 1).
            measure_sample(acc, v, k, k0, observed, stepped, thresholds, reference, tracking,
                           measure)  # fmt: skip
        if k == n - 1:
            break

        z_before = x[layout.Z]
        # The rotor speed command is held like U1..U4.
        x = step_plant(x, t, h, u + memory.w_command, wind, plant)
        if turbulence:
            gust = turbulence_step(gust, dryden_phi, dryden_chol, setup.turbulence_key, k)
        if not all_finite(x):
            end = ended(layout.STATUS_NONFINITE, k + 1, first_nonfinite(x))
            break
        x, out_of_domain = finish_step(x, phys)
        if out_of_domain:
            end = ended(layout.STATUS_GIMBAL_LOCK, k + 1, layout.THETA)
            break
        if ground:
            x, contact, descent = ground_contact(x, z_before, phys[layout.PHYS_TOUCHDOWN_SPEED],
                                                 phys[layout.PHYS_GROUND_FRICTION])  # fmt: skip
            if contact != CONTACT_NONE:
                landed = contact == CONTACT_LANDED
                end = FlightEnd(
                    status=layout.STATUS_LANDED if landed else layout.STATUS_CRASHED,
                    samples=k + 1, bad_index=-1, touchdown_time=(k + 1) * h,
                    touchdown_speed=descent,
                )  # fmt: skip
                break
    state = LoopState(
        x=x, observed=observed, memory=memory, u=u, w_sq=w_sq, saturated=saturated, gust=gust,
        sensors=sensors,
    )  # fmt: skip
    return end, state


@njit(cache=True)
def fly(x, variant, inputs, tables, law, settings, out):
    """The whole flight of either plant; see :func:`fly_samples` and :func:`fly_euler`.

    ``x`` is the initial plant state as a tuple (its length picks the body).
    :func:`fly_euler` and :func:`fly_quaternion`, which Python calls, pass
    ``inputs.x0`` as one; a separate compiled entry point per body had cost a
    second whole-program optimisation of each variant.
    """
    setup = prepare(inputs, settings.h, len(variant.general))
    if settings.measure != MEASURE_NONE:
        start_accumulators(out.acc, out.column, settings.thresholds)
    state = initial_state(x, setup, inputs.initial_euler, tables)
    end, _ = fly_samples(state, 0, settings.n, variant, setup, tables, law_at(law), settings, out)
    return end


_FLY_PARAMETERS = """
    Parameters
    ----------
    variant : quadsim.engine.inputs.Variant
        The :func:`switch_tag` of ``general``: 1 if any option beyond the seed's
        model is on (rotor actuator, drag, wind, gyroscopic torque, sensors).
    inputs : quadsim.engine.inputs.FlightInputs
        The flight's arrays: initial state (16 entries for the Euler-angle body, 17
        for the quaternion one), options, parameters, gains, mixer, controller
        constants, sensors and the setpoints after the step.
    tables : quadsim.engine.inputs.FlightTables
        Reference trajectory, open-loop inputs, wind events and turbulence filter.
    law : int
        The :attr:`~quadsim.control.custom.CompiledLaw.address` of the controller's
        compiled law when it has one (a registered controller), else of
        :data:`~quadsim.control.custom.NO_LAW`.
    settings : quadsim.engine.inputs.RunSettings
        Plant step h (s), samples n, the step's sample k0, ``record_every``
        (log samples 0, r, 2 r, ... into consecutive rows; >= 1), what to measure
        (:data:`quadsim.engine.accumulators.MEASURE_NONE`, ``MEASURE_STEP`` or
        ``MEASURE_SEED``) and the metrics' thresholds.
    out : quadsim.engine.inputs.FlightLog
        The preallocated log (ceil(n / record_every), layout.N_LOG) and the
        accumulators with the column to fill when measuring.

    Returns
    -------
    FlightEnd
        The status (layout.STATUS_*), the leading samples flown that are complete
        and valid (the log holds those of them that were logged), the failing
        index and the touchdown's time and speed.
"""


def fly_euler(variant, inputs, tables, law, settings, out):
    x = tuple(inputs.x0[:N_EULER_PLANT].tolist())
    return fly(x, variant, inputs, tables, law, settings, out)


def fly_quaternion(variant, inputs, tables, law, settings, out):
    x = tuple(inputs.x0[:N_QUATERNION_PLANT].tolist())
    return fly(x, variant, inputs, tables, law, settings, out)


fly_euler.__doc__ = "Fly the Euler-angle plant, filling ``out.log``.\n" + _FLY_PARAMETERS
fly_quaternion.__doc__ = "Fly the quaternion plant, filling ``out.log``.\n" + _FLY_PARAMETERS


@njit(cache=True)
def complete_log(log, n_valid, ideal_actuator):
    """Fill the log columns the loop leaves to be derived after the flight.

    Deriving them here keeps work off the loop's critical path: this loop has
    independent iterations and runs at the machine's throughput.

    Parameters
    ----------
    log : numpy.ndarray
        The flight's log, (n, layout.N_LOG).
    n_valid : int
        Rows to complete.
    ideal_actuator : bool
        The seed's actuator flew: the applied inputs are the commanded ones, and
        the logged rotor speed is sign(w^2) sqrt(|w^2|) of the request.
    """
    if not ideal_actuator:
        return
    for k in range(n_valid):
        u = (log[k, layout.LOG_U], log[k, layout.LOG_U + 1], log[k, layout.LOG_U + 2],
             log[k, layout.LOG_U + 3])  # fmt: skip
        w_sq = (log[k, layout.LOG_W_SQ], log[k, layout.LOG_W_SQ + 1],
                log[k, layout.LOG_W_SQ + 2], log[k, layout.LOG_W_SQ + 3])  # fmt: skip
        store(log, k, layout.LOG_U_APPLIED, u)
        store(log, k, layout.LOG_W, signed_sqrt(w_sq))


@njit(cache=True)
def quaternions_of_euler_angles(states):
    """Quaternions (n, 4) of the Euler angles of states (n, 12); for the Euler-angle body's log."""
    out = np.empty((states.shape[0], 4))
    for k in range(states.shape[0]):
        quaternion = quaternion_from_euler(
            states[k, layout.PHI], states[k, layout.THETA], states[k, layout.PSI]
        )
        for i in range(4):
            out[k, i] = quaternion[i]
    return out
