"""The scenario file's schema: every table and key declared once.

Each key of a scenario file (``docs/scenarios.md``) is one :class:`Key` here: its
type, allowed range or choices, default, unit and a one-line description; tables
are :class:`Table` and arrays of tables (``[[wind.gust]]``) :class:`TableArray`.
Everything else is derived from :data:`SCENARIO` (:func:`scenario`):

- the loader (:mod:`quadsim.io.scenario_file`): which keys a table has (unknown
  keys refused with a "did you mean" hint), the type and range checks, the defaults;
- the sweep's parameter paths (:func:`sweep_tree`, :func:`sweep_paths`);
- a JSON Schema (draft 2020-12) for editors (:func:`json_schema`, ``quadsim schema``);
- the key tables of ``docs/scenarios.md`` (:func:`markdown_table`,
  ``quadsim schema --markdown``; a test checks the doc against them).

The layer is a few frozen dataclasses rather than a library (msgspec, pydantic,
attrs + cattrs): none is a dependency of quadsim (nor installed where this was
written, so none was measured against it); the loader must name the file's dotted
key in a one-line message (``<file>: <key>: <reason>``, with "did you mean"
hints), which those would have to be taught anyway; and a sweep loads a scenario
per flight, so a check stays a dictionary look-up and a comparison.
``benchmarks/bench_scenario_load.py`` measures the loader: with this layer it
takes the CPU time the hand-written checks it replaced took, within noise.

Controllers
-----------
The ``[controller]`` table holds the keys every controller reads (``type``, ``rate``,
``assumed_mass``, ``plugin``) and, from :func:`controller_keys`, each controller's own
table: its configuration's declared fields (:func:`quadsim._util.declare.table_of`),
from the controller registry, so that a controller registered at run time is in
:data:`SCENARIO` and everything derived from it. How to add one: docs/architecture.md,
"Adding an option".
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator

from quadsim._jit import layout
from quadsim._util import declare
from quadsim._util.declare import INT64_LIMIT, KINDS, Key, Table, TableArray  # noqa: F401
from quadsim.control import registry
from quadsim.control.trajectories import registry as trajectory_registry
from quadsim.physics.mixer import FRAMES
from quadsim.physics.params import PARAM_RANGES, ThrustLaw, preset
from quadsim.physics.vehicles import library
from quadsim.physics.wind import Wind
from quadsim.sim import options as model
from quadsim.sim.run_spec import DEFAULT_FIGURES
from quadsim.sim.scenario import StepScenario

_number, _positive, _nonnegative = declare.number, declare.positive, declare.nonnegative
_choice, _vector, _seed = declare.choice, declare.vector, declare.seed


XYZ = ("x", "y", "z")
_ZERO3 = (0.0, 0.0, 0.0)
_SEED = StepScenario.seed()
_OPTIONS = model.ModelOptions()
_SCRIPT = preset("script")
_REPORT = preset("report")

# --- [vehicle] ---------------------------------------------------------------------
_VEHICLE_DOC = {
    "mass": ("kg", "mass m"),
    "arm_length": ("m", "l, centre of gravity to rotor axis"),
    "thrust_factor": ("N s²", "b in F = b w²"),
    "torque_factor": ("N m s²", "d in T = d w²"),
    "Ix": ("kg m²", "principal moment of inertia about x"),
    "Iy": ("kg m²", "principal moment of inertia about y"),
    "Iz": ("kg m²", "principal moment of inertia about z"),
    "g": ("m/s²", "gravitational acceleration"),
}


def _preset_default(name: str) -> str:
    script, report = getattr(_SCRIPT.vehicle, name), getattr(_REPORT.vehicle, name)
    if script == report:
        return f"preset's ({script:g})"
    return f"preset's ({script:g} `script`, {report:g} `report`)"


VEHICLE = Table(
    "vehicle",
    (
        _choice(
            "preset",
            (*library(), "none"),
            "the configuration the vehicle, the gains and the thrust law start from: the seed "
            "report's two presets or a vehicle of the library (`quadsim vehicles`, "
            "docs/vehicles.md), which also sets the frame, flies with its rotors' limits and lag "
            '(`actuator.model = "rotors"`) and its drag unless the file says otherwise. '
            '`"none"`: the vehicle is given in full (all eight keys required), with the gains '
            "and thrust law of `script` unless `[controller]` changes them",
            default="script",
            default_doc='`"script"`; `"none"` when all eight parameters below are given',
        ),
        # The physical ranges of VehicleParams (PARAM_RANGES, declared there once): beyond
        # them a later computation (1/I, the hover speed, the animation's scene) overflows.
        *(
            _number(
                f,
                _VEHICLE_DOC[f][1],
                _VEHICLE_DOC[f][0],
                default_doc=_preset_default(f),
                low=PARAM_RANGES[f][0],
                high=PARAM_RANGES[f][1],
            )
            for f in layout.PARAM_FIELDS
        ),
        _choice(
            "frame",
            FRAMES,
            'rotor layout; `"x"` is `"+"` turned by 45° about z. With the ideal actuator only '
            "the rotor speeds differ",
            default=_OPTIONS.frame,
            default_doc=f'`"{_OPTIONS.frame}"`; a library vehicle\'s own',
        ),
    ),
    "the vehicle: a preset, its overrides, or all eight parameters",
)

# --- [controller] ------------------------------------------------------------------
_GAIN_DOC = {
    "kp_z": ("acceleration law: 1/s²; force law: N/m", "altitude proportional gain"),
    "kd_z": ("acceleration law: 1/s; force law: N s/m", "altitude derivative gain"),
    "kp_phi": ("N m/rad", "roll proportional gain"),
    "kp_theta": ("N m/rad", "pitch proportional gain"),
    "kp_psi": ("N m/rad", "yaw proportional gain"),
    "kd_phi": ("N m s/rad", "roll derivative gain"),
    "kd_theta": ("N m s/rad", "pitch derivative gain"),
    "kd_psi": ("N m s/rad", "yaw derivative gain"),
}
GAINS = Table(
    "gains",
    tuple(
        _nonnegative(
            f,
            _GAIN_DOC[f][1],
            _GAIN_DOC[f][0],
            default_doc=f"preset's ({getattr(_SCRIPT.gains, f):g})",
        )
        for f in layout.GAIN_FIELDS
    ),
    "the seed's PD gains (Table 2), overriding the preset's",
)
THRUST_LAW = _choice(
    "thrust_law",
    (law.value for law in ThrustLaw),
    "`acceleration`: U1 = m (g + Kp e \N{MINUS SIGN} Kd ż)/(cos φ cos θ), the author's script; "
    "`force`: eq. (25), U1 = (Kp e + m g \N{MINUS SIGN} Kd ż)/(cos φ cos θ)",
    default_doc="the preset's (`script`: acceleration, `report`: force)",
)

#: The PID controller's channels, its declared tables in order.
PID_CHANNELS = tuple(f.name for f, _ in declare.declared(model.PIDController))


def _own_entries(record) -> tuple:
    """The keys and sub-tables of ``[controller]`` that controller ``record`` alone reads."""
    if record.code == layout.CONTROLLER_SEED_PD:
        return (THRUST_LAW, GAINS)  # the preset's gains (Table 2) and the thrust law
    if record.config is None:
        return ()
    return (declare.table_of(record.config, record.table, library=record.config.prefix),)


def controller_keys() -> dict[str, tuple]:
    """The keys and sub-tables of ``[controller]`` that one controller type alone reads,
    by ``controller.type``, from the registry: the loader refuses them with any other type."""
    return {record.name: _own_entries(record) for record in registry.records()}


def _controller_table() -> Table:
    own = [entry for entries in controller_keys().values() for entry in entries]
    return Table(
        "controller",
        (
            _choice(
                "type",
                registry.names(),
                "the seed's four PD loops, PID loops or the LQR about hover flying `[setpoints]`; "
                "cascaded position control or the geometric SE(3) controller following "
                "`[trajectory]`; or open loop from `[open_loop]` (see `docs/control.md`; "
                "`quadsim run --help` lists them from the controller registry)",
                default=_OPTIONS.controller,
            ),
            _positive(
                "assumed_mass",
                "the mass every controller assumes (the seed's m in eq. (25), the PID's "
                "initial integral m g, the tracking controllers' m); set it below "
                "`vehicle.mass` to study a mass error",
                "kg",
                default_doc="the vehicle's",
            ),
            Key(
                "plugin",
                "string",
                "a Python file that registers controllers (`quadsim.control.register`), "
                "run before `type` is read; relative to this file. It runs as Python code "
                "does: name only files you trust",
                sweep=False,
            ),
            *(entry for entry in own if isinstance(entry, Key)),
            _positive(
                "rate",
                "controller rate; 1/(rate dt) must be a whole number of plant steps. The "
                "open-loop table is also sampled at this rate",
                "Hz",
                default_doc="every plant step",
                library="control_rate",
            ),
            *(entry for entry in own if not isinstance(entry, Key)),
        ),
        "the controller and its gains",
    )


def controller_owner(name: str) -> tuple[str, ...]:
    """The controller types that read ``[controller]``'s key ``name`` (all: ``()``)."""
    return tuple(
        kind
        for kind, entries in controller_keys().items()
        if any(entry.name == name for entry in entries)
    )


