"""The steppable core: advance many vehicles a few samples at a time, state in the caller's arrays.

The whole-flight loop (:func:`quadsim.engine.kernels.fly_samples`, called once
for samples 0 .. n - 1) is also what advances a vehicle here, for as many
samples as a call asks; between calls the vehicle's
:class:`~quadsim.engine.kernels.LoopState` waits in one row of a float array
the caller holds (:data:`N_CARRY` entries, laid out below). A flight stepped
period by period therefore gives the whole flight's numbers bit for bit
(``tests/test_stepping.py``).

The control inputs come from the flight's registered controller or, for an
open-loop flight (layout.CONTROLLER_NONE), from a one-row command table per
vehicle that the caller rewrites before each call: U1..U4, rotor speeds,
thrust and body rates or thrust and attitude (layout.OPEN_LOOP_*).

Vehicles are spread over the cores (numba ``prange``); each runs the scalar
loop, so the seed's model steps at the speed of :func:`fly_each_euler`, not of
the vectorised batch.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from quadsim._jit import layout
from quadsim._jit.tuples import lane, store_lane
from quadsim.control.custom import law_at
from quadsim.engine.accumulators import MEASURE_NONE
from quadsim.engine.estimating import N_ESTIMATE_LOG, EstimatorArrays
from quadsim.engine.inputs import FlightLog, FlightTables, RunSettings, Variant, vehicle_inputs
from quadsim.engine.kernels import (
    ControllerMemory,
    LoopState,
    fly_samples,
    initial_state,
    prepare,
)
from quadsim.engine.plant import observe
from quadsim.engine.sensing import NO_SENSOR_STATE
from quadsim.physics.sensors import N_SENSOR_LOG

# --- One vehicle's LoopState in a row of floats ---------------------------------------
C_X = 0  #: the plant state, 16 (Euler angles) or 17 (quaternion) entries
C_OBSERVED = C_X + layout.N_QUATERNION_PLANT  #: 12: the Euler-angle state last observed
C_MEASURED = C_OBSERVED + layout.N_STATE  #: 12: the measurement at the last control sample
C_TABLE_ROW = C_MEASURED + layout.N_STATE  #: 1: the open-loop table's row
C_W_COMMAND = C_TABLE_ROW + 1  #: 4: the rotor speed command (rad/s)
C_CONTROLLER = C_W_COMMAND + layout.N_ROTOR  #: the controller's own state
C_U = C_CONTROLLER + layout.N_CONTROLLER_STATE  #: 4: U1..U4 of the last control sample
C_W_SQ = C_U + layout.N_INPUT  #: 4: the squared rotor speeds they ask for
C_SATURATED = C_W_SQ + layout.N_ROTOR  #: 1: 1.0 if the allocation cut that request
C_GUST = C_SATURATED + 1  #: 6: the Dryden filter's state
N_CARRY = C_GUST + 6  #: entries per vehicle


class Carried(NamedTuple):
    """The stepped vehicles between calls, in the caller's arrays (N vehicles)."""

    carry: np.ndarray  #: (N, N_CARRY) each vehicle's LoopState, laid out as above
    sample: np.ndarray  #: (N,) int64 each vehicle's next sample
    status: np.ndarray  #: (N,) int64 layout.STATUS_* of each vehicle
    #: (N,) int64 on a stop, the index that failed (see kernels.FlightEnd), else -1
    bad: np.ndarray
    observation: np.ndarray  #: (N, 12) the Euler-angle state at each vehicle's next sample


#: A block of one vehicle: :func:`~quadsim._jit.tuples.lane` then reads consecutive entries.
_ONE = (0,)
_FOUR = (0.0,) * 4
_STATE = (0.0,) * layout.N_STATE
_CONTROLLER_STATE = (0.0,) * layout.N_CONTROLLER_STATE
_GUST = (0.0,) * 6


@njit(cache=True, inline="always")
def _read(row, start, template):
    """``len(template)`` consecutive floats of ``row`` from ``start``, as a tuple."""
    return lane(row, start, 0, template, _ONE)


