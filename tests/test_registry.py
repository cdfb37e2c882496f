"""The controller registry's contract: every record is reachable from everything that
names controllers (options, scenario loader and its hints, sweeps' schema, CLI help,
tuning, the compiled loop's arrays, the docs and the tests), in the spirit of
python-control's test that every function refuses unknown keywords."""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import pytest

from quadsim._jit import layout
from quadsim.analysis.tuning import TUNABLE_CONTROLLERS, tunable_controller
from quadsim.cli import build_parser
from quadsim.control import registry
from quadsim.io.scenario_file import ScenarioFileError, run_spec_from_dict
from quadsim.physics.params import preset
from quadsim.sim import options as model
from quadsim.sim import registries
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sweep.spec import schema_paths

ROOT = Path(__file__).resolve().parents[1]
RECORDS = registry.BUILT_IN
NAMES = [record.name for record in RECORDS]


def minimal_document(record) -> dict:
    """The smallest scenario that flies ``record``: what its properties say it needs."""
    data = {"controller": {"type": record.name}, "simulation": {"duration": 2.0}}
    if record.tracks_trajectory:
        data["trajectory"] = {"type": "hover"}
    elif not record.setpoint_steps:  # neither: open loop, from a table
        data["open_loop"] = {"kind": "inputs", "values": [6.3765, 0.0, 0.0, 0.0]}
    return data


def test_records_are_consistent():
    assert len(set(NAMES)) == len(NAMES)
    assert len({r.code for r in RECORDS}) == len(RECORDS)
    assert set(registry.tracking_names()).isdisjoint(registry.setpoint_names())
    # Only the flying controller's block is packed, from CTRL_BLOCK on: each must fit.
    for record in RECORDS:
        assert (record.config is None) == (record.block_size == 0), record.name
        assert layout.CTRL_BLOCK + record.block_size <= layout.N_CTRL, record.name


@pytest.mark.parametrize("name", [r.name for r in RECORDS if r.config is not None])
def test_each_configuration_scales_to_another_vehicle(name):
    # The loader scales every controller's defaults to a library vehicle's mass and inertia
    # (docs/vehicles.md); ratios of 1 give the configuration back.
    config = registry.controller(name).config()
    assert config.scaled(1.0, (1.0, 1.0, 1.0)) == config
    scaled = config.scaled(2.0, (3.0, 4.0, 5.0))
    if name == "rate-pid":
        # Its gains are accelerations: the same numbers fly any vehicle (docs/control.md).
        assert scaled == config
        return
    assert scaled != config
    # The documented scaling, computed here (docs/vehicles.md): forces times the mass ratio,
    # each axis's torque gains times its own inertia ratio.
    expected = {
        "pid": lambda c: {"altitude.kp": 2.0 * c.altitude.kp, "roll.kp": 3.0 * c.roll.kp,
                          "pitch.kd": 4.0 * c.pitch.kd, "yaw.kp": 5.0 * c.yaw.kp},
        "cascade": lambda c: {"thrust_min": 2.0 * c.thrust_min,
                              "kp_attitude": (3.0 * c.kp_attitude[0], 4.0 * c.kp_attitude[1],
                                              5.0 * c.kp_attitude[2])},
        "geometric": lambda c: {"kx": 2.0 * c.kx, "kr": 3.5 * c.kr, "kw": 3.5 * c.kw},
        "lqr": lambda c: {"r": (c.r[0] / 4.0, c.r[1] / 9.0, c.r[2] / 16.0, c.r[3] / 25.0),
                          "q": c.q},
    }[name](config)  # fmt: skip
    for path, value in expected.items():
        got = scaled
        for part in path.split("."):
            got = getattr(got, part)
        assert got == pytest.approx(value, rel=1e-12), (name, path)


@pytest.mark.parametrize("name", NAMES)
def test_each_record_is_reachable_from_the_options(name):
    record = registry.controller(name)
    assert name in registry.names()
    assert (name in registry.tracking_names()) == record.tracks_trajectory
    assert (name in registry.setpoint_names()) == record.setpoint_steps
    if record.table is not None:
        default = model.ModelOptions().configuration(record)
        assert type(default) is record.config
        assert default == record.config()
        block = record.packed(default, tuple(preset("script").vehicle.to_array()))
        assert len(block) == record.block_size


@pytest.mark.parametrize("name", NAMES)
def test_each_record_is_reachable_from_the_scenario_file(name):
    record = registry.controller(name)
    spec = run_spec_from_dict(minimal_document(record), source="t.toml", name="t")
    assert spec.options.controller == name
    assert spec.closed_loop == record.setpoint_steps
    assert spec.tracking == record.tracks_trajectory
    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    assert arrays.options[layout.OPT_CONTROLLER] == record.code
    assert arrays.options[layout.OPT_TRACKING] == record.tracks_trajectory
    if record.table is not None:
        start, size = layout.CTRL_BLOCK, record.block_size
        assert arrays.ctrl[start : start + size].any(), "its constants are packed"
        # Its table loads with it and is refused with any other controller.
        data = minimal_document(record)
        data["controller"][record.table] = {}
        assert run_spec_from_dict(data, source="t.toml", name="t").options.controller == name
        other = next(r for r in RECORDS if r.name != name and r.setpoint_steps)
        data = minimal_document(other)
        data["controller"][record.table] = {}
        with pytest.raises(ScenarioFileError, match=f"only used with controller.type = '{name}'"):
            run_spec_from_dict(data, source="t.toml", name="t")
        # The sweeps' parameter paths reach its keys.
        assert any(p.startswith(f"controller.{record.table}.") for p in schema_paths())