# --- The manoeuvre -----------------------------------------------------------------
#: ``trajectory.type``'s choices, from :data:`quadsim.control.trajectories.registry.TRAJECTORIES`.
TRAJECTORY_TYPES = trajectory_registry.TRAJECTORY_NAMES
MAX_WAYPOINTS = trajectory_registry.MAX_WAYPOINTS
MAX_MINIMUM_SNAP_POINTS = trajectory_registry.MAX_MINIMUM_SNAP_POINTS
#: ``type``, then the keys the trajectories' records declare.
TRAJECTORY = Table(
    "trajectory",
    (
        _choice(
            "type",
            TRAJECTORY_TYPES,
            "the reference (`quadsim.control.trajectories`)",
            required=True,
        ),
        *trajectory_registry.KEYS,
    ),
    "what a tracking controller follows",
)

#: Setpoint keys in the order of :attr:`StepScenario.amplitudes`.
SETPOINT_CHANNELS = ("z", "phi", "theta", "psi")
SETPOINTS = Table(
    "setpoints",
    (
        _nonnegative(
            "step_time",
            "the seed's: sample 1000 of the script's one-based loop",
            "s",
            _SEED.step_time,
            type_doc="float ≥ 0, ≤ duration",
            library="step_time",
        ),
        _number("z", "altitude step", "m", 0.0),
        _number("phi", "roll step", "rad", 0.0),
        _number("theta", "pitch step", "rad", 0.0),
        _number("psi", "yaw step", "rad", 0.0),
    ),
    "the steps of a `seed-pd` or `pid` flight",
)

