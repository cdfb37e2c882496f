"""Many reinforcement-learning environments advanced one period per call: :func:`step_envs`.

The environments of :mod:`quadsim.envs` hold N vehicles of one model, each
with its own parameters, and advance all of them by one control period per
call: one control sample, then ``substeps`` plant steps with the inputs held.
The state stays in the caller's arrays between calls.

The control sample is the flight loop's own
(:func:`quadsim.engine.kernels.control_update`): the measurement (with the
model's sensor noise), the inputs, then the rotor command. The inputs are those
of the flight's open-loop kind (the action as U1..U4, rotor speeds, thrust and
body rates, or thrust and attitude), or, when the flight has a controller, that
controller's (:func:`~quadsim.engine.kernels.closed_loop_inputs`, a user's law
among them) with the action as its setpoints z, phi, theta, psi; each vehicle
then carries the controller's memory between calls. The default action mode, thrust and
body rates without the model's sensor noise and observing the truth, has a loop of
control samples of its own (the same functions, a smaller setup per vehicle, no
controller; :func:`_step_blocks`).

The plant steps are those of the vectorised batch: vehicles in blocks whose
state sits in a structure-of-arrays table, one loop over the block per plant
step with every function inlined and no branch on vehicle data
(:func:`quadsim.engine.kernels.advance_plant` with the inlined derivative,
:func:`~quadsim.engine.plant.finish_step`,
:func:`~quadsim.physics.ground.ground_contact`), so that LLVM advances several
vehicles per instruction. The vehicles' parameters, constants and allocation
matrices stay in their blocks' lanes between calls (:attr:`Vehicles.constants`,
:func:`write_constants`). Each thread flies one part of the blocks
(:attr:`Period.chunks`), one block after the other, with one setup and one table
(:func:`_step_blocks`). A vehicle that stops (non-finite state, gimbal lock,
touchdown) keeps the state it stopped in; its status says why.

What differs from the whole-flight loop: the wind is sampled at the control
sample and held over the period, like the inputs: the model's wind events,
plus the Dryden turbulence, whose filter steps once per period (its exact
discretisation at the period, :func:`quadsim.physics.wind.dryden_discretisation`,
so the wind series has the Dryden spectrum at the control rate). Each vehicle
carries its filter's state and its random stream's key (:func:`start_gusts`).
Nothing is logged or measured.

The vehicles observe the truth, or (a compile-time tag, a variant of its own) their
onboard sensors or a filter's estimate from them: then each vehicle's sensors sample at
the end of its period, with the period's inputs and wind, and, observing the estimate,
the control sample flies on it (:mod:`quadsim.engine.env_onboard`; the sensors' two
observations share the variant); the truth's variant compiles none of it.

The states are float64 or float32 (the environments' ``precision``): the block's table
takes their type, so float32 states are stepped by float32 plant steps
(:func:`_plant_steps`, a variant of its own with twice the vehicles per vector
instruction; :mod:`quadsim._jit.precision`), while the control sample, once a period,
widens them and computes in float64. The default action mode's sample (thrust and body rates)
is computed in the block's lanes too, several vehicles per vector instruction, from float64
control constants kept in the lanes (:attr:`Vehicles.control`); the others one vehicle at a
time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from quadsim._jit import layout
from quadsim._jit.layout import (
    N_CONTROLLER_STATE,
    N_CTRL,
    N_GAIN,
    N_OPTION,
    N_PARAM,
    N_PHYS,
    N_REFERENCE,
    N_STATE,
)
from quadsim._jit.precision import real
from quadsim._jit.rng import stream_key
from quadsim._jit.tuples import (
    all_finite,
    as_float64,
    as_tuple,
    lane,
    row,
    store_lane,
    store_row,
)
from quadsim.control.controllers import thrust_rates_control
from quadsim.control.custom import law_at
from quadsim.engine.env_observe import end_step, observe_vehicle, reference_target, rewards
from quadsim.engine.env_onboard import GENERAL, fields_of, flown_on, in_block, sample_onboard
from quadsim.engine.inputs import vehicle_inputs
from quadsim.engine.kernels import (
    SENSOR_STREAM,
    advance_plant,
    closed_loop_inputs,
    command_of,
    command_rotors,
    control_parameters,
    has_lag,
    initial_controller_state,
    open_loop_inputs,
    prepare,
    replaced,
    sensed,
)
from quadsim.engine.plant import PlantStep, finish_step, observe, plant_derivative_inlined
from quadsim.engine.vector_width import aligned_empty, aligned_zeros
from quadsim.physics.dynamics import quaternion_from_euler
from quadsim.physics.ground import CONTACT_LANDED, CONTACT_NONE, ground_contact
from quadsim.physics.wind import deterministic_wind, dryden_initial, dryden_output, dryden_step

#: Vehicles per block: a block's table (about 60 rows of ``block`` floats) stays in
#: the level-1 cache; a tuple whose length is the block size, a compile-time constant.
ENV_BLOCK = (0,) * 16
_PARAM = (0.0,) * N_PARAM
_GAIN = (0.0,) * N_GAIN
_CTRL = (0.0,) * N_CTRL
_MEMORY = (0.0,) * N_CONTROLLER_STATE
#: The reference row a setpoint controller is given: no trajectory.
_NO_REFERENCE = (0.0,) * N_REFERENCE
_STATE = (0.0,) * N_STATE
_PHYS = (0.0,) * N_PHYS
_FOUR = (0.0,) * 4
_SIX = (0.0,) * 6
_EIGHT = (0.0,) * 8
_CALM = (0.0, 0.0, 0.0)

#: The table's status of a vehicle that does not move this period (stopped or held).
_NOT_MOVING = -1.0
# A block's table: rows of ``block`` floats.
_T_STATUS = 0
_T_TIME = 1  #: the vehicle's time at the period's start (s)
_T_WIND = 2  #: 3: the wind over the period (m/s, Earth frame)
_T_COMMAND = 5  #: 8: U1..U4, then the rotor speed command (rad/s)
_T_X = _T_COMMAND + 8  #: then the plant state
# A block's constants (Vehicles.constants), rows of ``block`` floats, written when the
# vehicles' parameters change (write_constants), not at every period: their writes were
# a fifth of the control sample's time (benchmarks/ab_env_kernel.py).
_C_PAR = 0
_C_PHYS = _C_PAR + N_PARAM
_C_MIXER = _C_PHYS + N_PHYS  #: 16: the allocation matrix row by row
N_CONSTANT_ROWS = _C_MIXER + 16
# A block's control constants (Vehicles.control), float64 whatever the states' precision, as
# the control sample computes: what the thrust-and-rates sample reads, in lanes. Only the rows
# a sample reads are loaded (a row per entry: the others cost memory, not time).
_K_GAIN = 0
_K_PHYS = _K_GAIN + N_GAIN
_K_MIXER = _K_PHYS + N_PHYS  #: 16: the allocation matrix row by row
_K_MIXER_INV = _K_MIXER + 16  #: 16: its inverse
N_CONTROL_ROWS = _K_MIXER_INV + 16
# The thrust-and-rates sample's rows of its float64 scratch table (per block, per call):
_S_ACTION = 0  #: 4: the vehicle's open-loop row (U1, p, q, r desired)
_S_RUNNING = 4  #: 1.0 for a vehicle that moves this period
_S_FIRST = 5  #: 1.0 at the vehicle's first sample (its rotors start at the command)
_S_TIME = 6  #: the vehicle's time at the period's start (s)
_N_SCRATCH = 7


class Turbulence(NamedTuple):
    """The Dryden turbulence of the environments' vehicles, stepped once per period."""

    on: bool  #: whether it blows
    #: (phi, chol, c, p_inf_chol) of quadsim.physics.wind.dryden_discretisation at the
    #: period (any arrays of those shapes when off)
    dryden: tuple
    gust: np.ndarray  #: (N, 6) each vehicle's filter state, stepped once per call
    keys: np.ndarray  #: (N,) uint64 each vehicle's stream key (:func:`start_gusts`)


