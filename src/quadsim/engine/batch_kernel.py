"""The compiled loops of many flights at once.

Two loops, both parallel over cores (numba ``prange``) and both built from
the functions a single flight uses, so that a flight gives the same numbers
alone or in a batch:

* :func:`fly_vectorised_euler` / :func:`fly_vectorised_quaternion`, for the
  seed's model (ideal actuator, no further loads, seed PD on every sample)
  with either body and any integrator. Vehicles are cut into blocks of
  ``block``; a block keeps its vehicles' state in small structure-of-arrays
  tables (quantities x vehicles) that stay in the level-1 cache, and for each
  sample one loop over the block's vehicles observes, controls, integrates
  and checks them. That loop has no branch on vehicle data and calls only
  inlined arithmetic (:mod:`quadsim._jit.trig` in place of the C library's
  trigonometry), so LLVM turns it into vector code that advances several
  vehicles per instruction. The block keeps its last :data:`HISTORY`
  samples, and a second loop accumulates their metrics every HISTORY samples.
* :func:`fly_each_euler` / :func:`fly_each_quaternion`, for every other model:
  each vehicle flies through the single-flight loop
  (:func:`quadsim.engine.kernels.fly_euler`), which accumulates its metrics while it
  flies, into a log of the recorded samples only that each thread reuses.

Both take the named bundles of :mod:`quadsim.engine.inputs`. The per-vehicle
inputs are a :class:`~quadsim.engine.inputs.FlightInputs` whose fields have one
row per vehicle (one flight's fields stacked: structure of arrays); the
:class:`~quadsim.engine.inputs.FlightTables` (reference, open-loop inputs, wind
events, turbulence filter) and the :class:`~quadsim.engine.inputs.RunSettings`
are the batch's.
Both loops accumulate the same step metrics (layout.ACC_*) with the functions
of :mod:`quadsim.engine.accumulators`, and record the Euler-angle state every ``record_every``
samples only if asked, so memory does not grow with the number of samples.

The loops compile with numpy's error model: a division by zero gives an
infinity or NaN (which the checks then catch) instead of raising, so the loop
over vehicles has no exception path and can be vectorised.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numba.extending import overload

from quadsim._jit import layout
from quadsim._jit.layout import N_GAIN, N_OPTION, N_PARAM, N_STATE
from quadsim._jit.precision import real
from quadsim._jit.tuples import (
    all_finite,
    as_tuple,
    head,
    lane,
    store_lane,
    strided_lane,
    total,
    zeros,
)
from quadsim.control.controllers import seed_pd_control
from quadsim.control.estimation.config import E
from quadsim.engine.accumulators import (
    MEASURE_STEP,
    accumulate_samples,
    channel_at_step,
)
from quadsim.engine.inputs import (
    BatchOutputs,
    FlightLog,
    FlightTables,
    RunSettings,
    Variant,
    vehicle_inputs,
)
from quadsim.engine.kernels import (
    advance_plant,
    control_parameters,
    fly,
    fly_euler,
    fly_quaternion,
)
from quadsim.engine.onboard import unlogged_onboard
from quadsim.engine.plant import PlantStep, finish_step, observe, plant_derivative_inlined
from quadsim.engine.vector_width import aligned_empty, prefer_512_bit_vectors

_PARAM = (0.0,) * N_PARAM
_GAIN = (0.0,) * N_GAIN
_FOUR = (0.0,) * 4
_STEP = (0.0,) * layout.N_STEP
#: The physical constants before the pitch limit, all the seed's model reads.
_PHYS_BEFORE_GIMBAL = (0.0,) * layout.PHYS_GIMBAL_LIMIT
#: Vehicles per block of the vectorised loop, as the tuple its length is (a compile-time
#: constant, see :func:`quadsim._jit.tuples.lane`): a block's scratch table (about 100 rows
#: of 16 floats) stays in the level-1 cache. 16 and 32 measured within noise of each other
#: here (16 ahead in four of five interleaved runs); 8 and 64 slower. One size, so one
#: compiled loop per integrator.
BLOCK = (0,) * 16
_ACC_CONSTANTS = (0.0,) * layout.ACC_CONSTANTS
_ACC_RUNNING = (0.0,) * layout.ACC_RUNNING
#: Templates of the two plant states (their lengths pick the body at compile time),
#: and of their bodies without the rotors.
_EULER_PLANT = (0.0,) * layout.N_EULER_PLANT
_QUATERNION_PLANT = (0.0,) * layout.N_QUATERNION_PLANT
_EULER_BODY = (0.0,) * (layout.N_EULER_PLANT - layout.N_ROTOR)
_QUATERNION_BODY = (0.0,) * (layout.N_QUATERNION_PLANT - layout.N_ROTOR)


# --- The vectorised loop: the seed's model -------------------------------------------
# A block's scratch table: one flat array, rows of ``block`` vehicles. One array
# with a row width fixed at compile time lets LLVM prove that no store of one
# vehicle's row can alias another row, the condition for vectorising.
_S_PREVIOUS = 0  #: 4 rows: z, phi, theta, psi observed at the previous sample
_S_MEASURED = _S_PREVIOUS + 4  #: 1 if that sample of the vehicle is valid, else 0
#: Samples per metrics pass. The pass loads and stores each accumulator once for this
#: many samples: those loads and stores, not its arithmetic, were most of its cost.
HISTORY = 4
#: Rows per sample kept for the metrics pass: _S_PREVIOUS and _S_MEASURED.
_SLOT = _S_MEASURED + 1 - _S_PREVIOUS
_SLOT_MEASURED = _S_MEASURED - _S_PREVIOUS  #: the row of the valid flag within a slot
#: HISTORY slots of _SLOT rows: the samples since the last metrics pass, sample k in
#: slot (k - k0) mod HISTORY, so that no pass spans the step sample.
_S_HISTORY = _S_MEASURED + 1
_HISTORY = (0.0,) * HISTORY  #: a template of the samples in the history
_S_PAR = _S_HISTORY + HISTORY * _SLOT
_S_GAIN = _S_PAR + N_PARAM
_S_STEP = _S_GAIN + N_GAIN
_S_MASS = _S_STEP + layout.N_STEP  #: the mass the controller assumes
_S_GIMBAL = _S_MASS + 1  #: the Euler-angle body's pitch limit
_S_STATUS = _S_GIMBAL + 1
_S_VALID = _S_STATUS + 1  #: valid samples so far
_S_ACC = _S_VALID + 1  #: the four channels' accumulators
_S_BODY = _S_ACC + 4 * layout.ACC_CHANNEL_SIZE  #: then the plant state without rotors


@njit(cache=True, inline="always")
def _previous_state(previous):
    """A 12-entry state holding the previous sample's z, phi, theta, psi (all the PD reads)."""
    zero = real(0.0, previous[0])
    return (zero, zero, previous[0], zero, zero, zero, previous[1], previous[2], previous[3],
            zero, zero, zero)  # fmt: skip


