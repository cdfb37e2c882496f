"""How a flight ends is one named record (kernels.FlightEnd), the same alone or batched.

The touchdown's time and descent speed travel in fields of their own, not in the
failing-index slot, and a batch reports them per flight as its single flight does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim.engine.kernels import FlightEnd
from quadsim.io.scenario_file import load_scenario
from quadsim.sim.batch import fly_batch
from quadsim.sim.flight_arrays import kernel_arguments
from scenario_helpers import SCENARIOS


@pytest.mark.parametrize(("name", "status"), [("takeoff_land", "landed"), ("crash", "crashed")])
def test_a_touchdown_is_reported_alone_and_batched_to_the_bit(name, status):
    spec = load_scenario(SCENARIOS / f"{name}.toml")
    single = spec.simulate()
    assert single.status == status
    batch = fly_batch([spec, spec])
    assert list(batch.status) == [status, status]
    time, speed = single.touchdown
    assert time > 0.0 and speed > 0.0
    # Bit for bit: the same loop, the same record.
    assert batch.touchdown_time.tolist() == [time, time]
    assert batch.touchdown_speed.tolist() == [speed, speed]


def test_the_loop_returns_the_named_record():
    spec = load_scenario(SCENARIOS / "crash.toml")
    call = kernel_arguments(spec.preset, spec.scenario, spec.options)
    end = call.run()
    assert isinstance(end, FlightEnd)
    assert end.status == 4 and end.bad_index == -1
    # The time is the sample's after the touchdown step, as the result's arrays end.
    assert end.touchdown_time == end.samples * call.h
    assert end.touchdown_speed > spec.options.ground.touchdown_speed


def test_flights_without_a_touchdown_report_none():
    seed = load_scenario(SCENARIOS / "seed.toml")
    motors = load_scenario(SCENARIOS / "motors.toml")
    batch = fly_batch([seed, motors])  # the vectorised loop, then the other
    assert np.isnan(batch.touchdown_time).all() and np.isnan(batch.touchdown_speed).all()
    assert seed.simulate().touchdown is None
    assert math.isnan(kernel_arguments(seed.preset, seed.scenario, seed.options).run()[3])