class Period(NamedTuple):
    """One control period of :func:`step_envs`: its length and the actions held over it."""

    h: float  #: the plant step (s)
    substeps: int  #: plant steps per call; the control interval is ``substeps * h``
    #: (N, 4) vehicle v's open-loop row (the four values of the model's open-loop kind,
    #: in its units), held over the period
    actions: np.ndarray
    #: (N,) bool: vehicles that do not move this period (their state, sample and
    #: measurement stay as they are)
    held: np.ndarray
    #: the parts the vehicles' blocks are split into, each flown by one call of
    #: :func:`_step_blocks`: numba's thread count (one part per thread)
    chunks: int


class Vehicles(NamedTuple):
    """The environments' vehicles between calls, in the caller's arrays (read and written)."""

    x: np.ndarray  #: (N, len(plant)) the plant states, float64 or float32
    #: (N, 12) the measurement at each vehicle's last control sample (open-loop thrust
    #: and rates observing the truth: as placed, since none is read)
    measured: np.ndarray
    sample: np.ndarray  #: (N,) int64 each vehicle's sample (its time over ``h``)
    #: (N,) int64 layout.STATUS_*; a vehicle not OK does not move, and one that stops
    #: keeps the state it stopped in
    status: np.ndarray
    #: (N, layout.N_CONTROLLER_STATE) each vehicle's controller memory after its last
    #: control sample (a flight with a controller; it starts afresh at sample 0)
    memory: np.ndarray
    #: (blocks, N_CONSTANT_ROWS * len(ENV_BLOCK)) each block's parameters, constants and
    #: allocation matrices in its lanes, of x's float type (:func:`write_constants`)
    constants: np.ndarray
    #: (blocks, N_CONTROL_ROWS * len(ENV_BLOCK)) float64: each block's gains, constants,
    #: allocation matrices and their inverses in its lanes, which the thrust-and-rates
    #: control sample reads (:func:`write_constants`)
    control: np.ndarray


