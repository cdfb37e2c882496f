"""What the vehicle senses and estimates at a sample of the flight loop, around its controller.

:func:`before_control` samples the sensors that read the state alone and, on a flight that
flies on an estimate, runs the estimator, giving the state the controllers fly on;
:func:`after_control` samples the accelerometer, which reads the specific force of the inputs
just set, and holds it for the estimator's next prediction. Both do nothing on a loop whose
``general`` tag is shorter than :data:`SENSING` (the seed's, and every flight without
onboard sensors): those compile none of it, so that sensors and estimators cost their first
runs nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import overload

from quadsim._jit import layout
from quadsim.control.estimation.config import E
from quadsim.engine.estimating import N_ESTIMATE_LOG, estimate, estimator_arrays, hold_imu
from quadsim.engine.sensing import (
    ESTIMATOR_KEY,
    N_HISTORY,
    due,
    navigation_truth,
    reading_row,
    sense,
    sense_accelerometer,
    start_sensors,
)
from quadsim.physics.sensors import DELAY, FITTED, N_SENSOR_LOG, SLOTS

#: The length of the ``general`` tag of a loop that samples onboard sensors (1: options
#: beyond the seed's, none sampled; 0: the seed's model).
SENSING = 2
_IMU = SLOTS["imu"]
_SLOTS = tuple(SLOTS.values())


@njit(cache=True, inline="always")
def _sampling(general, setup, out):
    """Whether the loop samples sensors: a sensing loop, sensors fitted, a log to fill."""
    return len(general) >= SENSING and setup.sensing and out.readings.shape[0] > 0


def before_control(general, k, t, h, x, observed, measured, state, plant, setup, out):
    """Sensors and estimator at sample ``k``, before the controller: (the sensors' state, the
    12-state the controllers fly on).

    Parameters
    ----------
    general : tuple
        The loop's tag.
    k, t, h : int, float, float
        The sample, its time (s) and the plant step (s).
    x, observed : tuple of float
        The plant state and its Euler-angle state at k.
    measured : tuple of float
        What the controllers flew on at the last control sample (held between IMU samples).
    state : tuple of float
        The sensors' state (started at sample 0).
    plant : quadsim.engine.plant.PlantStep
        The vehicle (its gravity).
    setup : quadsim.engine.kernels.FlightSetup
        The flight's constants.
    out : quadsim.engine.inputs.FlightLog
        The flight's sensor block, logs and filter.
    """
    if not _sampling(general, setup, out):
        return state, observed
    block, keys = out.sensor_parameters, setup.sensor_keys
    if k == 0:
        state = start_sensors(block, keys)
    state = sense(k, t, h, x, observed, state, block, keys, out.readings, out.history)
    if not setup.estimating:
        return state, observed
    if due(block, _IMU, k):
        truth = navigation_truth(x, observed)
        measured = estimate(k, t, h, plant.par[layout.PAR_G], truth, measured, out.estimator,
                            block, out.readings, keys[ESTIMATOR_KEY], out.estimate)  # fmt: skip
    return state, measured


def after_control(general, k, t, h, x, observed, command, wind, plant, state, setup, out):
    """The accelerometer at sample ``k``, after the controller set ``command`` (inputs and
    rotor commands) held with ``wind`` (m/s) over the next step; the sensors' next state."""
    if not _sampling(general, setup, out):
        return state
    block = out.sensor_parameters
    state = sense_accelerometer(k, t, h, x, observed, command, wind, plant, setup.mixer_inv,
                                state, block, setup.sensor_keys, out.readings)  # fmt: skip
    if setup.estimating and due(block, _IMU, k):
        hold_imu(out.estimator, out.readings, reading_row(block, k, out.readings))
    return state


@overload(before_control, inline="always")
def _before_control(general, k, t, h, x, observed, measured, state, plant, setup, out):
    if len(general) < SENSING:
        return lambda general, k, t, h, x, observed, measured, state, plant, setup, out: (
            state, observed,
        )  # fmt: skip
    # The same as the Python function (which runs with the JIT off), compiled.
    return before_control


@overload(after_control, inline="always")
def _after_control(general, k, t, h, x, observed, command, wind, plant, state, setup, out):
    if len(general) < SENSING:
        return lambda general, k, t, h, x, observed, command, wind, plant, state, setup, out: state
    return after_control


@njit(cache=True)
def unlogged_onboard(sensors, estimator):
    """The sensor log, truth history and filter of a flight that logs neither its readings
    nor its estimate (a batch's vehicle): a one-row sensor log if it flies on an estimate
    (which reads the readings back), none if it does not (its sensors are not sampled)."""
    rows = 1
    for slot in _SLOTS:
        if sensors[slot + FITTED] != 0.0:
            rows = max(rows, int(sensors[slot + DELAY]) + 1)
    readings = np.full((1 if estimator[E.type] != 0.0 else 0, N_SENSOR_LOG), np.nan)
    return (
        readings,
        np.zeros((rows, N_HISTORY)),
        estimator_arrays(estimator),
        np.empty((0, N_ESTIMATE_LOG)),
    )
