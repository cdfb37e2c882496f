"""A user's own controller, from a file outside the package (examples/user_controller.py):
registered through a scenario's ``[controller] plugin``, it flies compiled in single
flights, batches and sweeps, the same flights as the built-in seed PD it re-implements,
to the bit; its parameters, declared once in that file, reach the loader's checks, the
JSON Schema, the docs table, the sweep paths and the kernel block."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from quadsim._jit import layout
from quadsim._util import declare
from quadsim.control import registry
from quadsim.control.custom import LawError
from quadsim.io import doc_tables, json_schema, schema
from quadsim.io.scenario_file import ScenarioFileError, load_scenario, run_spec_from_dict
from quadsim.sim.batch import fly_batch
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sim.simulation import simulate
from quadsim.sweep.runner import run_sweep
from quadsim.sweep.spec import load_sweep, schema_paths
from quadsim.sweep.store import SweepOutputError
from sweep_helpers import final_table

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "user_controller.toml"
#: The seed report's step, flown by the built-in seed PD with eq. (25)'s thrust.
BUILT_IN = {
    "vehicle": {"preset": "report"},
    "controller": {"type": "seed-pd", "thrust_law": "force"},
    "setpoints": {"step_time": 0.999, "z": 1.0, "phi": 1.0, "theta": 1.0, "psi": 1.0},
    "simulation": {"duration": 10.0},
}


@pytest.fixture(autouse=True)
def _forget_registrations():
    # Every test starts and ends with the built-in controllers alone: other test files
    # in this process check the registry against the built-in list.
    yield
    registry.unregister_all()


def _user(document: dict | None = None, **gains) -> dict:
    """The built-in flight, with the example's controller instead of the seed PD."""
    data = json.loads(json.dumps(document or BUILT_IN))
    data["controller"] = {
        "plugin": str(ROOT / "examples" / "user_controller.py"),
        "type": "user-pd",
        "user-pd": gains,
    }
    return data


def _fly(data: dict):
    spec = run_spec_from_dict(data, source=str(ROOT / "t.toml"), name="t")
    return simulate(spec.preset, spec.scenario, spec.options)


def test_the_example_flies_the_built_in_seed_pd_to_the_bit():
    spec = load_scenario(EXAMPLE)
    assert spec.options.controller == "user-pd"
    # A setpoint controller as the built-in one is: `quadsim run` reports its step metrics.
    assert spec.closed_loop and not spec.tracking
    mine = simulate(spec.preset, spec.scenario, spec.options)
    theirs = _fly(BUILT_IN)
    assert mine.status == theirs.status == "success"
    assert np.array_equal(mine.log, theirs.log)  # every state, input and rotor speed
    # Against a regression to "both fly nothing": the step is flown.
    assert abs(mine.states[-1, layout.Z] - 1.0) < 0.05


def test_batched_user_flights_equal_their_single_flights_and_the_built_in_ones():
    gains = (1.2, 1.8, 2.6)
    users = [run_spec_from_dict(_user(kp_z=k), source=str(ROOT / "t.toml")) for k in gains]
    built = []
    for k in gains:
        data = json.loads(json.dumps(BUILT_IN))
        data["controller"]["gains"] = {"kp_z": k}
        built.append(run_spec_from_dict(data, source="t.toml"))
    mine, theirs = fly_batch(users), fly_batch(built)
    assert list(mine.status) == list(theirs.status) == ["success"] * 3
    for name in mine.metrics:
        assert np.array_equal(mine.metrics[name], theirs.metrics[name], equal_nan=True), name
    # The gain reached each vehicle: the rise times differ.
    assert len(set(mine.metrics["altitude_rise_time"])) == 3
    single = fly_batch(users[1:2])
    assert single.metrics["altitude_rise_time"][0] == mine.metrics["altitude_rise_time"][1]