@njit(cache=True, inline="always")
def _plant_of(scratch, j, body, block):
    """Vehicle j's plant state from the scratch table (the ideal actuator's rotors are 0)."""
    x = lane(scratch, _S_BODY, j, body, block)
    zero = real(0.0, x[0])
    return x + (zero, zero, zero, zero)


@njit(cache=True, inline="always")
def _history(scratch, j, row, block):
    """Row ``row`` of each history slot of vehicle j, oldest slot first (a HISTORY-tuple)."""
    return strided_lane(scratch, _S_HISTORY + row, _SLOT, j, _HISTORY, block)


@njit(cache=True, inline="always")
def _accumulate_lane(scratch, channel, j, measured, k, block):
    """Channel ``channel``'s running accumulators of vehicle j after the HISTORY samples
    from k on (``measured``: their valid flags)."""
    row = _S_ACC + channel * layout.ACC_CHANNEL_SIZE
    constants = lane(scratch, row, j, _ACC_CONSTANTS, block)
    running = lane(scratch, row + layout.ACC_CONSTANTS, j, _ACC_RUNNING, block)
    running = accumulate_samples(constants, running, k, _history(scratch, j, channel, block),
                                 measured)  # fmt: skip
    store_lane(scratch, row + layout.ACC_CONSTANTS, j, running, block)