OPEN_LOOP_LABELS = {
    "inputs": ("U1", "U2", "U3", "U4"),
    "rotor_speeds": ("w1", "w2", "w3", "w4"),
    "thrust_rates": ("U1", "p", "q", "r"),
    "attitude_thrust": ("U1", "phi", "theta", "psi"),
}
OPEN_LOOP = Table(
    "open_loop",
    (
        _choice(
            "kind",
            model.OPEN_LOOP_KINDS,
            "what the four values are: rotor speeds w1..w4 (rad/s, ≥ 0); U1 (N), U2, U3, U4 "
            "(N m); U1 (N) and body rates p, q, r (rad/s); or U1 (N) and phi, theta, psi (rad)",
            required=True,
        ),
        Key(
            "values",
            "vector",
            "constant inputs from t = 0",
            "rad/s; N, N m; N, rad/s; or N, rad",
            labels=("v1", "v2", "v3", "v4"),
            type_doc="array of 4 floats",
        ),
        Key(
            "table",
            "vectors",
            "inputs held from each row's t until the next row's; t starts at 0 and increases",
            "s, then as `values`",
            labels=("t", "v1", "v2", "v3", "v4"),
            type_doc="array of rows `[t, v1, v2, v3, v4]`",
            library="open_loop.table",
        ),
    ),
    "the inputs of an open-loop flight (give exactly one of values and table)",
)

