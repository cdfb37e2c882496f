"""Sweeps in this process: the table equals fly_batch of RunSpecs built here, the draws are
reproducible and independent of the chunking, resume gives the uninterrupted table, and every
example spec in sweeps/ runs (and the physics of mass_error.toml checks out).
"""

from __future__ import annotations

import copy
import io
import itertools
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import quadsim.sweep.plan
from quadsim.cli import main
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.sim.batch import METRIC_COLUMNS, fly_batch
from quadsim.sweep.plan import plan_work
from quadsim.sweep.runner import Progress, SweepInterrupted, run_chunk, run_sweep
from quadsim.sweep.spec import (
    RandomParameter,
    draw,
    flight_overrides,
    flight_scenario,
    flight_values,
    load_sweep,
    scenario_schema,
    schema_paths,
)
from quadsim.sweep.store import (
    FORMATS,
    SweepOutputError,
    chunk_path,
    column_kinds,
    read_table,
    table_columns,
)
from sweep_helpers import BASE, RANDOM_SPEC, assert_tables_equal, final_table, write_spec

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"
EXAMPLES = sorted(SWEEPS.glob("*.toml"))


# --- The table equals fly_batch of the same flights -----------------------------------
def test_grid_sweep_rows_equal_fly_batch_of_runspecs_built_independently(tmp_path):
    spec_path = write_spec(
        tmp_path,
        """chunk_size = 5
[grid]
"controller.gains.kp_z" = [1.0, 2.5]
"vehicle.mass" = { start = 0.5, stop = 0.7, num = 3 }
"initial.position[2]" = [0.0, 0.3]
""",
    )
    result = run_sweep(load_sweep(spec_path), tmp_path / "out")
    table = final_table(result)

    kp_values, masses, heights = [1.0, 2.5], [0.5, 0.6, 0.7], [0.0, 0.3]
    runs = []
    for kp, mass, z0 in itertools.product(kp_values, masses, heights):
        data = tomllib.loads(BASE)
        data["controller"] = {"gains": {"kp_z": kp}}
        data["vehicle"] = {"mass": mass}
        data["initial"] = {"position": [0.0, 0.0, z0]}
        runs.append(run_spec_from_dict(data))
    expected = fly_batch(runs).table()

    assert result.spec.n_chunks == 3
    assert len(list((tmp_path / "out" / "chunks").iterdir())) == 3
    assert list(table) == ["flight", "controller.gains.kp_z", "vehicle.mass",
                           "initial.position[2]", "status", *METRIC_COLUMNS]  # fmt: skip
    assert np.array_equal(table["flight"], np.arange(12))
    product = np.array(list(itertools.product(kp_values, masses, heights)))
    assert np.array_equal(table["controller.gains.kp_z"], product[:, 0])
    assert np.allclose(table["vehicle.mass"], product[:, 1], rtol=0, atol=1e-15)
    assert np.array_equal(table["initial.position[2]"], product[:, 2])
    assert list(table["status"]) == list(expected["status"])
    for name in METRIC_COLUMNS:
        assert np.array_equal(table[name], expected[name], equal_nan=True), name

    # One row by hand: the last flight flown alone by quadsim.simulate.
    alone = runs[-1].simulate()
    assert table["t_end"][-1] == alone.t[-1] == 2.0
    assert table["altitude_final_error"][-1] == pytest.approx(alone["z"][-1] - 1.0, abs=1e-12)
    assert table["roll_final_error"][-1] == pytest.approx(alone["phi"][-1] - 0.5, abs=1e-12)


def test_random_draws_are_reproducible_and_independent_of_the_chunk_size(tmp_path):
    tables = []
    for chunk_size in (3, 7, 3):
        folder = tmp_path / f"run{len(tables)}"
        spec = load_sweep(write_spec(folder, f"chunk_size = {chunk_size}\n{RANDOM_SPEC}"))
        tables.append(final_table(run_sweep(spec, folder / "out")))
    assert_tables_equal(tables[0], tables[1])
    assert_tables_equal(tables[0], tables[2])
    table = tables[0]
    assert len(table["flight"]) == 10
    assert np.all((table["vehicle.mass"] >= 0.65 * 0.8) & (table["vehicle.mass"] < 0.65 * 1.2))
    assert table["sensors.seed"].dtype == np.int64
    assert np.all((table["sensors.seed"] >= 0) & (table["sensors.seed"] <= 1000))
    # Grid points in order, each with its five samples; every draw different.
    assert list(table["controller.gains.kp_z"]) == [1.5] * 5 + [2.5] * 5
    assert len(set(table["vehicle.mass"])) == 10
    assert set(table["status"]) == {"success"}