@njit(cache=True, inline="always")
def _measure_lane(scratch, j, k, block):
    """Vehicle j's accumulators after the HISTORY samples from k on (in the history).

    A loop of its own, after the one that flies the sample: a short loop body
    with no long dependency chain, which the processor overlaps across vehicles.
    """
    measured = _history(scratch, j, _SLOT_MEASURED, block)
    # The valid samples are those up to the flight's stop, so counting them gives n_valid.
    scratch[_S_VALID * len(block) + j] += total(measured)
    # The four channels written out: a loop would stop the loop over vehicles vectorising.
    _accumulate_lane(scratch, 0, j, measured, k, block)
    _accumulate_lane(scratch, 1, j, measured, k, block)
    _accumulate_lane(scratch, 2, j, measured, k, block)
    _accumulate_lane(scratch, 3, j, measured, k, block)


@njit(cache=True, inline="always")
def _clear_valid_flags(scratch, first, block):
    """Mark history slots ``first`` .. HISTORY - 1 of every vehicle as holding no valid sample."""
    width = len(block)
    for slot in range(first, HISTORY):
        for j in range(width):
            scratch[(_S_HISTORY + slot * _SLOT + _SLOT_MEASURED) * width + j] = 0.0


@njit(cache=True, inline="always")
def _keep_sample(scratch, slot, block):
    """Copy the block's last sample (_S_PREVIOUS and _S_MEASURED) into history slot ``slot``.

    A plain copy of consecutive rows: the slot is known only at run time, and a store at
    a row known only at run time would stop the sample pass from vectorising.
    """
    width = len(block)
    start = (_S_HISTORY + slot * _SLOT) * width
    for i in range(_SLOT * width):
        scratch[start + i] = scratch[_S_PREVIOUS * width + i]


@njit(cache=True, inline="always")
def _start_lane(scratch, j, block, thresholds):
    """Vehicle j's accumulators at the step sample, after the sample pass has stored its
    observed values in _S_PREVIOUS and before they are accumulated."""
    observed = lane(scratch, _S_PREVIOUS, j, _FOUR, block)
    setpoints = lane(scratch, _S_STEP, j, _STEP, block)
    for c in range(4):
        row = _S_ACC + c * layout.ACC_CHANNEL_SIZE
        last = scratch[(row + layout.ACC_LAST_VALUE) * len(block) + j]
        store_lane(scratch, row, j, channel_at_step(observed[c], setpoints[c], thresholds, last),
                   block)  # fmt: skip