@njit(cache=True, inline="always")
def store_state(row, state):
    """Write a :class:`~quadsim.engine.kernels.LoopState` into a carry row."""
    memory = state.memory
    store_lane(row, C_X, 0, state.x, _ONE)
    store_lane(row, C_OBSERVED, 0, state.observed, _ONE)
    store_lane(row, C_MEASURED, 0, memory.measured, _ONE)
    row[C_TABLE_ROW] = memory.table_row
    store_lane(row, C_W_COMMAND, 0, memory.w_command, _ONE)
    store_lane(row, C_CONTROLLER, 0, memory.controller_state, _ONE)
    store_lane(row, C_U, 0, state.u, _ONE)
    store_lane(row, C_W_SQ, 0, state.w_sq, _ONE)
    row[C_SATURATED] = 1.0 if state.saturated else 0.0
    store_lane(row, C_GUST, 0, state.gust, _ONE)


@njit(cache=True, inline="always")
def load_state(row, plant):
    """The :class:`~quadsim.engine.kernels.LoopState` in a carry row (``plant``: a
    template of the plant state, whose length picks the body)."""
    memory = ControllerMemory(
        measured=_read(row, C_MEASURED, _STATE),
        table_row=int(row[C_TABLE_ROW]),
        w_command=_read(row, C_W_COMMAND, _FOUR),
        controller_state=_read(row, C_CONTROLLER, _CONTROLLER_STATE),
    )
    return LoopState(
        x=_read(row, C_X, plant),
        observed=_read(row, C_OBSERVED, _STATE),
        memory=memory,
        u=_read(row, C_U, _FOUR),
        w_sq=_read(row, C_W_SQ, _FOUR),
        saturated=row[C_SATURATED] != 0.0,
        gust=_read(row, C_GUST, _GUST),
        sensors=NO_SENSOR_STATE,
    )


@njit(cache=True, error_model="numpy")
def start_vehicle(plant, variant, vehicle, tables, h, carry, observation):
    """Write one vehicle's :class:`~quadsim.engine.kernels.LoopState` at sample 0 into ``carry``
    and its Euler-angle state into ``observation`` (arguments as for :func:`start_each`,
    for one vehicle: ``vehicle`` its :class:`~quadsim.engine.inputs.FlightInputs`)."""
    setup = prepare(vehicle, h, len(variant.general))
    state = initial_state(_read(vehicle.x0, 0, plant), setup, vehicle.initial_euler, tables)
    store_state(carry, state)
    _observe_into(observation, state)


@njit(cache=True, error_model="numpy")
def step_vehicle(plant, variant, vehicle, tables, law, settings, begin, end, carry, observation):
    """Fly one vehicle from sample ``begin`` to ``end`` from the state in ``carry``; write the
    new state back and return the :class:`~quadsim.engine.kernels.FlightEnd` of
    :func:`fly_samples` (``samples``: the next sample).

    A function of its own, called from the parallel loop (as the batch calls
    kernels.fly_euler): inlined there, the loop is too large for numba's
    analysis of parallel loops.
    """
    setup = prepare(vehicle, settings.h, len(variant.general))
    # The stepper logs nothing, sensor readings neither (an empty sensor log: none sampled,
    # no estimator run); the carry row stands in for the arrays no sample reads.
    row = carry.reshape((1, carry.shape[0]))
    unused = EstimatorArrays(nominal=carry, P=row, work=row, held=carry, score=carry,
                             parameters=vehicle.estimator_block)  # fmt: skip
    nowhere = FlightLog(log=row, acc=observation.reshape((1, 12)), column=0,
                        readings=np.empty((0, N_SENSOR_LOG)), history=row,
                        sensor_parameters=vehicle.sensor_block, estimator=unused,
                        estimate=np.empty((0, N_ESTIMATE_LOG)))  # fmt: skip
    stop, state = fly_samples(
        load_state(carry, plant),
        begin,
        end,
        variant,
        setup,
        tables,
        law_at(law),
        settings,
        nowhere,
    )
    store_state(carry, state)
    _observe_into(observation, state)
    return stop


