"""Bounded memory: a flight's size known before it is allocated, a budget, decimated logging.

Independent references: hand-counted bytes, tracemalloc's record of what numpy
really allocates, the undecimated flight's own trajectory (every Nth row) and
``quadsim.analysis.metrics`` (numpy, not the compiled accumulators) on its full record.
"""

from __future__ import annotations

import json
import math
import tomllib
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import quadsim
from cli_helpers import run_cli
from quadsim._jit import layout
from quadsim.analysis.measure import fly, seed_time_offset
from quadsim.analysis.metrics import seed_metrics, step_metrics
from quadsim.engine.accumulators import N_ACCUMULATOR_SINGLE
from quadsim.io.scenario_file import ScenarioFileError, load_scenario, run_spec_from_dict
from quadsim.sim import memory
from quadsim.sim.memory import FlightTooLargeError, flight_memory, parse_memory_size
from quadsim.sim.options import ModelOptions
from sweep_helpers import write_spec

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
BUDGET = memory.MEMORY_BUDGET_VARIABLE


def _file(name: str, **changes) -> dict:
    """A shipped scenario parsed, with tables replaced or added by ``changes``."""
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    for table, values in changes.items():
        data[table] = {**data.get(table, {}), **values}
    return data


# --- flight_memory ---------------------------------------------------------------
def test_flight_memory_by_hand():
    # The seed: 10001 samples, each a 36-float log row, its index, time and 4 setpoints.
    seed = quadsim.StepScenario.seed()
    assert flight_memory(seed, ModelOptions()) == 10001 * (36 + 1 + 1 + 4) * 8
    # Every 1000th: samples 0, 1000, ..., 10000 (11 rows), and the accumulators.
    assert flight_memory(seed, ModelOptions(), 1000) == 11 * 42 * 8 + N_ACCUMULATOR_SINGLE * 8
    # 1e5 s at 1 ms: 1e8 + 1 samples, 33.6 GB undecimated; 1e9 s: 1e12 + 1 samples.
    long = quadsim.StepScenario(duration=1e5)
    assert flight_memory(long, ModelOptions()) == (10**8 + 1) * 336
    assert flight_memory(quadsim.StepScenario(duration=1e9), ModelOptions()) == (10**12 + 1) * 336


def _peak_bytes(function) -> int:
    """The most memory traced while ``function()`` runs (numpy reports its buffers)."""
    tracemalloc.start()
    try:
        function()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize(
    ("name", "record_every"),
    [
        ("seed", 1),
        ("seed", 7),
        ("pid_anti_windup", 1),
        ("cascade_step", 3),
        ("crazyflie2_eskf_mocap", 1),
    ],
)
def test_flight_memory_is_what_numpy_allocates(name, record_every):
    """The growth of the traced peak between a 4 s and a 12 s flight (8000 samples) is what
    flight_memory predicts: the fixed costs cancel, every per-sample array is counted."""
    specs = [
        run_spec_from_dict(_file(name, simulation={"duration": d}), name=name) for d in (4.0, 12.0)
    ]
    for spec in specs:  # compile or load the loop before measuring
        quadsim.simulate(spec.preset, spec.scenario, spec.options, record_every=record_every)
    peaks = [
        _peak_bytes(
            lambda s=spec: quadsim.simulate(
                s.preset, s.scenario, s.options, record_every=record_every
            )
        )
        for spec in specs
    ]
    predicted = [flight_memory(s.scenario, s.options, record_every) for s in specs]
    growth, expected = peaks[1] - peaks[0], predicted[1] - predicted[0]
    if specs[0].options.trajectory is None:
        assert growth == pytest.approx(expected, rel=0.05)
    else:
        # A bound: the trajectory's working arrays are counted at the largest shipped's,
        # and every other counted array is really there.
        workspace = 8000 * 8 * memory.TRAJECTORY_WORKSPACE
        assert expected - workspace <= growth <= expected