@njit(cache=True, inline="always")
def _matrix_lanes(table, at, j, block):
    """Lane j's 4 x 4 matrix (4 row tuples) stored row by row from row ``at`` of ``table``."""
    return (
        lane(table, at, j, _FOUR, block),
        lane(table, at + 4, j, _FOUR, block),
        lane(table, at + 8, j, _FOUR, block),
        lane(table, at + 12, j, _FOUR, block),
    )


@njit(cache=True, inline="always")
def _matrix(array, v):
    """``array[v]`` of an (N, 4, 4) array as four row tuples, read without a view."""
    return (
        (array[v, 0, 0], array[v, 0, 1], array[v, 0, 2], array[v, 0, 3]),
        (array[v, 1, 0], array[v, 1, 1], array[v, 1, 2], array[v, 1, 3]),
        (array[v, 2, 0], array[v, 2, 1], array[v, 2, 2], array[v, 2, 3]),
        (array[v, 3, 0], array[v, 3, 1], array[v, 3, 2], array[v, 3, 3]),
    )


@njit(cache=True, inline="always")
def _sensor_rows(sensors, v):
    """(noise std, bias) of vehicle v's (N, 2, 12) sensor array, read without a view."""
    noise = (sensors[v, 0, 0], sensors[v, 0, 1], sensors[v, 0, 2], sensors[v, 0, 3],
             sensors[v, 0, 4], sensors[v, 0, 5], sensors[v, 0, 6], sensors[v, 0, 7],
             sensors[v, 0, 8], sensors[v, 0, 9], sensors[v, 0, 10], sensors[v, 0, 11])  # fmt: skip
    bias = (sensors[v, 1, 0], sensors[v, 1, 1], sensors[v, 1, 2], sensors[v, 1, 3],
            sensors[v, 1, 4], sensors[v, 1, 5], sensors[v, 1, 6], sensors[v, 1, 7],
            sensors[v, 1, 8], sensors[v, 1, 9], sensors[v, 1, 10], sensors[v, 1, 11])  # fmt: skip
    return noise, bias


class _VehicleSetup(NamedTuple):
    """The fields of a :class:`~quadsim.engine.kernels.FlightSetup` that differ between
    the vehicles of one model (see the class for their meaning)."""

    par: tuple
    control_par: tuple
    ctrl: tuple
    gains: tuple
    phys: tuple
    mixer: tuple
    mixer_inv: tuple
    lag: bool
    sensors: tuple
    sensor_key: int


@njit(cache=True, inline="always")
def _vehicle_setup(model, inputs, v):
    """Vehicle v's :class:`~quadsim.engine.kernels.FlightSetup`: the model's (``model``,
    :func:`~quadsim.engine.kernels.prepare` of the first vehicle of the block) with this
    vehicle's parameters, gains, constants, mixers and sensors.

    What :func:`~quadsim.engine.kernels.prepare` of the vehicle gives for the fields an
    open-loop control sample reads, without making views of the vehicle's rows (their
    reference counts were a third of a period's time at 4096 vehicles).
    """
    par = row(inputs.par, v, _PARAM)
    phys = row(inputs.phys, v, _PHYS)
    sensors = _sensor_rows(inputs.sensors, v) if model.use_sensors else model.sensors
    # Computed before the call: numba takes no control flow inside keyword arguments.
    lag = has_lag(model.rotors_model, phys)
    vehicle = _VehicleSetup(
        par=par,
        control_par=control_parameters(par, inputs.ctrl[v, layout.CTRL_MASS]),
        ctrl=row(inputs.ctrl, v, _CTRL),
        gains=row(inputs.gains, v, _GAIN),
        phys=phys,
        mixer=_matrix(inputs.mixer, v),
        mixer_inv=_matrix(inputs.mixer_inv, v),
        lag=lag,
        sensors=sensors,
        sensor_key=stream_key(inputs.options[v, layout.OPT_SENSOR_SEED], SENSOR_STREAM),
    )
    return replaced(model, vehicle)


class _RateSetup(NamedTuple):
    """The fields of a :class:`~quadsim.engine.kernels.FlightSetup` that the open-loop
    thrust-and-rates control sample reads (see the class for their meaning): what
    :func:`_rate_samples` builds per lane in place of the whole setup."""

    gains: tuple
    phys: tuple
    mixer: tuple
    mixer_inv: tuple
    rotors_model: bool
    lag: bool
    gyroscopic: bool


@njit(cache=True, inline="always")
def _rates_only(model, observing):
    """Whether the vehicles of ``model`` (a :class:`~quadsim.engine.kernels.FlightSetup`)
    take :func:`_step_blocks`'s loop of the thrust-and-rates mode: open-loop thrust and body
    rates, none of the model's sensor noise, observing the truth."""
    kind = model.options[layout.OPT_OPEN_LOOP_KIND]
    return (len(observing) == 0 and model.controller == layout.CONTROLLER_NONE
            and not model.use_sensors and kind == layout.OPEN_LOOP_THRUST_RATES)  # fmt: skip