def test_a_sweep_over_the_user_gain_equals_one_over_the_seed_gain(tmp_path):
    shutil.copy(ROOT / "examples" / "user_controller.py", tmp_path / "user_controller.py")
    base = (
        '[vehicle]\npreset = "report"\n[setpoints]\nz = 1.0\nphi = 0.5\n'
        "[simulation]\nduration = 2.0\n"
    )
    (tmp_path / "mine.toml").write_text(
        base + '[controller]\nplugin = "user_controller.py"\ntype = "user-pd"\n'
    )
    (tmp_path / "seed.toml").write_text(
        base + '[controller]\ntype = "seed-pd"\nthrust_law = "force"\n'
    )
    (tmp_path / "a.toml").write_text(
        'scenario = "mine.toml"\n[grid]\n"controller.user-pd.kp_z" = [1.0, 1.8, 3.0]\n'
    )
    (tmp_path / "b.toml").write_text(
        'scenario = "seed.toml"\n[grid]\n"controller.gains.kp_z" = [1.0, 1.8, 3.0]\n'
    )
    mine = run_sweep(load_sweep(tmp_path / "a.toml"), tmp_path / "out-a", workers=1)
    theirs = run_sweep(load_sweep(tmp_path / "b.toml"), tmp_path / "out-b", workers=1)
    a, b = final_table(mine), final_table(theirs)
    assert list(a["status"]) == list(b["status"]) == ["success"] * 3
    for name in ("altitude_rise_time", "altitude_overshoot", "roll_settling_time"):
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    # The plugin is part of the sweep's identity: unchanged, the sweep resumes; changed, its
    # chunks (flown by the old law) are not mixed with the new law's.
    run_sweep(load_sweep(tmp_path / "a.toml"), tmp_path / "out-a", workers=1, resume=True)
    plugin = tmp_path / "user_controller.py"
    plugin.write_text(plugin.read_text() + "\n# changed\n")
    with pytest.raises(SweepOutputError, match="controller plugin"):
        run_sweep(load_sweep(tmp_path / "a.toml"), tmp_path / "out-a", workers=1, resume=True)


def test_the_user_controller_flies_a_vector_env_as_the_built_in_seed_pd_does():
    from quadsim.envs.environments import QuadsimVectorEnv

    runs = []
    for controller in (BUILT_IN["controller"], _user()["controller"]):
        envs = QuadsimVectorEnv(
            "Hover", 3, vehicle="report", body="euler", control_rate=1000.0,
            action_mode="setpoints", scenario={"controller": controller},
        )  # fmt: skip
        observations = [envs.reset(seed=4)[0]]
        actions = np.array([[-0.25, 0.02, -0.02, 0.05]] * 3, dtype=np.float32)
        for _ in range(300):
            observations.append(envs.step(actions)[0])
        runs.append((np.array(observations), envs.fleet.x.copy()))
    (theirs, x_theirs), (mine, x_mine) = runs
    assert np.array_equal(mine, theirs) and np.array_equal(x_mine, x_theirs)
    # Flown, not held: the altitude moved from the start towards the setpoint (1.5 m).
    assert not np.array_equal(theirs[0], theirs[-1])


def test_its_parameters_reach_every_part_that_reads_a_declaration():
    spec = run_spec_from_dict(_user(kp_z=2.5), source=str(ROOT / "t.toml"))
    record = registry.controller("user-pd")
    config = spec.options.custom
    assert type(config) is record.config and config.kp_z == 2.5
    # The loader's table and the docs' table.
    table = schema.table("controller.user-pd")
    assert table.names == ("kp_z", "kd_z", "kp_angles", "kd_angles")
    assert "| `kd_angles` |" in doc_tables.markdown_table("controller.user-pd")
    # The JSON Schema.
    controller = json_schema.json_schema()["properties"]["controller"]
    assert "user-pd" in controller["properties"]["type"]["enum"]
    assert controller["properties"]["user-pd"]["properties"]["kp_z"]["minimum"] == 0.0
    # The sweep paths.
    assert "controller.user-pd.kd_angles" in schema_paths()
    # The kernel block, where the law reads it.
    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    at = declare.block_of(record.config).at(layout.CTRL_BLOCK)
    assert arrays.ctrl[at.kp_z] == 2.5 and arrays.ctrl[at.kp_angles + 2] == 0.3
    # Each vector takes its three entries: kd_angles starts after kp_angles' last one.
    assert at.kd_angles == at.kp_angles + 3 and arrays.ctrl[at.kd_angles] == 0.2
    assert declare.block_of(record.config).size == 8
    assert arrays.options[layout.OPT_CONTROLLER] == layout.CONTROLLER_LAW


