"""The scenario file's schema: every table and key declared once.

Each key of a scenario file (``docs/scenarios.md``) is one :class:`Key` here: its
type, allowed range or choices, default, unit and a one-line description; tables
are :class:`Table` and arrays of tables (``[[wind.gust]]``) :class:`TableArray`.
Everything else is derived from :data:`SCENARIO` (:func:`scenario`):

- the loader (:mod:`quadsim.io.scenario_file`): which keys a table has (unknown
  keys refused with a "did you mean" hint), the type and range checks, the defaults;
- the sweep's parameter paths (:mod:`quadsim.io.sweep_paths`);
- a JSON Schema (draft 2020-12) for editors (:mod:`quadsim.io.json_schema`,
  ``quadsim schema``);
- the key tables of ``docs/scenarios.md`` (:mod:`quadsim.io.doc_tables`,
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

from quadsim._jit import layout
from quadsim._util import declare
from quadsim._util.declare import INT64_LIMIT, KINDS, Key, Table, TableArray  # noqa: F401
from quadsim.control import registry
from quadsim.control.estimation.config import Estimator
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
        Key(
            "file",
            "string",
            "a vehicle file in the library's format (docs/vehicles.md; `quadsim identify` "
            "writes one), relative to this file: flown as a library vehicle is, with its frame, "
            "rotors and drag. Not with `preset`",
            sweep=False,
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
GROUND = declare.table_of(model.Ground, "ground")
SENSORS = declare.table_of(model.Sensors, "sensors")
ESTIMATOR = declare.table_of(Estimator, "estimator")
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
            ESTIMATOR,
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
