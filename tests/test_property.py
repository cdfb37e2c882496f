"""Property-based tests of the file loaders and the CLI (hypothesis).

Documents are generated from the schema's own keys (the scenario loader's
``*_KEYS`` tuples through :func:`quadsim.sweep.spec.scenario_schema`, the
sweep spec's ``SPEC_KEYS``), with values of the right and the wrong types and
extreme floats (nan, inf, 1e308, -0.0, subnormals, integers beyond 64 bits,
strings, arrays, tables), written as TOML files and read back. The property:
every document is accepted or refused with the loader's own error
(ScenarioFileError, SweepSpecError); and ``quadsim linearize`` (which loads a
scenario and flies nothing) exits 0, 1 or 2 without a traceback, a refusal
being one line.

Nothing here flies: loading checks a flight and builds its arrays, and the
durations generated are tiny or refused, so no load allocates per-sample
arrays of any size. The example budget is fixed and derandomised, so the
examples are the same on every run.
"""

from __future__ import annotations

import contextlib
import io
import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from quadsim.cli import main
from quadsim.control import registry
from quadsim.io import checks, schema
from quadsim.io.scenario_file import RunSpec, ScenarioFileError, load_scenario
from quadsim.io.sweep_paths import TablesNode
from quadsim.physics.mixer import FRAMES
from quadsim.sim import options as model
from quadsim.sim.batch import METRIC_COLUMNS
from quadsim.sweep import spec as sweep_spec
from quadsim.sweep.spec import SweepSpec, SweepSpecError, load_sweep

SETTINGS = settings(
    max_examples=250,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# --- Values ---------------------------------------------------------------------------------
EXTREME_FLOATS = (
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308, -0.0, 0.0,
    5e-324, 2.2250738585072014e-308, 1e-300, -1e-300,
)  # fmt: skip
HUGE_INTEGERS = (2**63, 2**63 - 1, -(2**63) - 1, 2**64, 10**30, -(10**30), 10**400)
#: Every string a choice key of the schema takes, so that right values are generated too.
CHOICES = (
    *registry.names(), *model.INTEGRATORS, *model.ATTITUDES, *model.ACTUATORS,
    *model.OPEN_LOOP_KINDS, *(name for name, _ in model.ANTI_WINDUP), *FRAMES,
    *schema.VEHICLE["preset"].choices, *schema.THRUST_LAW.choices, *schema.TRAJECTORY_TYPES,
)  # fmt: skip

plausible_numbers = st.one_of(
    st.floats(0.001, 5.0), st.integers(0, 5), st.sampled_from((0.5, 1.0, 2.0, 0.01))
)
extreme_numbers = st.one_of(
    st.sampled_from(EXTREME_FLOATS),
    st.sampled_from(HUGE_INTEGERS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
)
numbers = st.one_of(plausible_numbers, plausible_numbers, extreme_numbers)
# No lone surrogates: a file cannot hold them (UTF-8), so TOML refuses their escapes.
strings = st.one_of(
    st.sampled_from(CHOICES), st.text(st.characters(blacklist_categories=("Cs",)), max_size=6)
)
scalars = st.one_of(numbers, numbers, numbers, strings, st.booleans())
vectors = st.one_of(
    st.lists(numbers, min_size=3, max_size=3),
    st.lists(numbers, min_size=4, max_size=4),
    st.lists(numbers, min_size=5, max_size=5),
    st.lists(st.lists(numbers, min_size=3, max_size=5), min_size=1, max_size=3),
)
wrong_shapes = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(("a", "kp", "x")), inner)
    ),
    max_leaves=6,
)
leaf_values = st.one_of(scalars, scalars, scalars, vectors, wrong_shapes)

#: Durations and steps: small (the flight has few samples) or extreme (refused, or few
#: samples too), never in between, so that no load builds a long trajectory table.
durations = st.one_of(st.sampled_from((0.01, 0.02, 0.05)), st.sampled_from(EXTREME_FLOATS))
steps = st.one_of(st.sampled_from((0.001, 0.002, 0.005)), st.sampled_from(EXTREME_FLOATS))
SPECIAL = {"simulation.duration": durations, "simulation.dt": steps}