# --- [simulation], [initial] -------------------------------------------------------
SIMULATION = Table(
    "simulation",
    (
        _positive(
            "duration",
            "samples run from 0 to `duration` inclusive",
            "s",
            _SEED.duration,
            type_doc="float > 0, ≥ dt",
            library="duration",
        ),
        _positive("dt", "plant step", "s", _SEED.dt, library="dt"),
        _choice(
            "integrator",
            model.INTEGRATORS,
            "explicit Euler (the seed's), semi-implicit Euler, classic RK4, or scipy's "
            "adaptive DOP853 (validation only: slow, needs scipy, no turbulence or sensor "
            "noise)",
            default=_OPTIONS.integrator,
        ),
        _choice(
            "attitude",
            model.ATTITUDES,
            "attitude representation of the body",
            default=_OPTIONS.attitude,
        ),
        Key(
            "gimbal_limit_deg",
            "number",
            "\\|θ\\| at which the Euler-angle body stops with status `gimbal_lock`",
            "deg",
            _OPTIONS.gimbal_limit_deg,
            low=0.0,
            low_open=True,
            high=90.0,
            high_open=True,
            library="gimbal_limit_deg",
        ),
    ),
    "duration, step, integrator and body",
)
INITIAL = Table(
    "initial",
    (
        _vector("position", XYZ, "Earth frame, z up", "m", _ZERO3),
        _vector("velocity", ("vx", "vy", "vz"), "Earth frame", "m/s", _ZERO3),
        _vector(
            "euler", ("phi", "theta", "psi"), "roll, pitch, yaw (eq. (12) order)", "rad", _ZERO3
        ),
        _vector(
            "quaternion",
            ("qw", "qx", "qy", "qz"),
            "body to Earth, scalar first; normalised; non-zero norm. Either `euler` or "
            "`quaternion`, not both. Works with either body",
            default_doc="none",
            library="initial_quaternion",
        ),
        _vector("body_rates", ("p", "q", "r"), "body angular rates", "rad/s", _ZERO3),
    ),
    "the initial state",
)