def test_a_flights_draws_are_a_pure_function_of_seed_flight_and_path():
    parameter = RandomParameter("vehicle.mass", "uniform", (0.0, 1.0), key=12345)
    whole = draw(parameter, 7, 0, 1000)
    for start, stop in ((0, 1), (37, 50), (999, 1000), (3, 700)):
        assert np.array_equal(draw(parameter, 7, start, stop), whole[start:stop])
    assert not np.array_equal(draw(parameter, 8, 0, 1000), whole)
    other_key = RandomParameter("vehicle.mass", "uniform", (0.0, 1.0), key=54321)
    assert not np.array_equal(draw(other_key, 7, 0, 1000), whole)


def test_draws_follow_their_distributions():
    n = 200_000
    uniform = draw(RandomParameter("p", "uniform", (-2.0, 3.0), key=1), 0, 0, n)
    assert uniform.min() >= -2.0 and uniform.max() < 3.0
    assert uniform.mean() == pytest.approx(0.5, abs=0.02)
    assert uniform.var() == pytest.approx(25 / 12, rel=0.02)
    normal = draw(RandomParameter("p", "normal", (1.0, 0.5), key=2), 0, 0, n)
    assert normal.mean() == pytest.approx(1.0, abs=0.005)
    assert normal.std() == pytest.approx(0.5, rel=0.01)
    integers = draw(RandomParameter("p", "integers", (-3, 4), key=3), 0, 0, n)
    assert integers.dtype == np.int64
    counts = np.bincount(integers + 3)
    assert len(counts) == 8 and counts.min() > 0.95 * n / 8  # both ends included, uniform
    relative = draw(RandomParameter("p", "uniform", (-0.1, 0.1), True, 2.0, key=4), 0, 0, n)
    assert relative.min() >= 1.8 and relative.max() < 2.2


def test_adding_a_parameter_leaves_the_others_draws_alone(tmp_path):
    one = load_sweep(write_spec(tmp_path / "one", RANDOM_SPEC))
    more = load_sweep(
        write_spec(tmp_path / "more", RANDOM_SPEC + '"vehicle.Iy" = { uniform = [0.007, 0.008] }')
    )
    a, b = flight_values(one, 0, 10), flight_values(more, 0, 10)
    for path in one.parameters:
        assert np.array_equal(a[path], b[path]), path


# --- Flights the loader refuses, formats, summary, plots --------------------------------
def test_a_combination_the_loader_refuses_is_an_invalid_row_not_a_crash(tmp_path):
    # Each value alone is fine; a step at 0.999 s in a 0.5 s flight is not.
    spec = load_sweep(
        write_spec(
            tmp_path,
            """[grid]
"simulation.duration" = [2.0, 0.5]
"setpoints.step_time" = [0.2, 0.999]
""",
        )
    )
    result = run_sweep(spec, tmp_path / "out")
    table = final_table(result)
    assert list(table["status"]) == ["success", "success", "success", "invalid"]
    assert all(math.isnan(table[name][3]) for name in METRIC_COLUMNS)
    assert result.summary["failed"] == 1 and result.summary["status"]["invalid"] == 1


def test_csv_and_parquet_tables_are_the_same_numbers(tmp_path):
    spec = load_sweep(write_spec(tmp_path, f"chunk_size = 4\n{RANDOM_SPEC}"))
    tables = {}
    for fmt in FORMATS:
        result = run_sweep(spec, tmp_path / fmt, fmt=fmt)
        assert result.table.name == f"flights.{fmt}"
        assert chunk_path(tmp_path / fmt, 2, fmt).is_file()
        tables[fmt] = final_table(result)
    assert_tables_equal(tables["parquet"], tables["csv"])
    # run_chunk alone gives the same rows, writing nothing.
    assert_tables_equal({k: v[:4] for k, v in tables["csv"].items()}, run_chunk(spec, 0))