#: Right values by the key's name, so that many documents are accepted (and so fly far
#: enough into the checks to meet the combinations).
_VECTOR3 = ("position", "velocity", "euler", "body_rates", "center", "linear_drag",
            "quadratic_drag", "rotational_damping", "constant", "amplitude", "sigma")  # fmt: skip
_CHOICE_KEYS = ("type", "preset", "frame", "thrust_law", "integrator", "attitude", "model",
                "kind", "anti_windup")  # fmt: skip
small = st.floats(0.0, 3.0)
_RIGHT = {
    **dict.fromkeys(_VECTOR3, st.lists(small, min_size=3, max_size=3)),
    **dict.fromkeys(("quaternion", "values"), st.lists(small, min_size=4, max_size=4)),
    "times": st.integers(2, 4).map(lambda n: [0.01 * i for i in range(n)]),
    "points": st.lists(st.lists(small, min_size=3, max_size=3), min_size=2, max_size=4),
    "table": st.lists(st.lists(small, min_size=5, max_size=5), min_size=1, max_size=3),
    **dict.fromkeys(_CHOICE_KEYS, st.sampled_from(CHOICES)),
    **dict.fromkeys(("gyroscopic", "figures"), st.booleans()),
    "seed": st.integers(0, 100),
    "name": st.sampled_from(("a", "flight-1")),
    "description": strings,
}


#: True once in 40 draws (hypothesis favours the ends of an integer range, not a list's).
RARELY = st.sampled_from((False,) * 39 + (True,))


def leaf(path: str, careful: bool):
    """Values of the key ``path``; ``careful``: of the right type, numbers possibly extreme."""
    if path in SPECIAL:
        return SPECIAL[path]
    right = _RIGHT.get(path.rsplit(".", 1)[-1])
    if careful:
        return right if right is not None else st.one_of(*(plausible_numbers,) * 3, extreme_numbers)
    right = plausible_numbers if right is None else right
    return st.one_of(right, right, right, right, leaf_values)


def table_of(schema: dict, prefix: str = "", most: int = 3, careful: bool = False):
    """Documents of a few of ``schema``'s keys.

    Careless, any key may hold a wrong type, a table may be something else and an
    unknown key may appear; careful (so that more documents reach the later checks),
    only numbers go wrong: extreme values in the right places.
    """
    children = {}
    for name, child in schema.items():
        path = f"{prefix}{name}"
        if isinstance(child, TablesNode):
            children[name] = st.lists(table_of(child, f"{path}[0].", careful=careful), max_size=2)
        elif isinstance(child, dict):
            right = table_of(child, f"{path}.", careful=careful)
            children[name] = right if careful else st.one_of(right, right, right, wrong_shapes)
        else:
            children[name] = leaf(path, careful)
    names = st.lists(st.sampled_from(sorted(children)), max_size=most, unique=True)

    @st.composite
    def build(draw):
        chosen = {name: draw(children[name]) for name in draw(names)}
        if not careful and draw(RARELY):
            chosen[draw(st.sampled_from(("extra", "mas", "Vehicle")))] = draw(scalars)
        return chosen

    return build()


SCENARIO_SCHEMA = {
    **sweep_spec.scenario_schema(),
    "name": None,
    "description": None,
    "output": dict.fromkeys(schema.OUTPUT.names),
}
scenarios = st.one_of(
    table_of(SCENARIO_SCHEMA, most=4), table_of(SCENARIO_SCHEMA, most=4, careful=True)
)

