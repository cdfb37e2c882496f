"""A loaded run keeps the flight arrays its checks built: flying it builds them no more."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import scenario_helpers as helpers
from quadsim.io.scenario_file import load_scenario
from quadsim.sim import batch, flight_arrays, simulation, stepper
from quadsim.sim.batch import fly_batch
from quadsim.sim.simulation import simulate
from quadsim.sim.stepper import Stepper


@pytest.fixture
def counts(monkeypatch):
    """Calls of flight_arrays and of the memory check from here on, by name."""
    calls = {"flight_arrays": 0, "check_flight_memory": 0}

    def counted(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)

        return wrapper

    build = counted("flight_arrays", flight_arrays.flight_arrays)
    for module in (flight_arrays, batch, stepper):
        monkeypatch.setattr(module, "flight_arrays", build)
    monkeypatch.setattr(
        simulation,
        "check_flight_memory",
        counted("check_flight_memory", simulation.check_flight_memory),
    )
    return calls


def seed_run():
    return load_scenario(helpers.SCENARIOS / "seed.toml")


def test_a_loaded_run_keeps_its_arrays_read_only():
    run = seed_run()
    assert run.flight is not None
    with pytest.raises(ValueError, match="read-only"):
        run.flight.par[0] = 2.0
    with pytest.raises(ValueError, match="read-only"):
        run.flight.reference[0, 0] = 2.0
    # A changed run may fly something else: it keeps nothing, and is built again.
    assert dataclasses.replace(run, options=run.options).flight is None
    assert dataclasses.replace(run, record_every=2).flight is None


def test_flying_a_loaded_run_neither_builds_nor_checks_it_again(counts):
    run = seed_run()
    kept = run.flight
    before = kept.row.copy()
    counts.update(flight_arrays=0, check_flight_memory=0)
    flown = run.simulate()
    table = fly_batch([run, run]).table()
    Stepper([run, run])
    assert counts == {"flight_arrays": 0, "check_flight_memory": 0}
    assert run.flight is kept
    np.testing.assert_array_equal(kept.row, before)  # the loops flew copies
    # The same flight built from the bare objects, bit for bit.
    bare = simulate(run.preset, run.scenario, run.options, record_every=run.record_every)
    assert counts == {"flight_arrays": 1, "check_flight_memory": 1}
    np.testing.assert_array_equal(flown.log, bare.log)
    again = fly_batch([(run.preset, run.scenario, run.options)] * 2).table()
    for name, column in table.items():
        np.testing.assert_array_equal(column, again[name], err_msg=name)


def test_a_changed_run_is_built_again(counts):
    run = dataclasses.replace(seed_run(), record_every=2)
    counts.update(flight_arrays=0, check_flight_memory=0)
    run.simulate()
    assert counts == {"flight_arrays": 1, "check_flight_memory": 1}


def test_the_reference_is_evaluated_once_when_loading_and_not_when_flying(monkeypatch):
    data = helpers.scenario_data("cascade_circle", duration=0.5)
    trajectory = type(helpers.run_of(data).options.trajectory)
    evaluated = []
    table = trajectory.reference_table

    def counted(self, t):
        evaluated.append(t.size)
        return table(self, t)

    monkeypatch.setattr(trajectory, "reference_table", counted)
    run = helpers.run_of(data)
    assert len(evaluated) == 1
    fly_batch([run])
    assert len(evaluated) == 1