def test_summary_and_plots_of_a_two_key_grid(tmp_path):
    spec = load_sweep(
        write_spec(
            tmp_path,
            """[grid]
"controller.gains.kp_z" = [1.0, 3.0, 6.0]
"controller.gains.kd_z" = [2.0, 4.0]
[random]
samples = 2
"vehicle.mass" = { uniform = [-0.1, 0.1], relative = true }
""",
            base=BASE.replace("duration = 2.0", "duration = 6.0"),
        )
    )
    result = run_sweep(spec, tmp_path / "out")
    table = final_table(result)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary == result.summary
    assert summary["flights"] == 12 and summary["failed"] == 0
    assert list(summary["channels"]) == ["altitude", "roll"]  # what the base steps
    for channel, entry in summary["channels"].items():
        settled = np.isfinite(table[f"{channel}_settling_time"]).sum()
        assert entry["stepped"] == 12 and entry["settled"] == settled
        assert entry["share_settled"] == settled / 12
        assert entry["settling_time"]["count"] == settled
    assert 0 < summary["channels"]["altitude"]["settled"] < 12  # kp_z = 1 is too slow
    assert summary["channels"]["altitude"]["settling_time"]["median"] == pytest.approx(
        np.median(table["altitude_settling_time"][np.isfinite(table["altitude_settling_time"])])
    )
    plots = sorted(path.name for path in (tmp_path / "out" / "plots").iterdir())
    assert plots == ["heatmap.png", "overshoot.png", "settled.png", "settling_time.png"]
    assert all((tmp_path / "out" / "plots" / name).stat().st_size > 1000 for name in plots)
    assert sorted(summary["files"]) == sorted(
        ["flights.parquet", "summary.json", *(f"plots/{name}" for name in plots)]
    )


# --- Interrupting and resuming ----------------------------------------------------------
def test_interrupted_sweep_leaves_whole_chunks_and_resume_gives_the_same_table(tmp_path):
    spec = load_sweep(write_spec(tmp_path, f"chunk_size = 2\n{RANDOM_SPEC}"))
    reference = final_table(run_sweep(spec, tmp_path / "reference"))

    def stop_after_two(chunk, done):
        if done == 2:
            raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(SweepInterrupted) as stopped:
        run_sweep(spec, out, on_chunk=stop_after_two)
    assert (stopped.value.done, stopped.value.total) == (2, 5)
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        "chunk-000000.parquet", "chunk-000001.parquet"
    ]  # fmt: skip
    assert not (out / "flights.parquet").exists()

    with pytest.raises(SweepOutputError, match=r"already holds 2 of 5 chunks.*--resume"):
        run_sweep(spec, out)
    # A damaged chunk is flown again, a complete one kept.
    chunk_path(out, 1, "parquet").write_bytes(b"not parquet")
    kept = chunk_path(out, 0, "parquet").stat().st_mtime_ns
    result = run_sweep(spec, out, resume=True)
    assert (result.chunks_run, result.chunks_skipped) == (4, 1)
    assert chunk_path(out, 0, "parquet").stat().st_mtime_ns == kept
    assert_tables_equal(final_table(result), reference)
    # Resuming a complete sweep flies nothing and rewrites the same table.
    again = run_sweep(spec, out, resume=True)
    assert (again.chunks_run, again.chunks_skipped) == (0, 5)
    assert_tables_equal(final_table(again), reference)