# --- Model options -----------------------------------------------------------------
ACTUATOR = Table(
    "actuator",
    (
        *declare.keys_of(model.Actuator),
        Key(
            "gyroscopic",
            "boolean",
            "add the rotors' gyroscopic torque",
            default=_OPTIONS.gyroscopic,
        ),
        _nonnegative(
            "rotor_inertia",
            "rotor inertia of the gyroscopic torque",
            "kg m²",
            _OPTIONS.rotor_inertia,
            default_doc=f"{_OPTIONS.rotor_inertia:g} (the script's J_R)",
            library="rotor_inertia",
        ),
    ),
    "the rotors: ideal or allocated within limits through a lag",
)
AERODYNAMICS = declare.table_of(model.Aerodynamics, "aerodynamics")
WIND = declare.table_of(Wind, "wind", library="wind")
#: The unit of each state (``layout.STATE_NAMES``): position, velocity, Euler angles, body rates.
_STATE_UNITS = dict(
    zip(layout.STATE_NAMES, ("m",) * 3 + ("m/s",) * 3 + ("rad",) * 3 + ("rad/s",) * 3, strict=True)
)
GROUND = declare.table_of(model.Ground, "ground")
SENSORS = Table(
    "sensors",
    (
        _seed("seed of the noise"),
        Table(
            "noise",
            tuple(
                _nonnegative(n, f"standard deviation of the noise on {n}", _STATE_UNITS[n], 0.0)
                for n in layout.STATE_NAMES
            ),
            "standard deviations of Gaussian noise, by state",
            row=Key(
                "noise",
                "number",
                "standard deviation of Gaussian noise",
                "the state's (m, m/s, rad, rad/s)",
                default_doc="every state 0",
                type_doc="table: state name → float ≥ 0",
            ),
        ),
        Table(
            "bias",
            tuple(
                _number(n, f"constant offset on {n}", _STATE_UNITS[n], 0.0)
                for n in layout.STATE_NAMES
            ),
            "constant offsets, by state",
            row=Key(
                "bias",
                "number",
                "constant offset",
                "the state's",
                default_doc="every state 0",
                type_doc="table: state name → float",
            ),
        ),
    ),
    "noise and bias on what the controller sees",
)
OUTPUT = Table(
    "output",
    (
        Key("figures", "boolean", "write the figures", default=DEFAULT_FIGURES, sweep=False),
        Key(
            "record_every",
            "integer",
            "keep every Nth sample in `trajectory.csv`, the figures and the result (samples "
            "0, N, 2N, …); the metrics are still those of every sample (see below). Not with "
            '`integrator = "reference"`',
            default=1,
            low=1,
            high=INT64_LIMIT,
            high_open=True,
            sweep=False,
            type_doc="integer ≥ 1",
        ),
    ),
    "what `quadsim run` writes",
    sweep=False,
)


@functools.cache
def _scenario_table(generation: int) -> Table:
    # The controller table follows the registry: `generation` keys the cache.
    return Table(
        "",
        (
            Key(
                "name",
                "string",
                "name of the run; `quadsim run` writes into `out/<name>` unless `--out` is given, "
                "so it must be usable as a folder name (no `/` or `\\`)",
                default_doc="the file name without `.toml`",
                sweep=False,
            ),
            Key(
                "description",
                "string",
                "free text, copied into `run.json`",
                default="",
                sweep=False,
            ),
            VEHICLE,
            _controller_table(),
            SETPOINTS,
            OPEN_LOOP,
            TRAJECTORY,
            SIMULATION,
            INITIAL,
            ACTUATOR,
            AERODYNAMICS,
            WIND,
            SENSORS,
            GROUND,
            OUTPUT,
        ),
        "a quadsim scenario file: one flight of `quadsim run` (docs/scenarios.md)",
    )


def scenario() -> Table:
    """The whole scenario file's schema, with every controller registered so far."""
    return _scenario_table(registry.generation())


def __getattr__(name: str):
    # SCENARIO follows the registry: a controller registered after this module was
    # imported is in it (and in everything derived from it).
    if name == "SCENARIO":
        return scenario()
    if name == "CONTROLLER_KEYS":
        return controller_keys()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: How the docs and :func:`markdown_table` name the root table.
ROOT = "root"


def table(path: str) -> Table:
    """The table at dotted ``path`` of :data:`SCENARIO` (``"wind.gust"``: a gust's table;
    ``""`` or :data:`ROOT`: the root)."""
    node = scenario()
    for name in path.split(".") if path and path != ROOT else ():
        node = node[name]
        if isinstance(node, TableArray):
            node = node.table
    if not isinstance(node, Table):
        raise KeyError(f"{path!r} is not a table of the scenario schema")
    return node


def library_names() -> tuple[tuple[str, str], ...]:
    """(name in the library's messages, dotted file key) of every key and table that
    declares a :attr:`Key.library` name, longest name first."""
    return _library_names(registry.generation())


@functools.cache
def _library_names(generation: int) -> tuple[tuple[str, str], ...]:
    found = []

    def walk(node: Table, prefix: str) -> None:
        for entry in node.entries:
            path = f"{prefix}{entry.name}"
            inner = entry.table if isinstance(entry, TableArray) else entry
            if inner.library:
                found.append((inner.library, path))
            if isinstance(inner, Table):
                walk(inner, f"{path}.")

    walk(scenario(), "")
    return tuple(sorted(found, key=lambda pair: -len(pair[0])))