@pytest.mark.parametrize("name", NAMES)
def test_a_misspelt_name_is_refused_with_a_hint(name):
    data = minimal_document(registry.controller(name))
    data["controller"]["type"] = name + "s"
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict(data, source="t.toml", name="t")
    message = str(caught.value)
    assert message.startswith("t.toml: controller.type: must be one of ")
    assert f"did you mean {name!r}?" in message
    for other in NAMES:  # the choices listed are the registry's
        assert repr(other) in message


def _run_help() -> str:
    """``quadsim run --help`` as the parser prints it."""
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return commands.choices["run"].format_help()


def test_each_record_is_in_the_cli_help():
    text = " ".join(_run_help().split())
    for record in RECORDS:
        assert f"{record.name} {' '.join(record.summary.split())}" in text, record.name


def test_tuning_lists_the_tunable_records():
    assert [c.name for c in TUNABLE_CONTROLLERS] == [r.name for r in RECORDS if r.tunable]
    for record in RECORDS:
        if record.tunable:
            assert tunable_controller(record.name).name == record.name
        else:
            with pytest.raises(ValueError, match=record.name):
                tunable_controller(record.name)


def test_each_record_is_documented():
    control = (ROOT / "docs" / "control.md").read_text()
    scenarios = (ROOT / "docs" / "scenarios.md").read_text()
    type_row = next(line for line in scenarios.splitlines() if line.startswith("| `type` |"))
    for record in RECORDS:
        assert re.search(rf'^\| `"{re.escape(record.name)}"` \|', control, re.M), record.name
        assert f'`"{record.name}"`' in type_row, record.name
        if record.table is not None:  # its table's paragraph: "`[controller.pid...]` (`pid` only)"
            assert re.search(
                rf"^`\[controller\.{record.table}[].].*\(`{re.escape(record.name)}` only\)",
                scenarios,
                re.M,
            ), record.name


def test_each_record_is_flown_by_a_test_and_an_example():
    others = [p for p in (ROOT / "tests").glob("test_*.py") if p.name != Path(__file__).name]
    texts = [p.read_text() for p in others]
    examples = [p.read_text() for p in (ROOT / "scenarios").glob("*.toml")]
    for record in RECORDS:
        quoted = (f'"{record.name}"', f"'{record.name}'")
        assert any(q in t for t in texts for q in quoted), f"no test names {record.name!r}"
        assert any(f'type = "{record.name}"' in t for t in examples), record.name


# --- Integrators, actuator models, wind models ------------------------------------------
def _row(name: str) -> str:
    """The row of key ``name`` in docs/scenarios.md's tables (the first)."""
    text = (ROOT / "docs" / "scenarios.md").read_text()
    return next(line for line in text.splitlines() if line.startswith(f"| `{name}` |"))


@pytest.mark.parametrize("record", registries.INTEGRATORS, ids=lambda r: r.name)
def test_each_integrator_is_reachable(record):
    assert record.name in model.INTEGRATORS
    assert f'`"{record.name}"`' in _row("integrator")
    data = {"simulation": {"integrator": record.name, "duration": 2.0}}
    spec = run_spec_from_dict(data, source="t.toml", name="t")
    assert spec.options.integrator == record.name
    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    assert arrays.options[layout.OPT_INTEGRATOR] == record.code  # the compiled loop's switch
    # The deterministic-only one refuses noise; the others take it.
    data["sensors"] = {"noise": {"z": 0.01}}
    if record.deterministic_only:
        with pytest.raises(ScenarioFileError, match="deterministic"):
            run_spec_from_dict(data, source="t.toml", name="t")
    else:
        assert run_spec_from_dict(data, source="t.toml", name="t").options.sensors.enabled


@pytest.mark.parametrize("record", registries.ACTUATORS, ids=lambda r: r.name)
def test_each_actuator_model_is_reachable(record):
    assert record.name in model.ACTUATORS
    assert f'`"{record.name}"`' in _row("model")
    spec = run_spec_from_dict({"actuator": {"model": record.name}}, source="t.toml", name="t")
    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    assert arrays.options[layout.OPT_ACTUATOR] == record.code
    # Rotor speeds need the loop beyond the seed's model; the ideal actuator does not.
    assert len(arrays.general) == int(record.rotor_speeds)


@pytest.mark.parametrize("record", registries.DISTURBANCES, ids=lambda r: r.name)
def test_each_wind_model_is_reachable(record):
    from quadsim.io import schema
    from quadsim.physics.wind import Wind

    assert record.name in schema.WIND.names
    assert any(p.startswith(f"wind.{record.name}") for p in schema_paths())
    assert record.field in {f.name for f in dataclasses.fields(Wind)}
    scenarios = (ROOT / "docs" / "scenarios.md").read_text()
    if record.repeated:
        assert f"`[[wind.{record.name}]]`" in scenarios
    elif record.stateful:
        assert f"`[wind.{record.name}]`" in scenarios
    else:
        assert _row(record.name)
    assert record.name in _run_help()