@njit(cache=True, inline="always")
def _rates_setup(model, control, j, block):
    """Lane j's :class:`_RateSetup`, from its block's ``control`` constants (float64)."""
    phys = lane(control, _K_PHYS, j, _PHYS, block)
    # Computed before the call: numba takes no control flow inside keyword arguments.
    lag = has_lag(model.rotors_model, phys)
    return _RateSetup(
        gains=lane(control, _K_GAIN, j, _GAIN, block), phys=phys,
        mixer=_matrix_lanes(control, _K_MIXER, j, block),
        mixer_inv=_matrix_lanes(control, _K_MIXER_INV, j, block),
        rotors_model=model.rotors_model, lag=lag, gyroscopic=model.gyroscopic,
    )  # fmt: skip


@njit(cache=True, inline="always")
def _rate_samples(model, table, scratch, control, vehicles, period, lo, count, plant, block):
    """The thrust-and-rates control sample of a block's vehicles, in its lanes: their states,
    times, calm wind, rotor commands and status into ``table`` (:func:`_store_sample`), from
    their block's ``control`` constants (:attr:`Vehicles.control`).

    open_loop_inputs' thrust-and-rates branch, on the body rates alone: nothing else reads
    this mode's measurement, which stays as placed (LLVM drops the Euler angles' arithmetic).
    The vehicles' rows are first copied into the lanes (and the float64 actions into
    ``scratch``, a table of _N_SCRATCH rows of ``block`` floats), so that the sample's loop
    reads lanes only, has no branch on vehicle data, and LLVM computes several vehicles per
    vector instruction (measured at 4096 vehicles in float32: the call's time without plant
    steps 0.65 of the loop of one vehicle at a time; benchmarks/ab_env_kernel.py).
    """
    width = len(block)
    x, sample, status, held = vehicles.x, vehicles.sample, vehicles.status, period.held
    for j in range(width):
        v = lo + j if j < count else lo
        k = sample[v]
        store_lane(table, _T_X, j, row(x, v, plant), block)
        store_lane(scratch, _S_ACTION, j, row(period.actions, v, _FOUR), block)
        running = status[v] == layout.STATUS_OK and not held[v]
        scratch[_S_RUNNING * width + j] = 1.0 if running else 0.0
        scratch[_S_FIRST * width + j] = 1.0 if k == 0 else 0.0
        scratch[_S_TIME * width + j] = k * period.h
    for j in range(width):
        setup = _rates_setup(model, control, j, block)
        state = as_float64(lane(table, _T_X, j, plant, block))
        u = thrust_rates_control(observe(state, _STATE), lane(scratch, _S_ACTION, j, _FOUR, block),
                                 setup.gains)  # fmt: skip
        bad, _, _, w_command = command_of(u, _FOUR, setup)
        # command_rotors tells the first sample (k == 0) from the others, the time apart.
        k = 0 if scratch[_S_FIRST * width + j] != 0.0 else 1
        _store_sample(table, j, block, scratch[_S_RUNNING * width + j] != 0.0, bad,
                      scratch[_S_TIME * width + j], command_rotors(state, w_command, setup, k),
                      u + w_command)  # fmt: skip


@njit(cache=True, inline="always")
def _period_wind(windy, turbulence, wind_events, v, t):
    """The wind (m/s, Earth frame) vehicle v flies in over the period from ``t`` (s): the
    model's events (``windy``: it has some) plus its Dryden turbulence's output."""
    wind = _CALM
    if windy:
        wind = deterministic_wind(wind_events, t)
    if turbulence.on:
        g = dryden_output(row(turbulence.gust, v, _SIX), turbulence.dryden[2])
        wind = (wind[0] + g[0], wind[1] + g[1], wind[2] + g[2])
    return wind


@njit(cache=True, inline="always")
def _store_sample(table, j, block, running, bad, t, state, command):
    """Lane j of a block's ``table`` after its control sample: its status (:data:`_NOT_MOVING`
    unless ``running``; non-finite when the command's ``bad`` index is >= 0), time, calm
    wind (see :func:`_period_wind`), state and inputs with the rotor command."""
    width = len(block)
    code = layout.STATUS_NONFINITE if bad >= 0 else layout.STATUS_OK
    table[_T_STATUS * width + j] = code if running else _NOT_MOVING
    table[_T_TIME * width + j] = t
    store_lane(table, _T_WIND, j, _CALM, block)
    store_lane(table, _T_X, j, state, block)
    store_lane(table, _T_COMMAND, j, command, block)


