"""What the environments' vehicles sense and estimate: the onboard sensors and the ESKF,
sampled once per control period (observations ``"imu"`` and ``"estimate"``).

The environments (:func:`quadsim.engine.env_kernel.step_envs`) sample each vehicle's
onboard sensors at its control samples only: at the end of every period, for the sample
that starts the next (and at a reset, for sample 0), :func:`sample_onboard` samples every
sensor due, the accelerometer with the inputs and wind held over the period just flown
(the specific force the vehicle feels as the period ends: with rotors that lag, the
thrust is a state and this is the force at the sample itself), then, observing the
estimate, runs the flight loop's filter step (:func:`quadsim.engine.estimating.estimate`:
predict from the last sample with the IMU sample held, correct with the aiding sensors
due) and holds this sample's accelerometer for the next prediction. The controllers of
the action modes then fly on the estimate (:func:`flown_on`), as a flight with
``[estimator] type = "eskf"`` does.

Every sensor therefore samples at a multiple of the control period: the IMU at the
control rate itself, the aiding sensors at rates that divide it, their latencies whole
periods (:func:`quadsim.sim.fleet.Fleet` checks it). Each vehicle carries its sensors'
state, last readings, truth history and filter in :class:`Onboard` between calls.

Whether the vehicles carry sensors is a compile-time *tag* (:func:`onboard_tag`): the
truth's tag is empty, and its loops compile none of this (:func:`flown_on` and
:func:`sample_onboard` are then the identity and nothing), as the flight loop's
:data:`quadsim.engine.onboard.SENSING` keeps the sensors out of the loops that do not
sample them. Whether a vehicle's filter runs is read at run time from its estimator block
(:func:`estimating`: the IMU's observation flies on the truth, ``type = "truth"``), so the
two observations of the sensors share one compiled kernel.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from quadsim._jit import layout
from quadsim._jit.layout import N_OPTION, N_PARAM, N_PHYS, N_STATE
from quadsim._jit.tuples import as_rows, as_tuple, row, store_row
from quadsim.control.estimation.config import E
from quadsim.control.estimation.eskf import ERROR_SIZE, NOMINAL_SIZE
from quadsim.control.estimation.kalman import WORK_EXTRA
from quadsim.engine.estimating import (
    N_ESTIMATE_LOG,
    N_HELD,
    N_SCORE,
    EstimatorArrays,
    estimate,
    estimator_arrays,
    hold_imu,
)
from quadsim.engine.plant import PlantStep, observe
from quadsim.engine.sensing import (
    ESTIMATOR_KEY,
    N_HISTORY,
    due,
    navigation_truth,
    reading_row,
    sense,
    sense_accelerometer,
    sensor_keys,
    start_sensors,
)
from quadsim.physics.sensors import FITTED, L_GPS, L_MOCAP, N_SENSOR_LOG, N_SENSOR_STATE, SLOTS

#: The observations of the environments, by name, and their codes (the truth: 0, no
#: sensor compiled; the IMU's readings: 1; the estimate of the scenario's filter: 2).
OBSERVATIONS = {"truth": 0, "imu": 1, "estimate": 2}

_GPS, _MOCAP = SLOTS["gps"], SLOTS["mocap"]
_STATE = (0.0,) * N_STATE
_PARAM = (0.0,) * N_PARAM
_PHYS = (0.0,) * N_PHYS
_SENSOR_STATE = (0.0,) * N_SENSOR_STATE
_THREE = (0.0,) * 3
_EIGHT = (0.0,) * 8
#: The compile-time tag of the general model (every option may be on): the environments'.
GENERAL = (0,)


def onboard_tag(observation: str) -> tuple:
    """The loops' compile-time tag of ``observation``: empty for the truth (no sensor
    compiled), one entry for either observation of the onboard sensors."""
    return () if OBSERVATIONS[observation] == 0 else (0,)


@njit(cache=True, inline="always")
def estimating(inputs, v):
    """Whether vehicle v's filter runs (its estimator block names one), so that it observes
    and flies on the estimate, not on the truth beside its IMU's readings."""
    return inputs.estimator_block[v, E.type] != 0.0