@njit(cache=True, inline="always")
def _vectorised_sample(scratch, j, k, k0, t, last, h, options, integrator, body, block):
    """Sample k of vehicle j of a seed-model block: what kernels.fly does, without branches."""
    vehicle = lane(scratch, _S_PAR, j, _PARAM, block)
    control_par = control_parameters(vehicle, scratch[_S_MASS * len(block) + j])
    gimbal = scratch[_S_GIMBAL * len(block) + j]
    phys = zeros(_PHYS_BEFORE_GIMBAL, gimbal) + (gimbal,)
    x = _plant_of(scratch, j, body, block)
    previous = _previous_state(lane(scratch, _S_PREVIOUS, j, _FOUR, block))
    observed = observe(x, previous)
    zero = real(0.0, x[0])  # the constants in the table's precision (quadsim._jit.precision)
    setpoint = lane(scratch, _S_STEP, j, _STEP, block) if k >= k0 else (zero, zero, zero, zero)
    # What control_update does for the seed's PD with the ideal actuator.
    u = seed_pd_control(observed, previous, k == 0, setpoint,
                        lane(scratch, _S_GAIN, j, _GAIN, block), control_par,
                        options[layout.OPT_THRUST_LAW], h)  # fmt: skip
    status = scratch[_S_STATUS * len(block) + j]
    ok = status == real(layout.STATUS_OK, zero)
    valid = ok and all_finite(u)
    scratch[_S_MEASURED * len(block) + j] = real(1.0, zero) if valid else zero
    # In the table's precision even where unread: the plant's loads are typed for every model.
    no_row = zeros(_FOUR, zero)
    plant = PlantStep(
        par=vehicle,
        phys=phys,
        options=options,
        mixer=(no_row, no_row, no_row, no_row),
        integrator=integrator,
        general=(),
    )
    x = advance_plant(x, t, h, u + (zero, zero, zero, zero), (zero, zero, zero), plant,
                      plant_derivative_inlined)  # fmt: skip
    finite = all_finite(x)
    x, out_of_domain = finish_step(x, phys)
    # A failed input stops the flight at k, a failed step at k + 1 (as kernels.fly does).
    input_failed = ok and not valid
    stopped = valid and not last and (not finite or out_of_domain)
    code = layout.STATUS_NONFINITE if not finite else layout.STATUS_GIMBAL_LOCK
    new_status = layout.STATUS_NONFINITE if input_failed else (code if stopped else status)
    scratch[_S_STATUS * len(block) + j] = new_status
    store_lane(scratch, _S_BODY, j, head(x, body), block)
    store_lane(scratch, _S_PREVIOUS, j, (observed[layout.Z], observed[layout.PHI],
                                         observed[layout.THETA], observed[layout.PSI]),
               block)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _fly_vectorised_block(body, block, integrator, options, lo, count, inputs, settings, out,
                          precision):  # fmt: skip
    """Fly vehicles lo .. lo + count - 1 of a seed-model batch from start to end.

    ``inputs``, ``settings`` and ``out`` are the batch's (see :func:`fly_vectorised_euler`).
    Lanes past ``count`` (the last block of a batch) fly a copy of vehicle lo
    and are dropped. The block's tables, and so every sample's arithmetic, are of
    ``precision``'s float type: the inputs are rounded to it once, and the outputs
    widened to float64 once.
    """
    prefer_512_bit_vectors()
    width = len(block)
    scratch = aligned_empty((_S_BODY + len(body)) * width, precision)
    like = scratch[0]  # a float of the tables' precision: only its type is read
    h, n, k0 = real(settings.h, like), settings.n, settings.k0
    lower, upper, reached, band = settings.thresholds
    thresholds = (real(lower, like), real(upper, like), real(reached, like), real(band, like))
    record_every = settings.record_every
    for j in range(width):
        v = lo + j if j < count else lo
        for i in range(len(body)):
            scratch[(_S_BODY + i) * width + j] = inputs.x0[v, i]
        for c, index in enumerate((layout.Z, layout.PHI, layout.THETA, layout.PSI)):
            scratch[(_S_PREVIOUS + c) * width + j] = inputs.initial_euler[v, index]
        for i in range(N_PARAM):
            scratch[(_S_PAR + i) * width + j] = inputs.par[v, i]
        for i in range(N_GAIN):
            scratch[(_S_GAIN + i) * width + j] = inputs.gains[v, i]
        for i in range(layout.N_STEP):
            scratch[(_S_STEP + i) * width + j] = inputs.step[v, i]
        scratch[_S_MASS * width + j] = inputs.ctrl[v, layout.CTRL_MASS]
        scratch[_S_GIMBAL * width + j] = inputs.phys[v, layout.PHYS_GIMBAL_LIMIT]
        scratch[_S_STATUS * width + j] = layout.STATUS_OK
        scratch[_S_VALID * width + j] = 0.0
        for c in range(4):
            store_lane(scratch, _S_ACC + c * layout.ACC_CHANNEL_SIZE, j,
                       channel_at_step(real(0.0, like), real(0.0, like), thresholds,
                                       real(math.nan, like)), block)  # fmt: skip
    # The first pass may begin past slot 0: the slots before hold no sample.
    _clear_valid_flags(scratch, 0, block)
    for k in range(n):
        t = real(k, like) * h
        if record_every > 0 and k % record_every == 0:
            _record_vectorised(out.record, k // record_every, scratch, lo, count, k, body, block)
        last = k == n - 1
        for j in range(width):
            _vectorised_sample(scratch, j, k, k0, t, last, h, options, integrator, body, block)
        if k == k0:
            for j in range(width):
                _start_lane(scratch, j, block, thresholds)
        slot = (k - k0) % HISTORY
        _keep_sample(scratch, slot, block)
        if slot == HISTORY - 1 or last:
            # The slots after the last sample hold the previous pass's: not valid now.
            _clear_valid_flags(scratch, slot + 1, block)
            for j in range(width):
                _measure_lane(scratch, j, k - slot, block)
    for j in range(count):
        v = lo + j
        for i in range(4 * layout.ACC_CHANNEL_SIZE):
            out.acc[i, v] = scratch[(_S_ACC + i) * width + j]
        out.acc[layout.ACC_POSITION_SQ, v] = math.nan
        out.acc[layout.ACC_POSITION_MAX, v] = math.nan
        out.status[v] = int(scratch[_S_STATUS * width + j])
        out.n_valid[v] = int(scratch[_S_VALID * width + j])
        # The seed's model has no ground: no flight of it ends at a touchdown.
        out.touchdown[0, v] = math.nan
        out.touchdown[1, v] = math.nan


@njit(cache=True, error_model="numpy")
def _record_vectorised(record, row, scratch, lo, count, k, body, block):
    """Store the Euler-angle states of a block's valid vehicles at sample k in ``record[row]``."""
    width = len(block)
    for j in range(count):
        x = _plant_of(scratch, j, body, block)
        observed = observe(x, _previous_state(lane(scratch, _S_PREVIOUS, j, _FOUR, block)))
        # Not stopped yet.
        valid = scratch[_S_STATUS * width + j] == real(layout.STATUS_OK, scratch[0])
        for i in range(N_STATE):
            record[row, i, lo + j] = observed[i] if valid else math.nan


@njit(cache=True, parallel=True, error_model="numpy")
def _fly_vectorised(body, integrator, block, inputs, settings, out, precision):
    # The batch's options: its flights differ only in their seeds, which the seed's model
    # does not read.
    options = as_tuple(inputs.options[0], N_OPTION)
    # Bundles and parallel regions (numba 0.68): a named tuple that holds tuples (the
    # tags, the thresholds) cannot enter one, and stores through an array field of a named
    # tuple made outside one are lost. So the fields enter the region alone, and the
    # bundles are made again inside it. (Reading through ``inputs`` is safe.)
    h, n, k0, record_every = settings.h, settings.n, settings.k0, settings.record_every
    measure, thresholds = settings.measure, settings.thresholds
    acc, status, n_valid, record = out.acc, out.status, out.n_valid, out.record
    touchdown, estimation = out.touchdown, out.estimation
    vehicles = inputs.x0.shape[0]
    width = len(block)
    for b in prange((vehicles + width - 1) // width):
        lo = b * width
        block_settings = RunSettings(
            h=h, n=n, k0=k0, record_every=record_every, measure=measure, thresholds=thresholds
        )
        block_out = BatchOutputs(
            acc=acc, status=status, n_valid=n_valid, touchdown=touchdown, record=record,
            estimation=estimation,
        )  # fmt: skip
        _fly_vectorised_block(
            body, block, integrator, options, lo, min(width, vehicles - lo), inputs,
            block_settings, block_out, precision,
        )  # fmt: skip


_VECTORISED_PARAMETERS = """
    Parameters
    ----------
    integrator : tuple
        :func:`quadsim.engine.kernels.switch_tag` of the layout.INTEGRATOR_* code: the
        one switch this loop takes while compiling (the controller is the seed PD,
        every option beyond the seed's model off).
    block : tuple
        :data:`BLOCK`: its length is the vehicles per block.
    inputs : quadsim.engine.inputs.FlightInputs
        The flights' arrays stacked, one row per vehicle. Read: ``x0`` (16 or 17),
        ``initial_euler``, ``par``, ``gains``, ``phys``, ``ctrl`` and ``step``, and the
        options of the first row (the batch's, layout.OPT_*).
    settings : quadsim.engine.inputs.RunSettings
        Plant and control step h (s), samples per flight n, the step's sample k0,
        ``record_every`` (record the Euler-angle states every this many samples;
        0: never) and the thresholds (:data:`quadsim.engine.accumulators.THRESHOLDS`).
    out : quadsim.engine.inputs.BatchOutputs
        Metric accumulators (layout.N_ACCUMULATOR, N), status and valid samples
        (N,) int64, the touchdowns (2, N) (NaN: the seed's model has no ground), and
        the record (ceil(n / record_every), 12, N) when recording, else any (1, 12, 1).
    precision : type
        ``numpy.float64`` or ``numpy.float32``: the float type of the blocks' tables and
        of every sample's arithmetic (the inputs and outputs stay float64).
"""


@njit(cache=True, error_model="numpy")
def fly_vectorised_euler(integrator, block, inputs, settings, out, precision):
    _fly_vectorised(_EULER_BODY, integrator, block, inputs, settings, out, precision)


@njit(cache=True, error_model="numpy")
def fly_vectorised_quaternion(integrator, block, inputs, settings, out, precision):
    _fly_vectorised(_QUATERNION_BODY, integrator, block, inputs, settings, out, precision)


fly_vectorised_euler.__doc__ = "Fly a seed-model batch (Euler angles).\n" + _VECTORISED_PARAMETERS
fly_vectorised_quaternion.__doc__ = (
    "Fly a seed-model batch, quaternion body.\n" + _VECTORISED_PARAMETERS
)


# --- Every other model: one single-flight loop per vehicle ---------------------------


def fly_plant(plant, variant, inputs, tables, law, settings, out):
    """:func:`~quadsim.engine.kernels.fly_euler` or :func:`~quadsim.engine.kernels.fly_quaternion`,
    picked by the length of the tuple ``plant``."""
    kernel = fly_euler if len(plant) == layout.N_EULER_PLANT else fly_quaternion
    return kernel(variant, inputs, tables, law, settings, out)


@overload(fly_plant)
def _fly_plant(plant, variant, inputs, tables, law, settings, out):
    # Picked while compiling, so only the body that flies is compiled.
    length = len(plant)

    def impl(plant, variant, inputs, tables, law, settings, out):
        return fly(as_tuple(inputs.x0, length), variant, inputs, tables, law, settings, out)

    return impl


@njit(cache=True, parallel=True, error_model="numpy")
def _fly_each(plant, variant, inputs, tables, law, settings, workers, out):
    vehicles = inputs.x0.shape[0]
    n, record_every = settings.n, settings.record_every
    # The loop measures while it flies, so its log holds only the recorded samples
    # (with nothing recorded, sample 0 alone): memory does not grow with n.
    every = record_every if record_every > 0 else n
    rows = (n + every - 1) // every
    h, k0, thresholds = settings.h, settings.k0, settings.thresholds
    # The fields of the bundles enter the parallel region alone (see _fly_vectorised).
    acc, status, n_valid, record = out.acc, out.status, out.n_valid, out.record
    touchdown, estimation = out.touchdown, out.estimation
    general = variant.general
    reference, open_loop, wind_events = tables.reference, tables.open_loop, tables.wind_events
    dryden = tables.dryden
    for w in prange(workers):
        log = np.zeros((rows, layout.N_LOG))
        flown = RunSettings(
            h=h, n=n, k0=k0, record_every=every, measure=MEASURE_STEP, thresholds=thresholds
        )
        shared = FlightTables(
            reference=reference,
            open_loop=open_loop,
            wind_events=wind_events,
            dryden=dryden,
        )
        tags = Variant(general=general)
        # Each worker flies a contiguous run of vehicles: interleaved (v = w, w + workers,
        # ...), two threads wrote neighbouring columns of ``acc`` at every sample, and the
        # shared cache lines made two threads slower than one (benchmarks/bench_step.py).
        chunk = (vehicles + workers - 1) // workers
        for v in range(w * chunk, min(vehicles, (w + 1) * chunk)):
            vehicle = vehicle_inputs(inputs, v)
            # Batched flights log no sensor readings nor estimates; their sensors are sampled
            # only for an estimator to fly on.
            readings, history, estimator, estimate = unlogged_onboard(
                vehicle.sensor_block, vehicle.estimator_block
            )
            out = FlightLog(log=log, acc=acc, column=v, readings=readings, history=history,
                            sensor_parameters=vehicle.sensor_block, estimator=estimator,
                            estimate=estimate)  # fmt: skip
            end = fly_plant(plant, tags, vehicle, shared, law, flown, out)
            status[v] = end.status
            n_valid[v] = end.samples
            touchdown[0, v] = end.touchdown_time
            touchdown[1, v] = end.touchdown_speed
            if vehicle.estimator_block[E.type] != 0.0:
                for i in range(estimation.shape[0]):
                    estimation[i, v] = estimator.score[i]
            valid = end.samples
            if record_every > 0:
                for row in range(record.shape[0]):
                    for i in range(N_STATE):
                        record[row, i, v] = log[row, i] if row * every < valid else math.nan


_EACH_PARAMETERS = """
    Parameters
    ----------
    variant : quadsim.engine.inputs.Variant
        The batch's tags.
    inputs : quadsim.engine.inputs.FlightInputs
        The flights' arrays stacked, one row per vehicle (first axis) of what
        :func:`quadsim.engine.kernels.fly_euler` takes.
    tables : quadsim.engine.inputs.FlightTables
        The batch's tables, as :func:`quadsim.engine.kernels.fly_euler` takes them.
    law : int
        The batch's control law's address, as :func:`quadsim.engine.kernels.fly_euler`
        takes it.
    settings : quadsim.engine.inputs.RunSettings
        As for :func:`fly_vectorised_euler` (``measure`` is ignored: the loop
        accumulates the step metrics).
    workers : int
        Logs to use in parallel (one per thread); worker w flies vehicles
        w * ceil(N / workers) onwards, a contiguous run, in log w.
    out : quadsim.engine.inputs.BatchOutputs
        As for :func:`fly_vectorised_euler`; ``touchdown`` holds each flight's
        (:class:`quadsim.engine.kernels.FlightEnd`).
"""


@njit(cache=True, error_model="numpy")
def fly_each_euler(variant, inputs, tables, law, settings, workers, out):
    _fly_each(_EULER_PLANT, variant, inputs, tables, law, settings, workers, out)


@njit(cache=True, error_model="numpy")
def fly_each_quaternion(variant, inputs, tables, law, settings, workers, out):
    _fly_each(_QUATERNION_PLANT, variant, inputs, tables, law, settings, workers, out)


fly_each_euler.__doc__ = "Fly a batch of Euler-angle plants one by one.\n" + _EACH_PARAMETERS
fly_each_quaternion.__doc__ = "Fly a batch of quaternion plants one by one.\n" + _EACH_PARAMETERS
