"""The declarative scenario schema (quadsim.io.schema) and what is generated from it.

The JSON Schema is checked by a small validator written here for the subset of draft
2020-12 that ``quadsim schema`` emits (``jsonschema`` is not a dependency); a test
first proves that the subset covers every keyword the schema uses, so a keyword added
later cannot be silently ignored. The defaults are compared with the values published
for the seed (the author's script and the report), not with the loader.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import given

from quadsim.cli import main
from quadsim.control import registry
from quadsim.io import doc_tables, json_schema, schema, sweep_paths
from quadsim.io.scenario_file import ScenarioFileError, load_scenario, run_spec_from_dict
from quadsim.sweep import data as sweep_data
from quadsim.sweep.spec import schema_paths
from test_property import SETTINGS, scenarios  # documents of the schema's keys, right and wrong

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "scenarios.md"
SWEEP_DOC = ROOT / "docs" / "sweeps.md"
#: The JSON Schema kept in the repository, which .taplo.toml points editors to.
COMMITTED = ROOT / "docs" / "scenario.schema.json"
EXAMPLES = sorted((ROOT / "scenarios").glob("*.toml"))
JSON_SCHEMA = json_schema.json_schema()


# --- A validator of the JSON Schema subset quadsim emits -----------------------------------
#: Keywords the validator checks, and the annotations it may ignore.
CHECKED = {
    "type", "properties", "additionalProperties", "required", "enum", "items", "minItems",
    "maxItems", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum",
}  # fmt: skip
ANNOTATIONS = {"$schema", "title", "description", "default", "x-unit"}


def _is_type(value, kind: str) -> bool:
    if kind == "object":
        return isinstance(value, dict)
    if kind == "array":
        return isinstance(value, list)
    if kind == "string":
        return isinstance(value, str)
    if kind == "boolean":
        return isinstance(value, bool)
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "number":
        return isinstance(value, int | float) and not isinstance(value, bool)
    raise AssertionError(f"type {kind!r} not in the subset")


def violations(value, node: dict, where: str = "") -> list[str]:
    """Where ``value`` breaks the schema ``node``: one "path: reason" per violation."""
    found = []
    if "type" in node and not _is_type(value, node["type"]):
        return [f"{where}: not of type {node['type']}"]
    if "enum" in node and value not in node["enum"]:
        found.append(f"{where}: {value!r} not one of {node['enum']}")
    for keyword, holds in (
        ("minimum", lambda v, b: v >= b),
        ("maximum", lambda v, b: v <= b),
        ("exclusiveMinimum", lambda v, b: v > b),
        ("exclusiveMaximum", lambda v, b: v < b),
    ):
        if keyword in node and not holds(value, node[keyword]):
            found.append(f"{where}: {value!r} breaks {keyword} {node[keyword]}")
    if isinstance(value, list):
        if len(value) < node.get("minItems", 0) or len(value) > node.get("maxItems", math.inf):
            found.append(f"{where}: {len(value)} items")
        if "items" in node:
            for i, item in enumerate(value):
                found += violations(item, node["items"], f"{where}[{i}]")
    if isinstance(value, dict):
        properties = node.get("properties", {})
        for name in node.get("required", ()):
            if name not in value:
                found.append(f"{where}.{name}: required")
        for name, item in value.items():
            if name in properties:
                found += violations(item, properties[name], f"{where}.{name}")
            elif node.get("additionalProperties", True) is False:
                found.append(f"{where}.{name}: unknown key")
    return found


def _keywords(node) -> set[str]:
    if not isinstance(node, dict):
        return set()
    words = set(node)
    for name, child in node.items():
        if name == "properties":
            for item in child.values():
                words |= _keywords(item)
        elif name == "items":
            words |= _keywords(child)
    return words


def test_the_validator_covers_every_keyword_emitted():
    words = _keywords(json_schema.json_schema())
    assert words <= CHECKED | ANNOTATIONS, words - CHECKED - ANNOTATIONS
    assert {"additionalProperties", "enum", "exclusiveMinimum", "exclusiveMaximum"} <= words


def test_the_validator_refuses_what_it_should():
    node = {
        "type": "object",
        "properties": {"a": {"type": "number", "exclusiveMinimum": 0}},
        "required": ["a"],
        "additionalProperties": False,
    }
    assert violations({"a": 1}, node) == []
    assert violations({"a": 0}, node) == [".a: 0 breaks exclusiveMinimum 0"]
    assert violations({"a": True}, node) == [".a: not of type number"]
    assert violations({}, node) == [".a: required"]
    assert violations({"a": 1, "b": 2}, node) == [".b: unknown key"]


def test_the_json_schema_is_draft_2020_12():
    document = json_schema.json_schema()
    assert document["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert document["type"] == "object" and document["additionalProperties"] is False
    mass = document["properties"]["vehicle"]["properties"]["mass"]
    # The physical range of a mass, typed here: a milligram to ten tonnes.
    assert mass["type"] == "number" and (mass["minimum"], mass["maximum"]) == (1e-6, 1e4)
    assert mass["x-unit"] == "kg" and "[kg]" in mass["description"]
    assert "0.65" in mass["description"]  # the preset's value, as the default in words
    gimbal = document["properties"]["simulation"]["properties"]["gimbal_limit_deg"]
    assert (gimbal["default"], gimbal["exclusiveMaximum"]) == (89.0, 90.0)
    integrator = document["properties"]["simulation"]["properties"]["integrator"]
    assert integrator["enum"] == ["euler", "semi-implicit", "rk4", "reference"]
    gust = document["properties"]["wind"]["properties"]["gust"]
    assert gust["type"] == "array"
    assert gust["items"]["required"] == ["start", "duration", "amplitude"]
    seed = document["properties"]["sensors"]["properties"]["seed"]
    assert (seed["type"], seed["minimum"], seed["exclusiveMaximum"]) == ("integer", 0, 2**63)


def _leaves(node: dict, where: str = ""):
    for name, child in node.get("properties", {}).items():
        path = f"{where}.{name}" if where else name
        if child.get("type") == "object":
            yield from _leaves(child, path)
        elif child.get("type") == "array" and child["items"].get("type") == "object":
            yield from _leaves(child["items"], f"{path}[]")
        else:
            yield path, child


def test_every_key_of_the_json_schema_is_described():
    leaves = dict(_leaves(json_schema.json_schema()))
    assert len(leaves) == len(sweep_paths.key_paths()) > 140
    for path, node in leaves.items():
        assert node["description"], path
        assert "type" in node, path


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_is_valid_against_the_json_schema(path):
    assert violations(tomllib.loads(path.read_text()), json_schema.json_schema()) == []


@SETTINGS
@given(data=scenarios)
def test_what_the_loader_accepts_the_json_schema_accepts(data):
    # The JSON Schema is never stricter than the loader (so an editor never flags a file
    # that flies), and so every refusal of the schema is also the loader's.
    try:
        run_spec_from_dict(data)
    except ScenarioFileError:
        return  # refused: the loader also has the rules that join keys
    assert violations(data, JSON_SCHEMA) == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[vehicle]\nmas = 1.0\n", ".vehicle.mas: unknown key"),
        ("controler = {}\n", ".controler: unknown key"),
        ("[[wind.gust]]\nstart = 1\nduration = 0.5\namplitude = [1, 0, 0]\nextra = 1\n",
         ".wind.gust[0].extra: unknown key"),
        ("[simulation]\ndt = -0.001\n", ".simulation.dt: -0.001 breaks exclusiveMinimum 0.0"),
        ("[simulation]\nintegrator = 'rk5'\n", ".simulation.integrator: 'rk5' not one of"),
        ("[initial]\nposition = [0, 0]\n", ".initial.position: 2 items"),
        ("[vehicle]\nmass = true\n", ".vehicle.mass: not of type number"),
        ("[wind.turbulence]\nsigma = [1, 1, 1]\nairspeed = 10\n",
         ".wind.turbulence.length_scale: required"),
    ],
)  # fmt: skip
def test_the_json_schema_refuses_a_bad_file(text, expected):
    problems = violations(tomllib.loads(text), json_schema.json_schema())
    assert len(problems) == 1 and problems[0].startswith(expected), problems
    with pytest.raises(ScenarioFileError):  # and the loader agrees
        run_spec_from_dict(tomllib.loads(text))


def test_the_committed_json_schema_is_current():
    committed = json.loads(COMMITTED.read_text())
    assert committed.pop("$comment").startswith("written by quadsim schema")  # make schema's mark
    assert committed == json.loads(json.dumps(json_schema.json_schema())), "run: make schema"
    taplo = tomllib.loads((ROOT / ".taplo.toml").read_text())
    (rule,) = taplo["rule"]
    assert rule["include"] == ["scenarios/*.toml"]
    assert rule["schema"]["path"] == "docs/scenario.schema.json"


# --- The doc's key tables -------------------------------------------------------------------
def test_the_doc_shows_the_generated_tables():
    text = DOC.read_text()
    assert doc_tables.render_doc(text) == text, "run: make schema"
    for path in doc_tables.doc_tables():
        assert doc_tables.markdown_table(path) in text


def test_the_doc_shows_every_key_with_its_default_and_unit():
    # Independent of the generator's layout: each key's row names its unit and default.
    text = DOC.read_text()
    for path in doc_tables.doc_tables():
        node = schema.table(path[:-2] + ".altitude" if path.endswith(".*") else path)
        for key in node.leaves():
            rows = [line for line in text.splitlines() if line.startswith(f"| `{key.name}` |")]
            cells = [[c.strip() for c in row.split(" | ")] for row in rows]
            assert any(c[2] == key.unit for c in cells), (path, key.name)
            if isinstance(key.default, float) and path != "controller.pid.*":
                assert any(repr(key.default) in c[3] for c in cells), (path, key.name)


def test_a_doc_whose_table_differs_is_found():
    text = DOC.read_text()
    stale = text.replace("| `dt` | float > 0 | s | 0.001 |", "| `dt` | float > 0 | s | 0.002 |")
    assert stale != text
    assert doc_tables.render_doc(stale) == text
    missing = text.replace("<!-- schema: output -->", "<!-- not a mark -->")
    with pytest.raises(ValueError, match="generated tables"):
        doc_tables.render_doc(missing)


def test_the_sweep_doc_shows_the_tables_of_the_sweep_specs_declaration():
    # docs/sweeps.md's key tables, from quadsim.sweep.data's declaration (make schema).
    text = SWEEP_DOC.read_text()
    assert doc_tables.render_doc(text, sweep_data.DOC_TABLES) == text, "run: make schema"
    for path, node in sweep_data.DOC_TABLES.items():
        assert doc_tables.markdown_table(path, node) in text
    stale = text.replace("| `chunk_size` | integer in [1, 2^20] |", "| `chunk_size` | integer |")
    assert stale != text
    assert doc_tables.render_doc(stale, sweep_data.DOC_TABLES) == text


# --- Defaults and ranges against the published values ---------------------------------------
@pytest.mark.parametrize(
    ("path", "value"),
    [
        # The author's script: dt 1 ms, 10 s, steps at sample 1000 of its one-based loop,
        # the motors' 1000 rad/s, J_R = 6.5e-5 kg m^2.
        ("simulation.dt", 0.001),
        ("simulation.duration", 10.0),
        ("setpoints.step_time", 0.999),
        ("actuator.max_speed", 1000.0),
        ("actuator.rotor_inertia", 6.5e-5),
        ("simulation.gimbal_limit_deg", 89.0),
        ("simulation.integrator", "euler"),
        ("controller.type", "seed-pd"),
        ("vehicle.preset", "script"),
        ("vehicle.frame", "+"),
        ("output.record_every", 1),
    ],
)
def test_a_default(path, value):
    table, _, name = path.rpartition(".")
    assert schema.table(table)[name].default == value


def test_the_pid_defaults_are_the_documented_poles():
    # Altitude: the three poles of m s^3 + kd s^2 + kp s + ki at -1.2 rad/s for 0.65 kg,
    # kp = 3 a^2 m, ki = a^3 m, kd = 3 a m, rounded to one decimal.
    a, m = 1.2, 0.65
    altitude = schema.table("controller.pid.altitude")
    assert altitude["kp"].default == pytest.approx(3 * a**2 * m, abs=0.05)
    assert altitude["ki"].default == pytest.approx(a**3 * m, abs=0.05)
    assert altitude["kd"].default == pytest.approx(3 * a * m, abs=0.05)
    # The angle loops: Table 2's PD gains, no integral.
    for channel, kp in (("roll", 0.4), ("pitch", 0.6), ("yaw", 0.3)):
        table = schema.table(f"controller.pid.{channel}")
        assert (table["kp"].default, table["ki"].default, table["kd"].default) == (kp, 0.0, 0.2)


def test_the_loader_reads_the_schemas_ranges(tmp_path):
    # A range only the schema declares for the loader (the library refuses it too, but
    # named "cascade.max_tilt_deg" and blamed on the whole table).
    text = '[controller]\ntype = "cascade"\n[controller.cascade]\nmax_tilt_deg = 95\n'
    (tmp_path / "tilt.toml").write_text(text + '[trajectory]\ntype = "hover"\n')
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(tmp_path / "tilt.toml")
    assert caught.value.key == "controller.cascade.max_tilt_deg"
    assert caught.value.reason == "must be below 90, got 95"


@pytest.mark.parametrize(
    ("text", "key", "hint"),
    [
        ("mass = 0.7\n", "mass", "; 'mass' is a key of [vehicle]"),
        ("[controller]\nkp_z = 1.0\n", "controller.kp_z",
         "; 'kp_z' is a key of [controller.gains], [controller.cascade], ..."),
        ("[simulation]\nyaw = 0.1\n", "simulation.yaw", "; 'yaw' is a key of [trajectory]"),
        ("[wind]\namplitude = [1, 0, 0]\n", "wind.amplitude",
         "; 'amplitude' is a key of [[wind.gust]]"),
        ("[vehicle]\nkp = 1.0\n", "vehicle.kp",
         "; 'kp' is a key of [controller.pid.altitude], [controller.pid.roll], ..."),
        # A close match in the table itself comes first; no key anywhere: this table's keys.
        ("[vehicle]\nmas = 1.0\n", "vehicle.mas", "; did you mean 'mass'?"),
        ("[output]\nzzz = 1\n", "output.zzz", "; keys here: figures, record_every"),
    ],
)  # fmt: skip
def test_an_unknown_key_names_the_table_that_has_it(text, key, hint):
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict(tomllib.loads(text))
    assert caught.value.key == key
    assert caught.value.reason.endswith(hint), caught.value.reason


# --- The controller section -----------------------------------------------------------------
def test_every_controller_type_has_its_entry():
    assert tuple(schema.CONTROLLER_KEYS) == registry.names()
    assert schema.table("controller")["type"].choices == registry.names()


@pytest.mark.parametrize(
    ("owner", "name"),
    [(owner, e.name) for owner, entries in schema.CONTROLLER_KEYS.items() for e in entries],
)
def test_a_controllers_key_is_refused_with_another_type(owner, name):
    for other in registry.names():
        if other == owner:
            continue
        value = {} if isinstance(schema.table("controller")[name], schema.Table) else "force"
        with pytest.raises(ScenarioFileError) as caught:
            run_spec_from_dict({"controller": {"type": other, name: value}})
        assert caught.value.key == f"controller.{name}"
        assert caught.value.reason == f"only used with controller.type = {owner!r}"


# --- The sweep's paths ----------------------------------------------------------------------
def test_the_sweep_paths_are_the_schemas_flight_keys():
    paths = schema_paths()
    unswept = {"name", "description", "controller.plugin", "vehicle.file", "output.figures",
               "output.record_every"}  # fmt: skip
    assert set(paths) == set(sweep_paths.key_paths()) - unswept
    assert "wind.gust[0].amplitude" in paths and "sensors.noise.theta" in paths
    assert "controller.pid.yaw.tracking_time" in paths
    # 10 vehicle, 4 controller, 8 gains, 4 x 8 PID, 12 cascade, 5 geometric, 5 setpoints,
    # 3 open loop, 13 trajectory, 5 simulation, 5 initial, 6 actuator, 3 aerodynamics,
    # 1 + 2 + 3 + 4 wind, 1 + 12 + 12 sensors, 2 LQR weights, 7 rate PID, 3 ground; the
    # onboard sensors (a vector is one path): IMU 3 + accelerometer 10 + gyroscope 10,
    # barometer 4, magnetometer 5, GPS 6, motion capture 5, rangefinder 4; the estimator 9.
    onboard = 3 + 10 + 10 + 4 + 5 + 6 + 5 + 4 + 9
    assert len(paths) == (
        10 + 4 + 8 + 32 + 12 + 5 + 5 + 3 + 13 + 5 + 5 + 6 + 3 + 10 + 25 + 2 + 7 + 3 + onboard
    )


# --- quadsim schema -------------------------------------------------------------------------
def test_the_command_writes_the_json_schema(tmp_path, capsys):
    out = tmp_path / "sub" / "scenario.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written.pop("$comment").startswith("written by quadsim schema")  # --out's mark
    assert written == json.loads(json.dumps(json_schema.json_schema()))
    assert str(out) in capsys.readouterr().out
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "quadsim scenario file"


def test_the_command_prints_the_doc_tables(capsys):
    assert main(["schema", "--markdown"]) == 0
    printed = capsys.readouterr().out
    assert printed == doc_tables.markdown() + "\n"
    assert "<!-- schema: controller.pid.* -->" in printed


def test_the_command_refuses_a_folder_as_out(tmp_path, capsys):
    assert main(["schema", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("quadsim: error: --out")