# --- Sweep specs ----------------------------------------------------------------------------
BASE = "[setpoints]\nstep_time = 0.01\nz = 1.0\n\n[simulation]\nduration = 0.05\n"
#: Paths the base scenario can sweep, so that many specs are accepted.
GOOD_PATHS = (
    "vehicle.mass", "vehicle.Ix", "controller.gains.kp_z", "setpoints.z", "setpoints.step_time",
    "simulation.duration", "simulation.dt", "simulation.integrator", "initial.position[2]",
    "sensors.seed", "aerodynamics.linear_drag[0]", "controller.type",
)  # fmt: skip
paths = st.one_of(
    st.sampled_from(GOOD_PATHS),
    st.sampled_from(GOOD_PATHS),
    st.sampled_from(sweep_spec.schema_paths()),
    st.sampled_from(("initial.position[2]", "aerodynamics.linear_drag[0]", "wind.gust[0].start",
                     "vehicle.mass[0]", "vehicle", "name", "not.a.path", "vehicle..mass", "")),
)  # fmt: skip
wrong_counts = st.one_of(
    st.sampled_from((0, -1, 10**6 + 1, 10**12, 2**63, 10**400, 1.5, 1e12)), st.booleans(), strings
)
counts = st.one_of(*(st.integers(1, 4),) * 4, wrong_counts)


right_plots = st.fixed_dictionaries(
    {}, optional={"figures": st.booleans(), "heatmap": st.sampled_from(METRIC_COLUMNS)}
)
plots = st.one_of(right_plots, right_plots, right_plots, wrong_shapes)
names = st.one_of(st.just("sweep-1"), st.just("s"), strings)


@st.composite
def grid_entry(draw, path: str, careful: bool):
    values = SPECIAL.get(path, numbers)
    if draw(st.booleans()):
        return draw(
            st.lists(
                values if careful else st.one_of(values, values, scalars),
                min_size=int(careful),
                max_size=3,
            )
        )
    entry = {"start": draw(values), "stop": draw(values)}
    entry["num"] = draw(st.integers(1, 4) if careful else counts)
    if not careful and draw(RARELY):
        del entry[draw(st.sampled_from(sorted(entry)))]
    return entry


def sorted_if_numbers(pair: list) -> list:
    """``[low, high]`` in order when both are plain numbers (not NaN), else as drawn."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) and v == v for v in pair):
        return sorted(pair)
    return pair


@st.composite
def random_entry(draw, path: str, careful: bool):
    values = SPECIAL.get(path, numbers)
    distributions = sweep_spec.DISTRIBUTIONS + (() if careful else ("unifrom",))
    distribution = draw(st.sampled_from(distributions))
    pair = st.lists(values, min_size=2, max_size=2).map(sorted_if_numbers)
    bounds = draw(pair if careful else st.one_of(pair, pair, pair, wrong_shapes))
    entry = {distribution: bounds}
    if draw(st.booleans()):
        entry["relative"] = draw(st.booleans() if careful else st.one_of(st.booleans(), scalars))
    return entry


@st.composite
def specs(draw):
    """Sweep specs over BASE; careful ones (half) go wrong only in their numbers."""
    careful = draw(st.booleans())
    spec = {}
    if careful or draw(st.sampled_from((True,) * 9 + (False,))):
        spec["scenario"] = "base.toml"
    else:
        spec["scenario"] = draw(st.one_of(scalars, st.just("absent.toml")))
    path_values = st.sampled_from(GOOD_PATHS) if careful else paths
    sweeps = draw(st.sampled_from(("grid", "random", "both", "grid", "random", "both", "neither")))
    if sweeps in ("grid", "both"):
        grid = {}
        for path in draw(st.lists(path_values, min_size=1, max_size=2, unique=True)):
            grid[path] = draw(grid_entry(path, careful))
        spec["grid"] = grid
    if sweeps in ("random", "both"):
        random = {"samples": draw(st.integers(1, 4) if careful else counts)}
        if draw(st.booleans()):
            random["seed"] = draw(st.one_of(counts, extreme_numbers))
        for path in draw(st.lists(path_values, min_size=1, max_size=2, unique=True)):
            random[path] = draw(random_entry(path, careful))
        spec["random"] = random
    optional = (("chunk_size", counts), ("name", names), ("plots", plots))
    if careful:
        optional = (("chunk_size", st.integers(1, 4)), ("plots", right_plots))
    for name, values in optional:
        if draw(st.integers(0, 4)) == 0:
            spec[name] = draw(values)
    return spec


# --- Writing TOML -----------------------------------------------------------------------------
def toml_value(value) -> str:
    """``value`` as a TOML value: inline tables and arrays, JSON-escaped strings."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{toml_string(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_string(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped, the rest as is."""
    escaped = (
        f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else "\\" + c if c in '"\\' else c
        for c in text
    )
    return '"' + "".join(escaped) + '"'