# --- the budget --------------------------------------------------------------------
def test_parse_memory_size():
    assert parse_memory_size("8G") == 8 * 2**30
    assert parse_memory_size("512MiB") == 512 * 2**20
    assert parse_memory_size("1.5k") == 1536
    assert parse_memory_size("2000000000") == 2_000_000_000
    for bad in ("", "lots", "-1G", "0", "nan", "8X"):
        with pytest.raises(ValueError, match=BUDGET):
            parse_memory_size(bad)


def test_default_budget_is_half_the_available_memory(monkeypatch):
    monkeypatch.delenv(BUDGET, raising=False)
    monkeypatch.setattr(memory, "available_memory", lambda: 10 * 2**30)
    assert memory.memory_budget() == 5 * 2**30
    monkeypatch.setattr(memory, "available_memory", lambda: 100 * 2**20)
    assert memory.memory_budget() == 64 * 2**20  # never below 64 MiB
    monkeypatch.setattr(memory, "available_memory", lambda: None)
    assert memory.memory_budget() == memory.FALLBACK_MEMORY_BUDGET
    monkeypatch.setenv(BUDGET, "3M")
    assert memory.memory_budget() == 3 * 2**20


def test_simulate_refuses_before_allocating(monkeypatch):
    """1e5 s at 1 ms (33.6 GB of log) and 1e9 s: refused before numpy allocates anything."""

    def no_allocation(*args, **kwargs):
        raise AssertionError("an array was allocated")

    monkeypatch.setenv(BUDGET, "11G")
    for function in ("zeros", "empty", "arange", "full"):
        monkeypatch.setattr(np, function, no_allocation)
    for duration in (1e5, 1e9):
        with pytest.raises(FlightTooLargeError) as caught:
            quadsim.simulate("script", quadsim.StepScenario(duration=duration))
        error = caught.value
        assert isinstance(error, ValueError)
        assert error.budget == 11 * 2**30 and error.samples == round(duration * 1000) + 1
        message = str(error)
        assert "\n" not in message and "11 GiB" in message
        # The suggested decimation fits, one less would not (1e8 samples: 336 B each).
        every = error.fitting_record_every
        assert f"record_every={every}" in message
        scenario = quadsim.StepScenario(duration=duration)
        assert flight_memory(scenario, ModelOptions(), every) <= 11 * 2**30
        assert flight_memory(scenario, ModelOptions(), every - 1) > 11 * 2**30
    with pytest.raises(FlightTooLargeError, match=r"needs 31\.3 GiB"):  # (1e8 + 1) 336 B
        quadsim.simulate("script", quadsim.StepScenario(duration=1e5))


def test_record_every_is_checked():
    for bad in (0, -3, 1.5, True, "2"):
        with pytest.raises(ValueError, match="record_every"):
            quadsim.simulate("script", record_every=bad)
    with pytest.raises(ValueError, match="reference integrator"):
        quadsim.simulate("script", options=ModelOptions(integrator="reference"), record_every=2)


# --- decimated flights equal undecimated ones ---------------------------------------
def _undecimated_and_decimated(data: dict, every: int):
    spec = run_spec_from_dict(data, name="flight")
    decimated_data = {**data, "output": {"record_every": every, "figures": False}}
    decimated = run_spec_from_dict(decimated_data, name="flight")
    assert decimated.record_every == every
    return spec, fly(spec), fly(decimated)