def test_an_out_of_range_value_is_refused_with_its_key():
    with pytest.raises(ScenarioFileError, match=r"controller\.user-pd\.kp_z: must be non-neg"):
        run_spec_from_dict(_user(kp_z=-1.0), source=str(ROOT / "t.toml"))
    with pytest.raises(ScenarioFileError, match=r"controller\.user-pd\.kp_angles: must have 3"):
        run_spec_from_dict(_user(kp_angles=[1.0, 2.0]), source=str(ROOT / "t.toml"))
    with pytest.raises(ScenarioFileError, match=r"unknown key in \[controller\.user-pd\]"):
        run_spec_from_dict(_user(kp=1.0), source=str(ROOT / "t.toml"))
    # Its table with another controller, as a built-in's.
    data = _user()
    data["controller"]["type"] = "seed-pd"
    with pytest.raises(ScenarioFileError, match=r"only used with controller\.type = 'user-pd'"):
        run_spec_from_dict(data, source=str(ROOT / "t.toml"))


def test_a_plugin_that_is_missing_or_raises_is_one_line_naming_the_key(tmp_path):
    data = _user()
    data["controller"]["plugin"] = "nowhere.py"
    with pytest.raises(ScenarioFileError, match=r"controller\.plugin: .*nowhere\.py: no such"):
        run_spec_from_dict(data, source=str(tmp_path / "t.toml"))
    (tmp_path / "bad.py").write_text("x = 1\nraise RuntimeError('no gains here')\n")
    data["controller"]["plugin"] = "bad.py"
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict(data, source=str(tmp_path / "t.toml"))
    assert "(line 2): RuntimeError: no gains here" in str(caught.value)
    assert "\n" not in str(caught.value)


def test_a_law_that_does_not_fit_is_refused_in_one_line():
    with pytest.raises(ValueError, match="must be a numba function"):
        registry.register("plain", lambda c: c)
    for name in ("seed-pd", "Bad Name", "type"):
        with pytest.raises(ValueError, match="controller"):
            registry.register(name, njit(lambda c: ((0.0,) * 4, c.memory)))

    @njit
    def three_inputs(c):
        return (1.0, 2.0, 3.0), c.memory

    registry.register("three", three_inputs)
    spec = run_spec_from_dict(
        {
            "controller": {"type": "three"},
            "setpoints": {"step_time": 0.0},
            "simulation": {"duration": 0.01},
        },
        source="t.toml",
    )
    with pytest.raises(LawError, match=r"controller 'three': its law returns") as caught:
        simulate(spec.preset, spec.scenario, spec.options)
    assert "\n" not in str(caught.value)


def test_a_registered_law_keeps_its_memory_between_samples():
    # An integrator of the altitude error in the law's own memory: U1 = m g + ki * integral.
    @njit
    def integrating(c):
        integral = c.memory[0] + (c.setpoint[0] - c.state[layout.Z]) * c.h
        u1 = c.vehicle[layout.PAR_MASS] * c.vehicle[layout.PAR_G] + 0.5 * integral
        return (u1, 0.0, 0.0, 0.0), (integral,) + c.memory[1:]

    registry.register("integrating", integrating)
    spec = run_spec_from_dict(
        {"controller": {"type": "integrating"}, "setpoints": {"step_time": 0.0, "z": 1.0},
         "simulation": {"duration": 0.2}}, source="t.toml",
    )  # fmt: skip
    result = simulate(spec.preset, spec.scenario, spec.options)
    mass, g = spec.preset.vehicle.mass, spec.preset.vehicle.g
    # By hand: the integral after k samples of error ~1 m is about k h, so U1 - m g grows
    # as 0.5 k h; at 0.1 s (k = 100, h = 1 ms) about 0.05 N.
    u1 = result.inputs[:, 0] - mass * g
    assert u1[0] == pytest.approx(0.5 * 1e-3, rel=1e-9)
    assert u1[100] == pytest.approx(0.5 * 0.101, rel=2e-3)