class Onboard(NamedTuple):
    """The environments' vehicles' sensors and filters between calls, one row per vehicle
    (none, zero rows, for the truth's observation)."""

    #: (N,) int64 each vehicle's sensor seed: its episode's noise streams and the filter's
    #: initial error (quadsim.engine.sensing.sensor_keys)
    seeds: np.ndarray
    state: np.ndarray  #: (N, N_SENSOR_STATE) the sensors' state (biases, filters)
    #: (N, 1, N_SENSOR_LOG) each vehicle's last readings, one sensor log row (NaN: none yet
    #: or a dropout); a sensor's columns hold its last sample between its samples
    readings: np.ndarray
    history: np.ndarray  #: (N, rows, N_HISTORY) the recent truth that late sensors read
    #: (N, 16) the ESKF's nominal state (eskf.P_AT ...), or (N, 7) an attitude filter's
    #: quaternion and gyroscope bias (mekf.Q_AT ...)
    nominal: np.ndarray
    covariance: np.ndarray  #: (N, 15, 15) its error covariance
    work: np.ndarray  #: (N, 25, 15) its scratch
    held: np.ndarray  #: (N, N_HELD) the IMU sample held for its next prediction
    #: (N, N_SCORE) the filter's sums of its errors over the episode
    #: (quadsim.engine.estimating.SCORE_NAMES)
    score: np.ndarray
    #: (N, 12) the state the controllers fly on (layout.STATE_NAMES) from the estimate
    flown_on: np.ndarray
    #: (N, 3) the last position fix (GPS, else motion capture; m), kept over dropouts
    position: np.ndarray
    no_log: np.ndarray  #: (0, N_ESTIMATE_LOG): the filter logs nothing


def onboard_arrays(size: int, history_rows: int = 1, estimator=None) -> Onboard:
    """Fresh :class:`Onboard` arrays of ``size`` vehicles (0 for an observation of the truth)
    whose late sensors read ``history_rows`` samples back
    (:func:`quadsim.physics.sensors.history_rows`), their filters' sized for the estimator
    block ``estimator`` (the ESKF's without one)."""
    one = estimator_arrays(np.zeros(E.size) if estimator is None else estimator)
    nominal_size, error_size = one.nominal.size, one.P.shape[0]
    return Onboard(
        seeds=np.zeros(size, dtype=np.int64), state=np.zeros((size, N_SENSOR_STATE)),
        readings=np.full((size, 1, N_SENSOR_LOG), np.nan),
        history=np.zeros((size, history_rows, N_HISTORY)),
        nominal=np.zeros((size, nominal_size)),
        covariance=np.zeros((size, error_size, error_size)),
        work=np.zeros((size, *one.work.shape)),
        held=np.zeros((size, N_HELD)), score=np.zeros((size, N_SCORE)),
        flown_on=np.zeros((size, N_STATE)),
        position=np.zeros((size, 3)), no_log=np.empty((0, N_ESTIMATE_LOG)),
    )  # fmt: skip


def onboard_memory(history_rows: int) -> int:
    """Bytes of :class:`Onboard` per vehicle (8-byte numbers), for the fleet's memory check."""
    floats = (1 + N_SENSOR_STATE + N_SENSOR_LOG + history_rows * N_HISTORY + NOMINAL_SIZE
              + ERROR_SIZE * (2 * ERROR_SIZE + WORK_EXTRA) + N_HELD + N_SCORE + N_STATE
              + 3)  # fmt: skip
    return 8 * floats


def fields_of(onboard):
    """The fields of an :class:`Onboard` bundle, in its order; twelve None for None (the
    truth's kernel takes no bundle: a bundle is typed field by field at every call)."""
    return tuple(onboard) if onboard is not None else (None,) * len(Onboard._fields)


@overload(fields_of, inline="always")
def _fields_of(onboard):
    if isinstance(onboard, types.NoneType):
        return lambda onboard: (None, None, None, None, None, None, None, None, None, None, None,
                                None)  # fmt: skip
    return lambda onboard: (
        onboard.seeds, onboard.state, onboard.readings, onboard.history, onboard.nominal,
        onboard.covariance, onboard.work, onboard.held, onboard.score, onboard.flown_on,
        onboard.position, onboard.no_log,
    )  # fmt: skip


def in_block(observing, seeds, state, readings, history, nominal, covariance, work, held, score,
             flown_on, position, no_log):  # fmt: skip
    """The :class:`Onboard` bundle a block of the kernel takes, from its fields (in its order):
    None for the truth, whose blocks then take no array of it (each array a call takes costs
    two atomic reference counts, and the kernel calls a block per 16 vehicles)."""
    return Onboard(
        seeds=seeds, state=state, readings=readings, history=history, nominal=nominal,
        covariance=covariance, work=work, held=held, score=score, flown_on=flown_on,
        position=position, no_log=no_log,
    )  # fmt: skip


@overload(in_block, inline="always")
def _in_block(observing, seeds, state, readings, history, nominal, covariance, work, held,
              score, flown_on, position, no_log):  # fmt: skip
    if len(observing) == 0:

        def none(observing, seeds, state, readings, history, nominal, covariance, work, held,
                 score, flown_on, position, no_log):  # fmt: skip
            return None

        return none
    return in_block


def flown_on(observing, observed, onboard, inputs, v):
    """What vehicle v's controllers fly on at its control sample: the estimate's state
    (observing the estimate, :func:`sample_onboard` wrote it), else the truth ``observed``."""
    if estimating(inputs, v):
        return row(onboard.flown_on, v, _STATE)
    return observed