def tables_with(name: str) -> tuple[str, ...]:
    """The tables of :data:`SCENARIO` that have a key ``name``, as a file spells their
    headers (``("[controller.gains]",)``, ``("[[wind.step]]",)``), in document order."""
    return _tables_by_key(registry.generation()).get(name, ())


@functools.cache
def _tables_by_key(generation: int) -> dict[str, tuple[str, ...]]:
    found: dict[str, list[str]] = {}

    def walk(node: Table, path: str, header: str) -> None:
        for entry in node.entries:
            child = f"{path}.{entry.name}" if path else entry.name
            if isinstance(entry, TableArray):
                walk(entry.table, child, f"[[{child}]]")
            elif isinstance(entry, Table):
                walk(entry, child, f"[{child}]")
            elif header:
                found.setdefault(entry.name, []).append(header)

    walk(scenario(), "", "")
    return {name: tuple(headers) for name, headers in found.items()}


# --- The sweep's parameter paths -----------------------------------------------------
class TablesNode(dict):
    """In :func:`sweep_tree`: an array of tables (``[[wind.gust]]``), then these keys."""


def sweep_tree(node: Table | None = None) -> dict:
    """The sweepable tables and keys as nested dicts: None a key, a dict a table,
    a :class:`TablesNode` an array of tables (``name``, ``description`` and
    ``[output]`` change no flight and are left out)."""
    tree = {}
    for entry in (scenario() if node is None else node).entries:
        if not entry.sweep:
            continue
        if isinstance(entry, TableArray):
            tree[entry.name] = TablesNode(sweep_tree(entry.table))
        elif isinstance(entry, Table):
            tree[entry.name] = sweep_tree(entry)
        else:
            tree[entry.name] = None
    return tree


def sweep_paths() -> list[str]:
    """Every parameter path a sweep may vary (arrays of tables shown with ``[0]``)."""
    return list(_paths(scenario(), "", sweep_only=True))


def _paths(node: Table, prefix: str, *, sweep_only: bool) -> Iterator[str]:
    for entry in node.entries:
        if sweep_only and not entry.sweep:
            continue
        path = f"{prefix}{entry.name}"
        if isinstance(entry, TableArray):
            yield from _paths(entry.table, f"{path}[0].", sweep_only=sweep_only)
        elif isinstance(entry, Table):
            yield from _paths(entry, f"{path}.", sweep_only=sweep_only)
        else:
            yield path


def key_paths() -> list[str]:
    """Every key of the scenario file (arrays of tables shown with ``[0]``)."""
    return list(_paths(scenario(), "", sweep_only=False))


# --- JSON Schema for editors ---------------------------------------------------------
JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema() -> dict:
    """The scenario file as a JSON Schema (draft 2020-12), for editors.

    Every table is an object that refuses unknown keys (``additionalProperties``
    false); every key has its description (with its unit), default, choices
    (``enum``) and range. The units are also in the annotation ``x-unit``.
    Cross-key rules (a key used only by one controller type, the vehicle given in
    full, step time within the duration) are the loader's alone.
    """
    document = _json_table(scenario())
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": "quadsim scenario file",
        **document,
    }


def _json_table(node: Table) -> dict:
    properties = {}
    for entry in node.entries:
        if isinstance(entry, TableArray):
            properties[entry.name] = {
                "type": "array",
                "description": entry.description,
                "items": _json_table(entry.table),
            }
        elif isinstance(entry, Table):
            properties[entry.name] = _json_table(entry)
        else:
            properties[entry.name] = _json_key(entry)
    result = {"type": "object"}
    if node.description:
        result["description"] = node.description
    result["properties"] = properties
    required = [e.name for e in node.entries if isinstance(e, Key) and e.required]
    if required:
        result["required"] = required
    result["additionalProperties"] = False
    return result