def test_a_folder_of_another_spec_is_refused_even_with_resume(tmp_path):
    spec = load_sweep(write_spec(tmp_path, f"chunk_size = 4\n{RANDOM_SPEC}"))
    run_sweep(spec, tmp_path / "out")
    other = load_sweep(write_spec(tmp_path, f"chunk_size = 5\n{RANDOM_SPEC}", name="other"))
    for resume in (False, True):
        with pytest.raises(SweepOutputError, match="different spec or base scenario"):
            run_sweep(other, tmp_path / "out", resume=resume)
    # The base scenario is part of what identifies the sweep, not only the spec.
    (tmp_path / "base.toml").write_text(BASE.replace("2.0", "2.5"))
    changed = load_sweep(tmp_path / "spec.toml")
    with pytest.raises(SweepOutputError, match="different spec or base scenario"):
        run_sweep(changed, tmp_path / "out", resume=True)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["digest"] == spec.digest and manifest["flights"] == 10


# --- The schema the paths are checked against --------------------------------------------
def test_every_scenario_table_and_key_is_a_sweepable_path():
    # The tables and keys as docs/scenarios.md lists them, written out here by hand.
    schema = scenario_schema()
    assert set(schema) == {
        "vehicle", "controller", "trajectory", "setpoints", "open_loop", "simulation",
        "initial", "actuator", "aerodynamics", "wind", "sensors", "estimator", "ground",
    }  # fmt: skip
    assert set(schema["vehicle"]) == {
        "preset", "mass", "arm_length", "thrust_factor", "torque_factor", "Ix", "Iy", "Iz", "g",
        "frame",
    }  # fmt: skip
    assert {"type", "assumed_mass", "thrust_law", "rate", "gains", "pid", "cascade",
            "geometric"} <= set(schema["controller"])  # fmt: skip
    assert set(schema["controller"]["gains"]) == {
        "kp_z", "kd_z", "kp_phi", "kp_theta", "kp_psi", "kd_phi", "kd_theta", "kd_psi"
    }  # fmt: skip
    assert set(schema["controller"]["pid"]) == {"altitude", "roll", "pitch", "yaw"}
    assert set(schema["setpoints"]) >= {"z", "phi", "theta", "psi", "step_time"}
    assert set(schema["wind"]) == {"constant", "step", "gust", "turbulence"}
    assert set(schema["sensors"]) == {
        "seed", "noise", "bias", "imu", "barometer", "magnetometer", "gps", "mocap", "rangefinder",
    }  # fmt: skip
    assert set(schema["sensors"]["imu"]) == {
        "rate", "lever_arm", "cutoff", "accelerometer", "gyroscope",
    }  # fmt: skip
    assert set(schema["aerodynamics"]) == {"linear_drag", "quadratic_drag", "rotational_damping"}
    assert set(schema["ground"]) == {"enabled", "touchdown_speed", "friction"}
    assert set(schema["estimator"]) == {
        "type", "initial_position_std", "initial_velocity_std", "initial_attitude_std",
        "initial_accel_bias_std", "initial_gyro_bias_std", "mahony_kp", "mahony_ki",
        "gravity_std",
    }  # fmt: skip
    paths = set(schema_paths())
    for path in ("controller.pid.altitude.ki", "controller.pid.yaw.tracking_time",
                 "wind.turbulence.seed", "sensors.noise.z", "simulation.dt",
                 "sensors.imu.gyroscope.noise_density", "sensors.gps.latency",
                 "estimator.initial_gyro_bias_std"):  # fmt: skip
        assert path in paths, path


def test_sweeping_a_key_leaves_the_base_scenario_unchanged(tmp_path):
    spec = load_sweep(write_spec(tmp_path, RANDOM_SPEC))
    base = copy.deepcopy(spec.base)
    run_chunk(spec, 0)
    assert spec.base == base
    # Only the vector whose element is swept is written out, at its default.
    assert spec.base["initial"] == {"position": [0.0, 0.0, 0.0]}
    assert "vehicle" not in spec.base