@overload(flown_on, inline="always")
def _flown_on(observing, observed, onboard, inputs, v):
    if len(observing) == 0:
        return lambda observing, observed, onboard, inputs, v: observed
    return flown_on


def sample_onboard(observing, k, h, x, previous, command, wind, plant, inputs, onboard, v):
    """Sample vehicle v's onboard sensors at its control sample ``k`` (and run its filter,
    observing the estimate), before the controller (module docstring).

    Parameters
    ----------
    observing : tuple
        The tag (:func:`onboard_tag`): nothing is done for the truth's, empty.
    k, h : int, float
        The sample and the plant step (s).
    x, previous : tuple of float
        The plant state at k, and the state the controllers flew on last (12, for the
        continuity of the Euler angles).
    command, wind : tuple of float
        The inputs and rotor commands (8) and the wind (m/s) held over the period that ends
        at k: the accelerometer's specific force.
    plant : quadsim.engine.plant.PlantStep
        The vehicle (its parameters, gravity and mixer).
    inputs : quadsim.engine.inputs.FlightInputs
        The vehicles' arrays (their sensor and estimator blocks).
    onboard : Onboard
        The vehicles' sensors and filters (row v read and written).
    v : int
        The vehicle.
    """
    t = k * h
    block = inputs.sensor_block[v]
    readings, history = onboard.readings[v], onboard.history[v]
    keys = sensor_keys(onboard.seeds[v])
    observed = observe(x, previous)
    state = start_sensors(block, keys) if k == 0 else row(onboard.state, v, _SENSOR_STATE)
    state = sense(k, t, h, x, observed, state, block, keys, readings, history)
    mixer_inv = as_rows(inputs.mixer_inv[v], 4, 4)  # the ideal actuator's rotor speeds
    state = sense_accelerometer(k, t, h, x, observed, command, wind, plant, mixer_inv, state,
                                block, keys, readings)  # fmt: skip
    store_row(onboard.state, v, state)
    sample = reading_row(block, k, readings)
    if estimating(inputs, v):
        est = EstimatorArrays(
            nominal=onboard.nominal[v], P=onboard.covariance[v], work=onboard.work[v],
            held=onboard.held[v], score=onboard.score[v], parameters=inputs.estimator_block[v],
        )  # fmt: skip
        truth = navigation_truth(x, observed)
        state_flown = estimate(k, t, h, plant.par[layout.PAR_G], truth, previous, est, block,
                               readings, keys[ESTIMATOR_KEY], onboard.no_log)  # fmt: skip
        # Held after the prediction above, which used the last sample's.
        hold_imu(est, readings, sample)
        store_row(onboard.flown_on, v, state_flown)
        return
    # A position fix: the GPS's if fitted, else motion capture's, when it sampled (a
    # dropout, NaN, keeps the last fix).
    column = L_GPS if block[_GPS + FITTED] != 0.0 else L_MOCAP
    fixed = due(block, _GPS, k) or due(block, _MOCAP, k)
    if fixed and not math.isnan(readings[sample, column]):
        for i in range(3):
            onboard.position[v, i] = readings[sample, column + i]


@overload(sample_onboard, inline="always")
def _sample_onboard(observing, k, h, x, previous, command, wind, plant, inputs, onboard, v):
    if len(observing) == 0:
        return lambda observing, k, h, x, previous, command, wind, plant, inputs, onboard, v: None
    return sample_onboard


@njit(cache=True, error_model="numpy")
def start_onboard(observing, plant, h, rows, x, measured, commands, winds, inputs, onboard):
    """Sample the onboard sensors of vehicles ``rows`` at sample 0 (a reset), and start their
    filters (observing the estimate).

    ``plant`` is a template of the plant state (its length picks the body); ``x`` (N, 16
    or 17) and ``measured`` (N, 12) the vehicles' states; ``commands`` (len(rows), 8) and
    ``winds`` (len(rows), 3) what the accelerometer reads the specific force of (the hover
    command, the wind at t = 0); the rest as for :func:`sample_onboard`.
    """
    for i in range(rows.size):
        v = rows[i]
        options = as_tuple(inputs.options[0], N_OPTION)  # one model: the first vehicle's
        vehicle = PlantStep(
            par=row(inputs.par, v, _PARAM), phys=row(inputs.phys, v, _PHYS), options=options,
            mixer=as_rows(inputs.mixer[v], 4, 4), integrator=options[layout.OPT_INTEGRATOR],
            general=GENERAL,
        )  # fmt: skip
        sample_onboard(observing, 0, h, row(x, v, plant), row(measured, v, _STATE),
                       row(commands, i, _EIGHT), row(winds, i, _THREE), vehicle, inputs,
                       onboard, v)  # fmt: skip