def _json_number(key: Key, kind: str = "number") -> dict:
    number: dict = {"type": kind}
    if key.low is not None:
        number["exclusiveMinimum" if key.low_open else "minimum"] = key.low
    if key.high is not None:
        number["exclusiveMaximum" if key.high_open else "maximum"] = key.high
    return number


def _json_key(key: Key) -> dict:
    description = _plain(key.description)
    if key.unit:
        description += f" [{key.unit}]"
    result: dict = {"description": description}
    if key.kind in ("number", "integer"):
        result |= _json_number(key, key.kind)
    elif key.kind == "boolean":
        result["type"] = "boolean"
    elif key.kind == "string":
        result["type"] = "string"
    elif key.kind == "choice":
        result["type"] = "string"
        result["enum"] = list(key.choices)
    elif key.kind == "vector":
        result |= _json_vector(key)
    elif key.kind == "numbers":
        result |= {"type": "array", "items": {"type": "number"}, "minItems": 1}
        if key.max_items is not None:
            result["maxItems"] = key.max_items
    elif key.kind == "vectors":
        result |= {"type": "array", "items": _json_vector(key), "minItems": 1}
        if key.max_items is not None:
            result["maxItems"] = key.max_items
    else:  # pragma: no cover - a kind added without its JSON form
        raise AssertionError(f"no JSON Schema for kind {key.kind!r}")
    default = _json_default(key.default)
    if default is not None:
        result["default"] = default
    elif key.default_doc:
        result["description"] += f"; default: {_plain(key.default_doc)}"
    if key.unit:
        result["x-unit"] = key.unit
    return result


def _plain(text: str) -> str:
    """Markdown of the docs as plain text (editors show descriptions as they are)."""
    return text.replace("`", "").replace("\\|", "|")


def _json_vector(key: Key) -> dict:
    return {
        "type": "array",
        "items": _json_number(key),
        "minItems": len(key.labels),
        "maxItems": len(key.labels),
    }