def test_each_flights_scenario_is_a_copy_of_the_base_with_its_values(tmp_path):
    # flight_scenario copies only the tables and lists on the swept paths: check that no
    # flight's values leak into the base or into another flight's scenario.
    extra = """
[wind]
gust = [{ start = 0.5, duration = 0.2, amplitude = [1.0, 0.0, 0.0] }]

[aerodynamics]
linear_drag = [0.1, 0.1, 0.1]
"""
    base = BASE + extra
    spec = load_sweep(write_spec(tmp_path, """[grid]
"wind.gust[0].amplitude[1]" = [0.5, 1.5]
"vehicle.mass" = [0.6, 0.7]
""", base=base))  # fmt: skip
    pristine = copy.deepcopy(spec.base)
    values = flight_values(spec, 0, spec.n_flights)
    scenarios = [flight_scenario(spec, flight_overrides(spec, values, row))
                 for row in range(spec.n_flights)]  # fmt: skip
    assert spec.base == pristine
    for row, data in enumerate(scenarios):
        expected = copy.deepcopy(pristine)
        expected["wind"]["gust"][0]["amplitude"][1] = values["wind.gust[0].amplitude[1]"][row]
        expected.setdefault("vehicle", {})["mass"] = values["vehicle.mass"][row]
        assert data == expected
    # What no path touches is shared, not copied.
    assert scenarios[0]["aerodynamics"] is spec.base["aerodynamics"]


# --- The examples ----------------------------------------------------------------------
@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_sweep_runs(path, tmp_path, capsys):
    out = tmp_path / path.stem
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    spec = load_sweep(path)
    assert f"{spec.name}: {spec.n_flights} flights" in printed
    table = read_table(out / "flights.parquet", "parquet", column_kinds(spec))
    assert tuple(table) == table_columns(spec)
    assert np.array_equal(table["flight"], np.arange(spec.n_flights))
    assert set(table["status"]) == {"success"}
    if path.stem == "eskf_monte_carlo":
        # Hovering on the estimate (a tracking flight: its plot is the tracking error's):
        # within the few millimetres docs/estimation.md gives, each flight its own noise.
        assert (out / "plots" / "tracking_error.png").is_file()
        assert np.all(table["position_error_rms"] < 0.005)
        assert np.median(table["position_error_rms"]) > 5e-4
        assert len(set(table["sensors.seed"])) == spec.n_flights
        # Each flight scores its estimate: sub-millimetre, consistent within a factor of
        # two on average (docs/estimation.md), and a noisier motion capture estimates worse.
        estimated = table["estimate_position_rms"]
        assert np.all((estimated > 1e-5) & (estimated < 2e-3)), estimated
        assert 4.5 < np.median(table["estimate_nees_mean"]) < 18.0
        noisy = table["sensors.mocap.position_noise"] > 1e-3
        assert np.median(estimated[noisy]) > np.median(estimated[~noisy])
        summary = json.loads((out / "summary.json").read_text())
        assert summary["estimation"]["estimate_position_rms"]["count"] == spec.n_flights
        return
    assert (out / "plots" / "settled.png").is_file()
    if path.stem == "mass_error":
        # Eq. (25) with m != m_c: the altitude settles at -(m - m_c) g / kp_z.
        expected = -(table["vehicle.mass"] - 0.65) * 9.81 / table["controller.gains.kp_z"]
        assert np.allclose(table["altitude_final_error"], expected, rtol=0, atol=1e-4)
    if path.stem == "altitude_gains":
        assert (out / "plots" / "heatmap.png").is_file()
    if path.stem.startswith("monte_carlo_"):
        assert np.all(np.abs(table["vehicle.mass"] / 0.65 - 1) <= 0.2)
        assert np.all(np.abs(table["vehicle.Ix"] / 7.5e-3 - 1) <= 0.3)
        assert len(set(table["wind.turbulence.seed"])) > 0.99 * spec.n_flights
    if path.stem == "monte_carlo_pd":
        # A heavier or lighter vehicle than the PD assumes settles off the setpoint,
        # by (m / m_c - 1) g / Kp (script law): only near-nominal masses come within 2 %.
        settled = np.isfinite(table["altitude_settling_time"])
        error = (table["vehicle.mass"] / 0.65 - 1) * 9.81 / 1.8
        near = np.abs(error) < 0.01  # half the 2 cm band: settles despite the turbulence
        assert near.sum() >= 5  # 0.01 / 1.09 of 1000 uniform masses, 13 with this seed
        assert settled[near].mean() >= 0.8
        assert not settled[np.abs(error) >= 0.04].any()  # twice the band: never settles
        assert 0 < settled.mean() < 0.1
    if path.stem == "monte_carlo_pid":
        assert np.isfinite(table["altitude_settling_time"]).mean() > 0.9


