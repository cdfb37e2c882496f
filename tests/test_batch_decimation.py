"""``record_every`` on the seed model's vectorised batch: every kept sample, bit for bit.

The independent reference is each flight flown alone (``RunSpec.simulate``, the single
flight's loop, undecimated): the batch's record of every Nth sample from sample 0 is that
flight's state at samples 0, N, 2N, ..., and decimation changes no metric.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scenario_helpers as helpers
from quadsim.sim.batch import METRIC_COLUMNS, BatchInputs, flight_triple, fly_batch
from quadsim.sim.flight_arrays import flight_arrays

DURATION = 2.0  # s at 1 ms: samples 0..2000, 2001 of them
SAMPLES = 2001


def seed_flights() -> list:
    """Five seed-model flights, each with its own mass, inertia, gain, start and step."""
    base = helpers.scenario_data("seed", DURATION)
    changes = [
        {"vehicle.mass": 0.55, "vehicle.Ix": 6.5e-3, "setpoints.z": 0.7, "setpoints.phi": 0.4},
        {"vehicle.mass": 0.62, "controller.gains.kp_z": 2.2, "setpoints.step_time": 0.3},
        {"vehicle.mass": 0.70, "vehicle.Ix": 8.5e-3, "setpoints.theta": -0.6},
        {"vehicle.mass": 0.66, "initial.position": [0.0, 0.0, 0.4], "setpoints.psi": -0.8},
        {"vehicle.mass": 0.58, "setpoints.step_time": 1.2, "setpoints.z": 1.6},
    ]
    return [helpers.run_of(base, **{"vehicle.preset": "script", **c}) for c in changes]


@pytest.fixture(scope="module")
def flights():
    runs = seed_flights()
    alone = [run.simulate().states for run in runs]
    assert all(states.shape == (SAMPLES, 12) for states in alone)
    return runs, alone


def test_the_seed_batch_is_the_vectorised_loop(flights):
    runs, _ = flights
    triples = [flight_triple(run) for run in runs]
    inputs = BatchInputs.from_flights([(flight_arrays(*t), t[1]) for t in triples])
    assert inputs.vectorised


@pytest.mark.parametrize("every", [7, 1000, 2000, 2001, 5000])
def test_decimated_batch_keeps_every_nth_sample_bit_for_bit(flights, every):
    runs, alone = flights
    batch = fly_batch(runs, record_every=every)
    assert list(batch.status) == ["success"] * len(runs)
    # ceil(2001 / every) rows: samples 0, every, ... up to 2000 (7: 286 rows, last 1995;
    # 1000: 0, 1000, 2000; 2000: 0 and 2000; 2001 and 5000: sample 0 alone).
    kept = list(range(0, SAMPLES, every))
    assert batch.trajectories.shape == (len(runs), math.ceil(SAMPLES / every), 12)
    for i, states in enumerate(alone):
        np.testing.assert_array_equal(batch.trajectories[i], states[kept])
    # Decimation records less; it measures the same: every metric as without a record.
    plain = fly_batch(runs)
    for name in METRIC_COLUMNS:
        np.testing.assert_array_equal(batch.metrics[name], plain.metrics[name], err_msg=name)