def _json_default(value):
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- The docs' key tables -------------------------------------------------------------
def _format_number(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _doc_default(key: Key) -> str:
    if key.default_doc is not None:
        return key.default_doc
    value = key.default
    if value is None:
        return ""
    if isinstance(value, bool):
        return f"`{'true' if value else 'false'}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, tuple):
        return "`[" + ", ".join(f"{v:g}" for v in value) + "]`"
    return _format_number(value)


def _bound(value) -> str:
    if value == INT64_LIMIT:
        return "2^63"
    return f"{value:g}"


def _range_doc(key: Key, what: str) -> str:
    low, high = key.low, key.high
    if low is not None and high is not None:
        left, right = "(" if key.low_open else "[", ")" if key.high_open else "]"
        return f"{what} in {left}{_bound(low)}, {_bound(high)}{right}"
    if low is not None:
        return f"{what} {'>' if key.low_open else '≥'} {_bound(low)}"
    if high is not None:
        return f"{what} {'<' if key.high_open else '≤'} {_bound(high)}"
    return what


def _doc_type(key: Key) -> str:
    if key.type_doc is not None:
        text = key.type_doc
    elif key.kind == "number":
        text = _range_doc(key, "float")
    elif key.kind == "integer":
        text = _range_doc(key, "integer")
    elif key.kind == "choice":
        quoted = [f'`"{c}"`' for c in key.choices]
        text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    elif key.kind == "vector":
        text = "`[" + ", ".join(key.labels) + "]`"
        if key.low is not None:
            text += ", " + _range_doc(key, "floats")
    else:
        text = key.kind
    return f"{text}, **required**" if key.required else text


def _doc_row(key: Key, shown: str, defaults: str | None = None) -> str:
    default = _doc_default(key) if defaults is None else defaults
    cells = (f"`{shown}`", _doc_type(key), key.unit, default, key.description)
    return "| " + " | ".join(cells) + " |"


def markdown_table(path: str) -> str:
    """The docs' table of the keys of the table at dotted ``path`` (``"controller.pid.*"``:
    the keys every PID channel has, with each channel's default).

    One row per key holding a value (and per table declared with a ``row``);
    the table's other sub-tables have their own.
    """
    lines = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    if path.endswith(".*"):
        family = [t for t in table(path[:-2]).entries if isinstance(t, Table)]
        first = family[0]
        for key in first.leaves():
            defaults = [_doc_default(t[key.name]) for t in family]
            if len(set(defaults)) == 1:
                shown = defaults[0]
            else:
                shown = ", ".join(f"{t.name} {d}" for t, d in zip(family, defaults, strict=True))
            lines.append(_doc_row(key, key.name, shown))
        return "\n".join(lines)
    for entry in table(path).entries:
        if isinstance(entry, Key):
            lines.append(_doc_row(entry, entry.name))
        elif isinstance(entry, Table) and entry.row is not None:
            prefix = f"{path}." if path and path != ROOT else ""
            lines.append(_doc_row(entry.row, f"[{prefix}{entry.name}]"))
    return "\n".join(lines)


#: Marks around a generated table in ``docs/scenarios.md``: ``<!-- schema: PATH -->``,
#: the table, then :data:`DOC_END`.
DOC_BEGIN = "<!-- schema: {path} -->"
DOC_END = "<!-- /schema -->"


def doc_tables() -> list[str]:
    """The dotted paths of the tables ``docs/scenarios.md`` shows, in its order."""
    paths = [ROOT]
    for entry in scenario().entries:
        if isinstance(entry, Table):
            paths.extend(_doc_paths(entry, entry.name))
    return paths


def _doc_paths(node: Table, path: str) -> list[str]:
    if path == "controller.pid":
        return ["controller.pid.*"]
    paths = [path] if any(isinstance(e, Key) for e in node.entries) else []
    for entry in node.entries:
        if isinstance(entry, TableArray):
            paths.extend(_doc_paths(entry.table, f"{path}.{entry.name}"))
        elif isinstance(entry, Table) and entry.row is None:
            paths.extend(_doc_paths(entry, f"{path}.{entry.name}"))
    return paths


def render_doc(text: str) -> str:
    """``text`` (``docs/scenarios.md``) with every generated table written anew.

    Raises
    ------
    ValueError
        If a mark is not closed, or the doc's marks are not :func:`doc_tables`.
    """
    out, rest, found = [], text, []
    opening = DOC_BEGIN.split("{path}")[0]
    while (start := rest.find(opening)) != -1:
        head_end = rest.index("-->", start) + len("-->")
        path = rest[start + len(opening) : head_end - len("-->")].strip()
        end = rest.find(DOC_END, head_end)
        if end == -1:
            raise ValueError(f"the mark of {path!r} is not closed by {DOC_END}")
        out.append(rest[:head_end])
        out.append("\n" + markdown_table(path) + "\n")
        rest = rest[end:]
        found.append(path)
        out.append(rest[: len(DOC_END)])
        rest = rest[len(DOC_END) :]
    out.append(rest)
    if found != doc_tables():
        raise ValueError(f"the doc's generated tables are {found}, the schema's {doc_tables()}")
    return "".join(out)


def markdown() -> str:
    """Every generated key table, each under its mark (``quadsim schema --markdown``)."""
    return "\n\n".join(
        f"{DOC_BEGIN.format(path=p)}\n{markdown_table(p)}\n{DOC_END}" for p in doc_tables()
    )


def update_doc(path) -> bool:
    """Write the generated tables into the doc ``path`` (``docs/scenarios.md``); return
    whether it changed. Its marks must already be there (:func:`render_doc`)."""
    from pathlib import Path

    doc = Path(path)
    text = doc.read_text(encoding="utf-8")
    new = render_doc(text)
    if new != text:
        doc.write_text(new, encoding="utf-8")
    return new != text