def test_every_example_is_listed_in_the_docs():
    docs = (SWEEPS.parent / "docs" / "sweeps.md").read_text()
    for path in EXAMPLES:
        assert f"`{path.name}`" in docs, path.name


def test_figures_can_be_turned_off(tmp_path):
    spec = load_sweep(write_spec(tmp_path, "[plots]\nfigures = false\n" + RANDOM_SPEC))
    result = run_sweep(spec, tmp_path / "out")
    assert result.plots == () and not (tmp_path / "out" / "plots").exists()
    assert result.summary["files"] == ["flights.parquet", "summary.json"]


def test_progress_is_one_rewritten_line_on_a_terminal_else_lines():
    lines = io.StringIO()
    progress = Progress(lines, interval=0.0, tty=False)
    progress.update("mc", 4, 8, 4, 8000)
    progress.update("mc", 8, 8, 4, 8000)
    progress.close()
    text = lines.getvalue().splitlines()
    assert len(text) == 2 and text[1].startswith("mc: 8/8 flights (100%), ")
    assert "flights/s" in text[1] and "vehicle-steps/s" in text[1] and text[1].endswith("left")
    terminal = io.StringIO()
    progress = Progress(terminal, tty=True)
    progress.update("mc", 8, 8, 8, 16000)
    progress.close()
    assert terminal.getvalue().startswith("\rmc: 8/8 flights") and terminal.getvalue()[-1] == "\n"


# --- Planned work --------------------------------------------------------------------
def test_planned_vehicle_steps_equal_the_steps_the_flights_take(tmp_path):
    # Random durations and a grid of steps: the planned count against the flown flights'
    # own t_end / dt (every flight runs to its end here).
    spec = load_sweep(write_spec(tmp_path, """chunk_size = 4
[grid]
"simulation.dt" = [0.001, 0.0025]
[random]
samples = 5
seed = 3
"simulation.duration" = { uniform = [1.0, 3.0] }
"""))  # fmt: skip
    work = plan_work(spec)
    table = final_table(run_sweep(spec, tmp_path / "out"))
    assert set(table["status"]) == {"success"}
    flown = np.floor(table["t_end"] / table["simulation.dt"] + 1e-9).sum()
    assert (work.flights, work.chunks, work.exact) == (10, 3, True)
    assert work.vehicle_steps == int(flown)
    assert work.vectorised  # the seed's model


def test_above_the_exact_count_limit_the_steps_are_bounded_by_the_ranges(tmp_path, monkeypatch):
    monkeypatch.setattr(quadsim.sweep.plan, "_EXACT_STEPS_LIMIT", 0)
    spec = load_sweep(write_spec(tmp_path, """[random]
samples = 7
"simulation.duration" = { normal = [5.0, 0.1] }
"simulation.dt" = { uniform = [0.001, 0.002] }
"""))  # fmt: skip
    work = plan_work(spec)
    # Box-Muller of a 53-bit uniform reaches sqrt(-2 ln 2^-53) = sqrt(106 ln 2) = 8.5717
    # standard deviations: at most 5.85717 s at the finest 1 ms, 5857 steps per flight.
    assert not work.exact
    assert work.vehicle_steps == 7 * 5857
    assert work.describe("mc").startswith("mc: planned: 7 flights in 1 chunks, at most 40999 ")


def test_the_estimate_uses_the_documented_nominal_rates(tmp_path):
    spec = load_sweep(
        write_spec(tmp_path, 'chunk_size = 2\n[grid]\n"vehicle.mass" = [0.6, 0.7, 0.8]\n')
    )
    work = plan_work(spec)
    # 3 flights of 2 s at 1 ms: 6000 steps; 0.3 ms to build each, 2e8 steps/s (docs/sweeps.md).
    assert work.vehicle_steps == 6000
    assert work.estimate == pytest.approx(3 * 3e-4 + 6000 / 2e8)
    assert work.describe("m", kept=1).startswith(
        "m: planned: 3 flights in 2 chunks (1 done before)"
    )