@pytest.mark.parametrize(
    ("name", "duration"), [("seed", 10.0), ("pid_anti_windup", 12.0), ("single_roll", 4.0)]
)
def test_decimated_step_flights_measure_every_sample(name, duration):
    every = 7
    spec, full, decimated = _undecimated_and_decimated(
        _file(name, simulation={"duration": duration}), every
    )
    # The log is every 7th row of the full flight, from sample 0, bit for bit.
    assert np.array_equal(decimated.result.log, full.result.log[::every])
    assert np.array_equal(decimated.result.t, full.result.t[::every])
    assert np.array_equal(decimated.result.setpoints, full.result.setpoints[::every])
    assert decimated.result.samples == full.result.t.size
    scenario = spec.scenario
    t = full.result.t
    k0 = scenario.step_index
    stepped = 0
    for index, amplitude, ours, theirs in zip(
        quadsim.sim.scenario.CHANNEL_STATE_INDEX, scenario.amplitudes, decimated.channels,
        full.channels, strict=True,
    ):  # fmt: skip
        if amplitude == 0.0:
            assert math.isnan(ours.seed.t98) and math.isnan(ours.step.rise_time)
            continue
        stepped += 1
        y = full.result.states[:, index]
        # The seed's metrics: exactly the undecimated run's, and numpy's on the full record.
        assert ours.seed == theirs.seed
        assert ours.seed == seed_metrics(
            t, y, amplitude=amplitude, time_offset=seed_time_offset(scenario)
        )
        # stepinfo's, against the setpoint, as step_metrics measures the full record.
        reference = step_metrics(t, y, step_time=scenario.step_time, initial=y[k0], final=amplitude)
        for field in ("rise_time", "settling_time", "overshoot"):
            assert getattr(ours.step, field) == pytest.approx(
                getattr(reference, field), rel=1e-12, abs=1e-12, nan_ok=True
            ), field
        assert ours.step.steady_state == amplitude and math.isnan(ours.step.peak)
    assert stepped


def test_decimated_tracking_flight_measures_every_sample():
    data = _file("cascade_step", simulation={"duration": 5.0})
    _, full, decimated = _undecimated_and_decimated(data, 9)
    assert np.array_equal(decimated.result.log, full.result.log[::9])
    ours, theirs = decimated.tracking, full.tracking
    assert ours.max == theirs.max
    assert ours.final == pytest.approx(theirs.final, rel=1e-12)
    assert ours.rms == pytest.approx(theirs.rms, rel=1e-9)
    assert ours.rms_axis == pytest.approx(theirs.rms_axis, rel=1e-9, abs=1e-15)


# --- the scenario file and the command line -----------------------------------------
def _scenario_file(tmp_path: Path, output: str = "", duration: float = 10.0) -> Path:
    path = tmp_path / "long.toml"
    text = (SCENARIOS / "seed.toml").read_text()
    assert text.count("duration = 10.0 ") == 1
    text = text.replace("duration = 10.0 ", f"duration = {duration!r} ")
    path.write_text(f"{text}\n[output]\nfigures = false\n{output}")
    tomllib.loads(path.read_text())  # the test's own file must be valid TOML
    return path


def test_loader_refuses_a_flight_above_the_budget(tmp_path, monkeypatch):
    path = _scenario_file(tmp_path, duration=1e5)
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == "simulation.duration"
    assert "[output] record_every = " in str(caught.value)
    # A lower budget: the 10 s seed (3.4 MB) refused, every 10th sample (0.34 MB) accepted.
    monkeypatch.setenv(BUDGET, "2M")
    with pytest.raises(ScenarioFileError, match=r"simulation\.duration: .* above the memory"):
        load_scenario(_scenario_file(tmp_path))
    assert load_scenario(_scenario_file(tmp_path, "record_every = 10\n")).record_every == 10
    # dt = 1e-300: 1e301 samples, refused by their number (the loader's limit of 1e9
    # samples comes before the memory check) before numpy is asked for them.
    tiny = tmp_path / "tiny.toml"
    text = _scenario_file(tmp_path).read_text()
    assert text.count("dt = 0.001 ") == 1
    tiny.write_text(text.replace("dt = 0.001 ", "dt = 1e-300 "))
    with pytest.raises(ScenarioFileError, match=r"simulation\.dt = 1e-300 s is 1e\+301 samples"):
        load_scenario(tiny)
    for bad, reason in (("0", "at least 1"), ("2.5", "integer")):
        with pytest.raises(ScenarioFileError, match=f"output.record_every: .*{reason}"):
            load_scenario(_scenario_file(tmp_path, f"record_every = {bad}\n"))