@njit(cache=True, inline="always")
def _observe_into(out, state):
    """The Euler-angle state of ``state``'s plant state, into ``out`` (12 floats)."""
    store_lane(out, 0, 0, observe(state.x, state.observed), _ONE)


@njit(cache=True, error_model="numpy")
def start_each(plant, variant, inputs, tables, h, rows, vehicles):
    """Put vehicles ``rows`` at sample 0 of their flights.

    Parameters
    ----------
    plant : tuple
        A template of the plant state (16 or 17 floats): picks the body.
    variant, inputs, tables
        As for :func:`quadsim.engine.batch_kernel.fly_each_euler`.
    h : float
        The plant step (s).
    rows : numpy.ndarray
        Indices of the vehicles to start (int64).
    vehicles : Carried
        Written for ``rows``: the loop states, the next sample (0), the status (OK),
        the failing index (-1) and the Euler-angle state at sample 0.
    """
    # One vehicle after another: a start takes microseconds, and a parallel loop here cost
    # 3 s of compiling per variant.
    for i in range(rows.shape[0]):
        v = rows[i]
        start_vehicle(plant, variant, vehicle_inputs(inputs, v), tables, h, vehicles.carry[v],
                      vehicles.observation[v])  # fmt: skip
        vehicles.sample[v] = 0
        vehicles.status[v] = layout.STATUS_OK
        vehicles.bad[v] = -1


@njit(cache=True, error_model="numpy")
def step_each(plant, variant, inputs, tables, law, commands, settings, samples, vehicles):
    """Advance every running vehicle by ``samples`` plant samples.

    Parameters
    ----------
    plant, variant, inputs, tables
        As for :func:`start_each`.
    law : int
        The controller's law's address, as for :func:`quadsim.engine.kernels.fly_euler`.
    commands : numpy.ndarray
        (N, 1, 5): vehicle v's open-loop table (t = 0, then the four values of
        its kind) in place of ``tables.open_loop``; or (0, 1, 5): the tables'.
    settings : quadsim.engine.inputs.RunSettings
        The plant step, the flight's length n (a vehicle stops at its last
        sample, n - 1) and the step's sample k0; it logs and measures nothing.
    samples : int
        Plant samples per call (a whole number of control periods keeps the
        control on its grid).
    vehicles : Carried
        As for :func:`start_each`; read and written. A vehicle that stopped or
        reached sample n - 1 does not move; one that fails keeps the sample it
        failed at (the step's next one for a failed step, as kernels.fly_euler counts).
    """
    # As in start_each: the bundles' arrays enter the parallel loop as its arguments.
    _step_rows(
        plant, variant.general, inputs, tables.reference, tables.open_loop, tables.wind_events,
        tables.dryden, law, commands, settings, samples, vehicles.carry,
        vehicles.sample, vehicles.status, vehicles.bad, vehicles.observation,
    )  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _step_rows(plant, general, inputs, reference, open_loop, wind_events, dryden, law, commands,
               settings, samples, carry, sample, status, bad, observation):  # fmt: skip
    """:func:`step_each`'s parallel loop, its bundles taken apart."""
    external = commands.shape[0] > 0
    h, n, k0, thresholds = settings.h, settings.n, settings.k0, settings.thresholds
    for v in prange(inputs.x0.shape[0]):
        # A flight ends at its sample n - 1, which is observed but not integrated.
        if status[v] != layout.STATUS_OK or sample[v] >= n - 1:
            continue
        table = commands[v] if external else open_loop
        shared = FlightTables(
            reference=reference,
            open_loop=table,
            wind_events=wind_events,
            dryden=dryden,
        )
        silent = RunSettings(
            h=h, n=n, k0=k0, record_every=0, measure=MEASURE_NONE, thresholds=thresholds
        )
        begin = sample[v]
        stop = step_vehicle(
            plant, Variant(general=general), vehicle_inputs(inputs, v), shared, law, silent, begin,
            begin + samples, carry[v], observation[v],
        )  # fmt: skip
        reached = stop.samples
        sample[v] = min(reached, n - 1) if stop.status == layout.STATUS_OK else reached
        status[v] = stop.status
        bad[v] = stop.bad_index
