"""The named bundles the compiled loops take: one declaration of every argument.

Every compiled entry point (:func:`quadsim.engine.kernels.fly_euler`,
:func:`~quadsim.engine.batch_kernel.fly_vectorised_euler`,
:func:`~quadsim.engine.batch_kernel.fly_each_euler` and their quaternion twins)
takes a handful of these named tuples instead of a long positional list, and
every caller builds them by field name, so that two arrays of the same type
cannot be swapped silently. numba passes a named tuple as a struct of its
fields: reading a field costs nothing.

* :class:`Variant`: what numba compiles a loop for (a switch tag);
* :class:`FlightInputs`: the per-flight arrays, the one list of their names. A
  flight keeps them in one record (:func:`flight_record`); a batch passes the
  same fields stacked, one row per vehicle (structure of arrays,
  :func:`stacked_fields`), and :func:`vehicle_inputs`, written from the same
  list, cuts vehicle v's row out of it;
* :class:`FlightTables`: the time tables (reference, open loop, wind), shared
  by a batch;
* the flight's control law (:class:`quadsim.control.custom.CompiledLaw`), an
  argument of its own beside the tables: numba types a bundle of arrays in C at
  every call, but a bundle holding any other object in Python (0.2 ms a call);
* :class:`RunSettings`: the step, the length and what to record and measure;
* :class:`FlightLog` and :class:`BatchOutputs`: the caller's preallocated outputs.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numba import njit


class Variant(NamedTuple):
    """The compile-time switch of the loops, a *tag*: a tuple whose length is the code.

    A tuple's length is part of its type, so numba compiles each value
    separately with the branches it does not use removed
    (:func:`quadsim.engine.kernels.switch_tag` makes a tag). The controller and
    the integrator are not here: the loops read them from the options at run time.
    """

    general: tuple  #: tag of 1 if any option beyond the seed's model is on, else of 0


class FlightInputs(NamedTuple):
    """The per-flight arrays of a loop (kernel layouts of :mod:`quadsim._jit.layout`).

    For one flight each field has the shape given here; for a batch each has
    one more, leading, axis of vehicles (the flights' arrays stacked).
    """

    x0: np.ndarray  #: initial plant state: 16 entries (Euler angles) or 17 (quaternion)
    initial_euler: np.ndarray  #: (12,) initial state in Euler-angle form (angle continuity)
    options: np.ndarray  #: (layout.N_OPTION,) int64 options, layout.OPT_*
    par: np.ndarray  #: (layout.N_PARAM,) vehicle parameters, layout.PAR_*
    gains: np.ndarray  #: (layout.N_GAIN,) PD gains, layout.KP_* / KD_*
    phys: np.ndarray  #: (layout.N_PHYS,) further physical constants, layout.PHYS_*
    mixer: np.ndarray  #: (4, 4) allocation matrix of the frame
    mixer_inv: np.ndarray  #: (4, 4) its inverse
    ctrl: np.ndarray  #: (layout.N_CTRL,) the assumed mass, then the flying controller's block
    sensors: np.ndarray  #: (2, 12) noise standard deviation and bias of each measured state
    #: (quadsim.physics.sensors.N_SENSOR_BLOCK,) the onboard sensors' parameters
    sensor_block: np.ndarray
    #: (quadsim.control.estimation.config.E.size,) what the controllers fly on: the estimator
    #: and the noise it assumes (all zero: the truth)
    estimator_block: np.ndarray
    step: np.ndarray  #: (layout.N_STEP,) z (m), phi, theta, psi (rad) desired from k0 on


#: The fields of :class:`FlightInputs` that a flight's arrays give (all but the step,
#: which single and batched flights set differently).
PER_FLIGHT = tuple(name for name in FlightInputs._fields if name != "step")
#: The element type of each field of :class:`FlightInputs` that is not float64.
FIELD_DTYPES = {"options": np.int64}


def flight_record(values: dict) -> np.ndarray:
    """One flight's :data:`PER_FLIGHT` arrays copied into one record, a structured array of
    shape (1,) with a field of each name, shaped as the array ``values[name]``.

    Flights of one kind (the same body, hence the same ``x0`` length) have records
    of one dtype, so that a batch stacks N of them with one ``np.concatenate`` and
    cuts the stacked fields out with :func:`stacked_fields`. Every field is 8 bytes
    wide, so each field's view (``record[name][0]``) is aligned and C-ordered as a
    compiled loop takes it.
    """
    record = np.zeros(1, _record_dtype(tuple(np.shape(values[name]) for name in PER_FLIGHT)))
    for name in PER_FLIGHT:
        record[name][0] = values[name]
    return record


@functools.cache
def _record_dtype(shapes: tuple) -> np.dtype:
    """The dtype of :func:`flight_record` for fields of these shapes: one object for all
    flights of one kind, so that a batch checks its records' dtypes by identity."""
    return np.dtype(
        [
            (name, FIELD_DTYPES.get(name, np.float64), shape)
            for name, shape in zip(PER_FLIGHT, shapes, strict=True)
        ]
    )


def stacked_fields(records: np.ndarray) -> dict:
    """The :data:`PER_FLIGHT` fields of N flights' records, shape (N,), by name: C-ordered
    (N, ...) writable copies, one row per flight, as the batched loops take them (the
    records may be read-only)."""
    return {name: records[name].copy(order="C") for name in PER_FLIGHT}


def inputs_of(holder, step: np.ndarray) -> FlightInputs:
    """The :class:`FlightInputs` of ``holder``'s :data:`PER_FLIGHT` attributes and ``step``.

    ``holder`` is one flight's arrays (:class:`quadsim.sim.flight_arrays.FlightArrays`)
    or a batch's, stacked (:class:`quadsim.sim.batch.BatchInputs`): a field added to
    :class:`FlightInputs` is then passed by every path.
    """
    return FlightInputs(step=step, **{name: getattr(holder, name) for name in PER_FLIGHT})


class FlightTables(NamedTuple):
    """The tables a loop reads by time; a batch's flights share them."""

    reference: np.ndarray  #: (n, 10) reference trajectory (layout.REF_*), or a (1, 10) stub
    open_loop: np.ndarray  #: (m, 5) rows (t, v1..v4) held from t on: U1..U4 or rotor speeds
    wind_events: np.ndarray  #: (e, 6) deterministic wind events (Wind.event_table)
    #: (phi, chol, c, p_inf_chol) of :func:`quadsim.physics.wind.dryden_discretisation`
    dryden: tuple


class RunSettings(NamedTuple):
    """How long and how finely a loop flies, and what it records and measures."""

    h: float  #: plant step (s); the controller runs every options[OPT_CONTROL_DECIMATION] steps
    n: int  #: samples to fly
    k0: int  #: the step's sample: the setpoints are 0 before it and ``step`` from it on
    #: single flight: log samples 0, r, 2 r, ... into consecutive rows (>= 1);
    #: batch: record the Euler-angle states every r samples, 0 for never
    record_every: int
    #: what to accumulate (quadsim.engine.accumulators.MEASURE_*); the batched loops ignore it
    measure: int
    thresholds: tuple  #: quadsim.engine.accumulators.THRESHOLDS


class FlightLog(NamedTuple):
    """A single flight's preallocated outputs."""

    log: np.ndarray  #: (ceil(n / record_every), layout.N_LOG), one row per logged sample
    #: (rows, columns) accumulators, column ``column`` filled when measuring
    #: (layout.N_ACCUMULATOR rows, N_ACCUMULATOR_SINGLE for MEASURE_SEED)
    acc: np.ndarray
    column: int  #: the column of ``acc``
    #: (rows, quadsim.physics.sensors.N_SENSOR_LOG) the onboard sensors' readings, NaN where
    #: none sampled; (0, N_SENSOR_LOG) when the flight logs none
    readings: np.ndarray
    #: (rows, quadsim.engine.sensing.N_HISTORY) the ring buffer of the recent truth that
    #: late sensors read; one row when none is late
    history: np.ndarray
    #: the flight's sensor block (FlightInputs.sensor_block), which the readings come from:
    #: here, not in the loop's FlightSetup, whose calls would count references to it every step
    sensor_parameters: np.ndarray
    #: the estimator's arrays (quadsim.engine.estimating.EstimatorArrays), with the
    #: flight's estimator block
    estimator: tuple
    #: (rows, quadsim.engine.estimating.N_ESTIMATE_LOG) the estimate at each IMU sample;
    #: (0, N_ESTIMATE_LOG) when the flight logs none
    estimate: np.ndarray


class BatchOutputs(NamedTuple):
    """A batch's preallocated outputs, one column or entry per vehicle."""

    acc: np.ndarray  #: (layout.N_ACCUMULATOR, N) the metric accumulators
    status: np.ndarray  #: (N,) int64 layout.STATUS_*
    n_valid: np.ndarray  #: (N,) int64 valid samples of each vehicle
    #: (2, N) time (s) and descent speed (m/s) of the touchdown that ended each flight,
    #: NaN where none did (kernels.FlightEnd)
    touchdown: np.ndarray
    #: (ceil(n / record_every), 12, N) Euler-angle states when recording, else any (1, 12, 1)
    record: np.ndarray
    #: (estimating.N_SCORE, N) each flight's estimation sums (estimating.SCORE_NAMES), NaN
    #: for a flight on the truth
    estimation: np.ndarray


def _vehicle_inputs():
    """The compiled ``vehicle_inputs(inputs, v)``: the :class:`FlightInputs` of row ``v`` of each
    field of ``inputs``, written out from ``FlightInputs._fields`` (numba builds a named
    tuple from its fields named one by one, not from a loop over them)."""
    rows = ", ".join(f"{field}=inputs.{field}[v]" for field in FlightInputs._fields)
    namespace: dict = {}
    # Compiled under this file's name, so numba's disk cache keeps it as it keeps the others.
    source = f"def vehicle_inputs(inputs, v):\n    return FlightInputs({rows})\n"
    exec(compile(source, __file__, "exec"), globals(), namespace)
    function = namespace["vehicle_inputs"]
    function.__module__ = __name__
    function.__doc__ = (
        "Vehicle ``v``'s :class:`FlightInputs` from a batch's stacked ones (views, no copy)."
    )
    return njit(cache=True, inline="always")(function)


vehicle_inputs = _vehicle_inputs()