def test_run_refused_then_decimated(tmp_path):
    """quadsim run: exit 2, one line, nothing written; with record_every it runs and its
    metrics are those of the undecimated flight."""
    env = {BUDGET: "2M"}
    out = tmp_path / "out"
    refused = run_cli("run", str(_scenario_file(tmp_path)), "--out", str(out), env=env)
    assert refused.returncode == 2, refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: ")
    assert "simulation.duration" in lines[0] and "record_every = 2" in lines[0]
    assert "Traceback" not in refused.stderr and not out.exists()

    decimated = _scenario_file(tmp_path, "record_every = 10\n")
    ran = run_cli("run", str(decimated), "--out", str(out), env=env)
    assert ran.returncode == 0, ran.stderr
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 1001  # samples 0, 10, ..., 10000
    assert rows[-1].startswith("10.0,")
    whole = run_cli("run", str(_scenario_file(tmp_path)), "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    ours = json.loads((out / "metrics.json").read_text())
    theirs = json.loads((tmp_path / "whole" / "metrics.json").read_text())
    assert _seed_fields(ours) == _seed_fields(theirs)
    assert len(_seed_fields(ours)) == 8  # t98 and overshoot of each of the 4 channels
    run = json.loads((out / "run.json").read_text())
    assert run["record_every"] == 10 and run["samples"] == 1001


def _seed_fields(document) -> dict:
    """Every t98 and overshoot_pct in a metrics.json, by path."""
    found = {}

    def walk(node, path):
        if isinstance(node, dict):
            for key, value in node.items():
                if key in ("t98", "overshoot_pct"):
                    found[f"{path}.{key}"] = value
                else:
                    walk(value, f"{path}.{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{path}[{i}]")

    walk(document, "")
    return found


def test_run_refuses_a_billion_seconds(tmp_path):
    out = tmp_path / "out"
    refused = run_cli("run", str(_scenario_file(tmp_path, duration=1e9)), "--out", str(out))
    assert refused.returncode == 2
    lines = refused.stderr.strip().splitlines()
    # The loader's limit on samples (1e9) refuses it before the memory check would.
    assert len(lines) == 1 and "simulation.duration" in lines[0] and "1e+12 samples" in lines[0]
    assert "Traceback" not in refused.stderr and not out.exists()


def test_simulate_names_the_size_of_a_billion_seconds_and_a_tiny_step():
    # 1e12 + 1 samples of 336 bytes (the log's 36 floats, time, setpoints): 306 TiB.
    with pytest.raises(FlightTooLargeError, match=r"1000000000001 samples: .* 306 TiB"):
        quadsim.simulate("script", quadsim.StepScenario(duration=1e9))
    with pytest.raises(FlightTooLargeError, match=r"1e\+301 samples: .*years"):
        quadsim.simulate("script", quadsim.StepScenario(dt=1e-300))


def test_sweep_refuses_tracking_flights_above_the_budget(tmp_path):
    """A sweep's extremes are checked as batched flights: no log, but a tracking flight's
    reference table (88 B a sample) grows with its duration."""
    base = (SCENARIOS / "cascade_step.toml").read_text()
    spec = write_spec(tmp_path, '[grid]\n"simulation.duration" = [5.0, 1e7]\n', base=base)
    refused = run_cli("sweep", str(spec), "--out", str(tmp_path / "out"), env={BUDGET: "100M"})
    assert refused.returncode == 2, refused.stderr
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "simulation.duration" in lines[0] and "1e+07" in lines[0]
    assert not (tmp_path / "out").exists()


def test_sweep_flights_need_no_log(tmp_path, monkeypatch):
    """The same budget that refuses a 20 s single flight accepts it in a sweep."""
    from quadsim.sweep.spec import load_sweep

    monkeypatch.setenv(BUDGET, "2M")
    spec = write_spec(tmp_path, '[grid]\n"simulation.duration" = [5.0, 20.0]\n')
    assert load_sweep(spec).n_flights == 2
    assert layout.N_LOG == 36