def toml_document(data: dict) -> str:
    return "".join(f"{toml_string(k)} = {toml_value(v)}\n" for k, v in data.items())


def write(folder, name: str, data: dict):
    path = folder / name
    text = toml_document(data)
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """One folder for the whole module (hypothesis reruns a test body many times)."""
    path = tmp_path_factory.mktemp("property")
    (path / "base.toml").write_text(BASE)
    return path


# --- The properties -------------------------------------------------------------------------
def test_the_toml_writer_round_trips():
    text = 'x\u00e9\n"\\\x7f\U0001f600'  # escapes, a control character, beyond the BMP
    data = {"a": [1, -0.0, 1e308, text], "b": {"c": {"d": True}}, "e": 10**30}
    assert tomllib.loads(toml_document(data)) == data
    assert math.isnan(tomllib.loads(toml_document({"n": math.nan}))["n"])


#: Fewest documents of the 250 (120 for linearize) each property must see accepted: a loader that
#: refused everything (or a generator that made nothing valid) would pass the properties alone.
#: Measured with derandomize on: 85 scenarios, 21 specs, 30 linearised (2026-12-23); the floors
#: are half of that, so a change of the generators can move them a little.
ACCEPTED_FLOOR = {"scenario": 42, "spec": 10, "linearize": 15}


def _count_accepted(folder, name: str, documents, load, refusal) -> list:
    """What ``load`` accepts of the documents hypothesis draws; each refusal must be a
    ``refusal`` of one line naming the file."""
    accepted = []

    @SETTINGS
    @given(data=documents)
    def check(data):
        path = write(folder, name, data)
        try:
            accepted.append(load(path))
        except refusal as error:
            message = str(error)
            assert "\n" not in message and message.startswith(f"{path}: ")

    check()
    print(f"accepted {name}: {len(accepted)}")
    return accepted


def test_the_scenario_loader_accepts_or_refuses_with_its_own_error(folder):
    specs_ = _count_accepted(folder, "scenario.toml", scenarios, load_scenario, ScenarioFileError)
    assert all(isinstance(spec, RunSpec) for spec in specs_)
    assert all(spec.scenario.n_samples <= checks.MAX_SAMPLES for spec in specs_)
    assert len(specs_) >= ACCEPTED_FLOOR["scenario"]


def test_the_sweep_spec_loader_accepts_or_refuses_with_its_own_error(folder):
    sweeps = _count_accepted(folder, "spec.toml", specs(), load_sweep, SweepSpecError)
    assert all(isinstance(spec, SweepSpec) for spec in sweeps)
    assert all(spec.n_flights <= sweep_spec.MAX_FLIGHTS for spec in sweeps)
    assert len(sweeps) >= ACCEPTED_FLOOR["spec"]


def test_quadsim_linearize_exits_0_1_or_2_without_a_traceback(folder):
    linearised = []

    @settings(SETTINGS, max_examples=120)
    @given(data=scenarios)
    def check(data):
        path = write(folder, "cli.toml", data)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(["linearize", str(path)])
        assert status in (0, 1, 2)
        assert "Traceback" not in err.getvalue()
        if status == 2:
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), err.getvalue()
        else:
            linearised.append(path)

    check()
    print(f"linearised: {len(linearised)}")
    assert len(linearised) >= ACCEPTED_FLOOR["linearize"]