def constants_tables(size: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    """An empty :attr:`Vehicles.constants` for ``size`` vehicles of float type ``dtype`` and
    an empty :attr:`Vehicles.control`, their rows on cache lines (fill them with
    :func:`write_constants`)."""
    blocks = (size + len(ENV_BLOCK) - 1) // len(ENV_BLOCK)
    return (aligned_zeros((blocks, N_CONSTANT_ROWS * len(ENV_BLOCK)), dtype),
            aligned_zeros((blocks, N_CONTROL_ROWS * len(ENV_BLOCK)), np.float64))  # fmt: skip


@njit(cache=True)
def write_constants(constants, control, inputs, rows):
    """Write the parameters, constants and allocation matrices of vehicles ``rows`` (their
    rows of ``inputs``, a :class:`~quadsim.engine.inputs.FlightInputs`) into their lanes of
    ``constants`` (:attr:`Vehicles.constants`), in its float type, and their gains,
    constants, allocation matrices and inverses into their lanes of ``control``
    (:attr:`Vehicles.control`). A block's first vehicle fills the lanes past the last
    vehicle too: they fly a copy of it (:func:`_step_blocks`)."""
    width = len(ENV_BLOCK)
    for i in range(rows.size):
        v = rows[i]
        b, j = v // width, v % width
        count = min(width, inputs.par.shape[0] - b * width)
        table, kept = constants[b], control[b]
        par, phys = row(inputs.par, v, _PARAM), row(inputs.phys, v, _PHYS)
        mixer, mixer_inv = _matrix(inputs.mixer, v), _matrix(inputs.mixer_inv, v)
        # Lane j, and for a block's first vehicle the lanes past the block's last vehicle.
        for lane_j in range(j, width if j == 0 else j + 1):
            if lane_j == j or lane_j >= count:
                store_lane(table, _C_PAR, lane_j, par, ENV_BLOCK)
                store_lane(table, _C_PHYS, lane_j, phys, ENV_BLOCK)
                store_lane(kept, _K_GAIN, lane_j, row(inputs.gains, v, _GAIN), ENV_BLOCK)
                store_lane(kept, _K_PHYS, lane_j, phys, ENV_BLOCK)
                for r in range(4):
                    store_lane(table, _C_MIXER + 4 * r, lane_j, mixer[r], ENV_BLOCK)
                    store_lane(kept, _K_MIXER + 4 * r, lane_j, mixer[r], ENV_BLOCK)
                    store_lane(kept, _K_MIXER_INV + 4 * r, lane_j, mixer_inv[r], ENV_BLOCK)


@njit(cache=True)
def place_states(rows, states, rotor_speeds, x, measured, memory, sample, status):
    """Vehicles ``rows`` (indices) at sample 0 in the Euler-angle ``states`` (len(rows), 12,
    layout.STATE_NAMES), their rotors at their ``rotor_speeds`` (N,; rad/s), the controller's
    memory cleared, status OK: their rows of the arrays of :class:`Vehicles` ``x``,
    ``measured``, ``memory``, ``sample`` and ``status`` are written (passed apart, not as the
    bundle, which a call types field by field in Python).

    One compiled pass: a restart of a few vehicles at most steps of training took a dozen
    numpy calls here (the quaternion body's state from the Euler angles,
    quadsim.physics.dynamics.quaternion_from_euler).
    """
    euler = x.shape[1] == N_STATE + 4  # the Euler-angle body: its 12 entries, then the rotors
    for i in range(rows.size):
        v = rows[i]
        for c in range(6):
            x[v, c] = states[i, c]
        if euler:
            for c in range(6, N_STATE):
                x[v, c] = states[i, c]
        else:
            q = quaternion_from_euler(states[i, layout.PHI], states[i, layout.THETA],
                                      states[i, layout.PSI])  # fmt: skip
            for c in range(4):
                x[v, layout.QP_QW + c] = q[c]
            for c in range(3):
                x[v, layout.QP_P + c] = states[i, layout.P + c]
        for c in range(x.shape[1] - 4, x.shape[1]):
            x[v, c] = rotor_speeds[v]
        for c in range(N_STATE):
            measured[v, c] = states[i, c]
        for c in range(memory.shape[1]):
            memory[v, c] = 0.0
        sample[v] = 0
        status[v] = layout.STATUS_OK


@njit(cache=True)
def start_states(centre, spread, units):
    """The starts (n, 12) ``centre + (-1 + 2 u) spread`` of ``units`` (n, >= 12: u, uniforms
    in [0, 1)), entry by entry: :meth:`quadsim.envs.tasks.Task.initial_states`, in one
    compiled call where numpy took three (an episode's start makes several a step)."""
    states = np.empty((units.shape[0], N_STATE))
    for i in range(units.shape[0]):
        for c in range(N_STATE):
            states[i, c] = centre[c] + (-1.0 + 2.0 * units[i, c]) * spread[c]
    return states


@njit(cache=True)
def start_gusts(p_inf_chol, keys, rows, gust):
    """Draw the turbulence state of vehicles ``rows`` from its stationary distribution
    (:func:`quadsim.physics.wind.dryden_initial`) under their stream ``keys`` (uint64)."""
    for i in range(rows.size):
        v = rows[i]
        store_row(gust, v, dryden_initial(p_inf_chol, keys[v]))


#: How far beyond [-1, 1] a normalised action may be and still be taken (clipped to it): a
#: rounding's worth, as of an action computed in float32.
ACTION_SLACK = 1e-6


@njit(cache=True)
def take_actions(actions, held, offset, scale, normalised, rows):
    """Take the normalised ``actions`` (N, 4) if every entry is finite and within [-1, 1] up
    to :data:`ACTION_SLACK`: vehicles not ``held`` (N,) take theirs clipped to [-1, 1] into
    ``normalised`` (N, 4), and every vehicle's open-loop row in ``rows`` (N, 4) is then
    ``offset + scale * normalised`` (its own action map), in place.

    Returns whether it took them: the entries are all checked before any is taken, so that
    a refused action changes nothing.
    """
    bound = 1.0 + ACTION_SLACK
    # Counted over the flat entries without a branch, so that LLVM vectorises the loop (a
    # loop of 4 entries per vehicle took ten times as long).
    entries = actions.ravel()
    outside = 0
    for e in range(entries.size):
        outside += not abs(float(entries[e])) <= bound  # NaN fails it too
    if outside > 0:
        return False
    for v in range(actions.shape[0]):
        for i in range(4):
            # Chosen, not branched on, so that LLVM vectorises the loop.
            taken = min(max(float(actions[v, i]), -1.0), 1.0)
            value = normalised[v, i] if held[v] else taken
            normalised[v, i] = value
            rows[v, i] = offset[v, i] + scale[v, i] * value
    return True


@njit(cache=True, error_model="numpy")
def _plant_steps(table, constants, plant, integrator, options, ground, h, substeps, block):
    """``substeps`` plant steps of ``h`` (s) of the vehicles of a block's ``table`` (see
    :func:`_step_blocks`, which has filled it) with the block's ``constants``
    (:attr:`Vehicles.constants`), in the table's precision.

    Every constant in that precision: nothing here promotes a float32 table's numbers
    to float64 (tests/test_precision.py reads the float32 variant's machine code). A
    function of its own, compiled apart, so that its code can be read.
    """
    width = len(block)
    like = table[0]  # a float of the table's precision
    h_plant = real(h, like)
    ok = real(layout.STATUS_OK, like)
    for s in range(substeps):
        # Written out here, not called: through a helper inlined by numba (inline="always")
        # this loop did not vectorise. So did a store of the state entry by entry; the
        # state kept by a stopped vehicle is chosen as a whole tuple.
        t_step = real(s, like) * h_plant
        for j in range(width):
            was = table[_T_STATUS * width + j]
            t = table[_T_TIME * width + j] + t_step
            wind = lane(table, _T_WIND, j, _CALM, block)
            state = lane(table, _T_X, j, plant, block)
            par = lane(constants, _C_PAR, j, _PARAM, block)
            phys = lane(constants, _C_PHYS, j, _PHYS, block)
            command = lane(table, _T_COMMAND, j, _EIGHT, block)
            vehicle = PlantStep(
                par=par, phys=phys, options=options,
                mixer=_matrix_lanes(constants, _C_MIXER, j, block), integrator=integrator,
                general=GENERAL,
            )  # fmt: skip
            stepped = advance_plant(state, t, h_plant, command, wind, vehicle,
                                    plant_derivative_inlined)  # fmt: skip
            finite = all_finite(stepped)
            stepped, out_of_domain = finish_step(stepped, phys)
            contact = CONTACT_NONE
            if ground:
                stepped, contact, _ = ground_contact(stepped, state[layout.Z],
                                                     phys[layout.PHYS_TOUCHDOWN_SPEED],
                                                     phys[layout.PHYS_GROUND_FRICTION])  # fmt: skip
            touchdown = layout.STATUS_LANDED if contact == CONTACT_LANDED else layout.STATUS_CRASHED
            code = layout.STATUS_OK
            code = touchdown if contact != CONTACT_NONE else code
            code = layout.STATUS_GIMBAL_LOCK if out_of_domain else code
            code = layout.STATUS_NONFINITE if not finite else code
            running = was == ok
            # A stopped vehicle keeps its state and status.
            store_lane(table, _T_X, j, stepped if running else state, block)
            table[_T_STATUS * width + j] = real(code, like) if running else was


@njit(cache=True, error_model="numpy")
def _step_blocks(plant, integrator, observing, inputs, wind_events, law, turbulence, period,
                 vehicles, onboard, first, last, block):  # fmt: skip
    """Advance the vehicles of blocks ``first`` .. ``last - 1`` by one period (see
    :func:`step_envs`), one block after the other in one table.

    Lanes past a block's ``count`` (the last block) fly a copy of its first vehicle and
    are dropped. The model's setup is the first vehicle's of the part: the fields that
    differ between vehicles are each vehicle's own (:func:`_vehicle_setup`,
    :func:`_rates_setup`).
    """
    gusty, dryden, gust, keys = (
        turbulence.on, turbulence.dryden, turbulence.gust, turbulence.keys
    )  # fmt: skip
    h, substeps, actions, held = period.h, period.substeps, period.actions, period.held
    x, measured_out = vehicles.x, vehicles.measured
    sample, status, memory = vehicles.sample, vehicles.status, vehicles.memory
    width = len(block)
    # The table holds the states' precision (float64, or float32: then the plant steps
    # compute in float32, quadsim._jit.precision); the control sample computes in float64.
    table = aligned_empty((_T_X + len(plant)) * width, x.dtype)
    scratch = aligned_empty(_N_SCRATCH * width, np.float64)
    options = as_tuple(inputs.options[0], N_OPTION)  # one model: the first vehicle's
    ground = options[layout.OPT_GROUND] != 0
    model = prepare(vehicle_inputs(inputs, first * width), h, 1)
    control_law = law_at(law)
    # Tested once per block: with the wind's call in every vehicle's control sample,
    # even with no events, that loop took 5 times as long (measured at 4096 vehicles).
    windy = wind_events.shape[0] > 0
    phi, chol, _, _ = dryden
    rates = _rates_only(model, observing)
    for b in range(first, last):
        lo = b * width
        count = min(width, x.shape[0] - lo)
        if rates:
            # The default action mode's control sample: the general one below, the same
            # functions, with only what a thrust-and-rates flight without sensor noise reads
            # (a setup of 7 fields, not 25, and no controller's code), in lanes.
            _rate_samples(model, table, scratch, vehicles.control[b], vehicles, period, lo, count,
                          plant, block)  # fmt: skip
        for j in range(0 if rates else width):
            v = lo + j if j < count else lo
            k = sample[v]
            t = k * h
            setup = _vehicle_setup(model, inputs, v)
            state = as_float64(row(x, v, plant))
            previous = row(measured_out, v, _STATE)
            # The open-loop branch of the flight loop's control sample
            # (kernels.control_update), called part by part with tuples: a call that takes
            # arrays counts references to them, atomically, and the two threads' counts on
            # the same arrays took most of a period's time.
            # The truth, or the estimate when the vehicles observe it (then as a flight on
            # the ESKF: the onboard sensors sampled at the end of the last period).
            measured = sensed(flown_on(observing, observe(state, previous), onboard, inputs, v),
                              setup, k)  # fmt: skip
            action = (actions[v, 0], actions[v, 1], actions[v, 2], actions[v, 3])
            running = status[v] == layout.STATUS_OK and not held[v]
            if setup.controller == layout.CONTROLLER_NONE:
                u = open_loop_inputs(action, measured, previous, k == 0, setup)
            else:
                kept = initial_controller_state(setup, setup.controller) if k == 0 else row(
                    memory, v, _MEMORY)  # fmt: skip
                u, kept = closed_loop_inputs(
                    t, k == 0, measured, previous, action, _NO_REFERENCE, kept, setup, control_law
                )
                if j < count and running:
                    store_row(memory, v, kept)
            bad, _, _, w_command = command_of(u, _FOUR, setup)
            if j < count and running:
                store_row(measured_out, v, measured)
            _store_sample(table, j, block, running, bad, t,
                          command_rotors(state, w_command, setup, k), u + w_command)  # fmt: skip
        if windy or gusty:
            # Apart from the control samples: in the thrust-and-rates loop, even when it did
            # not blow, the wind's code took most of what that loop saves (its sample took
            # 0.89 of the general one's time, not 0.75; benchmarks/ab_env_kernel.py).
            for j in range(width):
                v = lo + j if j < count else lo
                wind = _period_wind(windy, turbulence, wind_events, v, sample[v] * h)
                store_lane(table, _T_WIND, j, wind, block)
        _plant_steps(table, vehicles.constants[b], plant, integrator, options, ground, h,
                     substeps, block)  # fmt: skip
        for j in range(count):
            v = lo + j
            if status[v] == layout.STATUS_OK and not held[v]:
                stepped = lane(table, _T_X, j, plant, block)
                store_row(x, v, stepped)
                status[v] = int(table[_T_STATUS * width + j])
                if gusty:
                    # The filter's step index is the period's: its draws are a pure function
                    # of the vehicle's key and the period.
                    period_index = sample[v] // substeps
                    store_row(gust, v, dryden_step(row(gust, v, _SIX), phi, chol, keys[v],
                                                   period_index))  # fmt: skip
                sample[v] += substeps
                if len(observing) > 0 and status[v] == layout.STATUS_OK:
                    # The onboard sensors at the next control sample, with the inputs and
                    # wind of the period that ends there (quadsim.engine.env_onboard).
                    # In float64, as the control sample: the vehicle's own rows, not the
                    # table's.
                    vehicle = PlantStep(
                        par=row(inputs.par, v, _PARAM), phys=row(inputs.phys, v, _PHYS),
                        options=options, mixer=_matrix(inputs.mixer, v),
                        integrator=options[layout.OPT_INTEGRATOR], general=GENERAL,
                    )  # fmt: skip
                    sample_onboard(observing, sample[v], h, as_float64(stepped),
                                   row(measured_out, v, _STATE),
                                   as_float64(lane(table, _T_COMMAND, j, _EIGHT, block)),
                                   as_float64(lane(table, _T_WIND, j, _CALM, block)), vehicle,
                                   inputs, onboard, v)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def step_envs(plant, integrator, observing, inputs, tables, law, turbulence, period, vehicles,
              onboard, seen):  # fmt: skip
    """Advance every vehicle by one control period of ``substeps`` plant steps, then observe
    it (when ``seen.on``).

    Parameters
    ----------
    plant : tuple
        A template of the plant state (16 or 17 floats): picks the body.
    integrator : tuple
        :func:`quadsim.engine.kernels.switch_tag` of the model's layout.INTEGRATOR_* code.
    observing : tuple
        :func:`quadsim.engine.env_onboard.onboard_tag` of what the vehicles observe: for
        the truth no onboard sensor is compiled.
    inputs : quadsim.engine.inputs.FlightInputs
        The vehicles' arrays, one row each (:class:`quadsim.sim.batch.BatchInputs`);
        their options are the first vehicle's (one model for all).
    tables : quadsim.engine.inputs.FlightTables
        The model's tables: the wind events are read; the open-loop table is
        replaced by ``actions``.
    law : int
        The model's control law's address, as :func:`quadsim.engine.kernels.fly_euler`
        takes it.
    turbulence : Turbulence
        The vehicles' Dryden turbulence.
    period : Period
        The period's length and the actions held over it.
    vehicles : Vehicles
        The vehicles' states, measurements, samples (advanced by ``period.substeps``)
        and status.
    onboard : quadsim.engine.env_onboard.Onboard or None
        The vehicles' onboard sensors and filters; None for the truth.
    seen : quadsim.engine.env_observe.Seen
        What the vehicles observe, and the arrays their observations, rewards and
        terminations are written into (:func:`quadsim.engine.env_observe.observe_vehicle`),
        with their targets at their new samples when it holds a reference.
    """
    # The bundles' fields enter the parallel region alone, and the bundles are made again
    # inside it (numba 0.68, see batch_kernel).
    wind_events = tables.wind_events
    gusty, dryden, gust, keys = turbulence.on, turbulence.dryden, turbulence.gust, turbulence.keys
    h, substeps, actions, held = period.h, period.substeps, period.actions, period.held
    x, measured, sample, status = vehicles.x, vehicles.measured, vehicles.sample, vehicles.status
    memory, constants, control = vehicles.memory, vehicles.constants, vehicles.control
    (seeds, sensor_state, readings, history, nominal, covariance, work, imu_held, score, flown,
     position, no_log) = fields_of(onboard)  # fmt: skip
    on, euler, matrix, observed = seen.on, seen.euler, seen.matrix, seen.observing
    readings_seen, position_seen, nominal_seen = seen.readings, seen.position, seen.nominal
    flown_seen, reference, target = seen.flown, seen.reference, seen.target
    target_velocity, previous_action = seen.target_velocity, seen.previous_action
    box_low, box_high, scales = seen.box_low, seen.box_high, seen.scales
    obs, reward, terminated = seen.obs, seen.reward, seen.terminated
    truncated, steps, max_steps = seen.truncated, seen.steps, seen.max_steps
    blocks = constants.shape[0]  # one row per block of ENV_BLOCK vehicles (constants_table)
    # A part of the blocks per thread: what _step_blocks sets up once per part (its tables,
    # the model's setup, the bundles), set up per block, took 0.35 to 0.5 of the control
    # sample's time (benchmarks/ab_env_kernel.py). The thread count is the caller's:
    # numba.get_num_threads() here would keep the function out of the cache.
    chunks = min(blocks, max(1, period.chunks))
    for c in prange(chunks):
        first, last = c * blocks // chunks, (c + 1) * blocks // chunks
        _step_blocks(
            plant, integrator, observing, inputs, wind_events, law,
            Turbulence(on=gusty, dryden=dryden, gust=gust, keys=keys),
            Period(h=h, substeps=substeps, actions=actions, held=held, chunks=chunks),
            Vehicles(x=x, measured=measured, sample=sample, status=status, memory=memory,
                     constants=constants, control=control),
            in_block(observing, seeds, sensor_state, readings, history, nominal, covariance, work,
                     imu_held, score, flown, position, no_log),
            first, last, ENV_BLOCK,
        )  # fmt: skip
        if on:
            # Every vehicle of the part, held and stopped ones too: one compiled call a step
            # fewer than a pass of its own (which counts at small N; at 4096 vehicles the
            # two took the same time, docs/rl.md). Here, not in _step_blocks: there it took
            # twice the time (benchmarks/ab_env_kernel.py --observe).
            lo, hi = first * len(ENV_BLOCK), min(x.shape[0], last * len(ENV_BLOCK))
            for v in range(lo, hi):
                reference_target(v, sample, reference, target, target_velocity)
                observe_vehicle(v, x, euler, matrix, observed, readings_seen, position_seen,
                                nominal_seen, flown_seen, target, target_velocity,
                                previous_action, status, box_low, box_high, scales, obs, reward,
                                terminated)  # fmt: skip
            rewards(lo, hi, reward, terminated)
            for v in range(lo, hi):
                end_step(v, held, steps, max_steps, reward, terminated, truncated)
