"""Scenario files: one TOML file describes one flight of ``quadsim run``.

:func:`load_scenario` reads a file, checks every key and value against the
schema (:mod:`quadsim.io.schema`: which keys each table has, their types,
ranges and defaults; listed in ``docs/scenarios.md``), checks the combinations
the schema cannot express, and returns a :class:`RunSpec`: the library objects the
file maps to (:class:`~quadsim.physics.params.Preset`,
:class:`~quadsim.sim.scenario.StepScenario`, :class:`~quadsim.sim.options.ModelOptions`).
Everything is checked before anything runs, including the cross-checks the
compiled loop makes (:func:`quadsim.sim.flight_arrays.flight_arrays`); every
problem is a :class:`ScenarioFileError` whose text is one line,
``<file>: <key>: <reason>``, naming the dotted key.

What ``quadsim run`` then writes and prints is :mod:`quadsim.report.run_outputs`.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.util
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

from quadsim._jit import layout
from quadsim._util import declare
from quadsim.control import registry
from quadsim.io import schema
from quadsim.io.toml_input import read_toml
from quadsim.physics import mixer, vehicles
from quadsim.physics.params import (
    INERTIA_FIELDS,
    Preset,
    ThrustLaw,
    VehicleParams,
    inertia_triangle,
    preset,
)
from quadsim.physics.wind import DrydenTurbulence, Wind, WindGust, WindStep
from quadsim.sim.options import (
    Actuator,
    Aerodynamics,
    Ground,
    ModelOptions,
    OpenLoop,
    Sensors,
)
from quadsim.sim.run_spec import RunSpec
from quadsim.sim.scenario import StepScenario

if TYPE_CHECKING:  # the kernels need numba, which reading a file alone does not
    from quadsim.sim.flight_arrays import FlightArrays

# --- The schema (quadsim.io.schema), by the names the loader's users know ------------
ROOT_KEYS = schema.SCENARIO.names
PID_CHANNELS = schema.PID_CHANNELS
TRAJECTORY_TYPES = schema.TRAJECTORY_TYPES
TRAJECTORY_KEYS = schema.TRAJECTORY.names
#: Setpoint keys in the order of :attr:`StepScenario.amplitudes`.
SETPOINT_CHANNELS = schema.SETPOINT_CHANNELS
AERODYNAMICS_KEYS = schema.AERODYNAMICS.names
WIND_KEYS = schema.WIND.names
OUTPUT_KEYS = schema.OUTPUT.names
#: Root keys of a sweep spec that no scenario file has: a file with one is a sweep spec.
SWEEP_SPEC_ONLY_KEYS = ("scenario", "chunk_size", "grid", "random", "plots")

#: ``vehicle.preset`` values: a preset, or "none" (all eight parameters given).
PRESET_NONE = "none"
VEHICLE_PRESETS = schema.VEHICLE["preset"].choices
#: Preset whose vehicle, gains and thrust law apply when the file names none.
DEFAULT_PRESET = schema.VEHICLE["preset"].default
#: Name of the configuration when the vehicle is given in full.
CUSTOM_PRESET_NAME = "custom"
#: Appended to a preset's name when the file changes any of its values.
MODIFIED_SUFFIX = "-modified"
THRUST_LAWS = schema.THRUST_LAW.choices
#: Most samples (time steps, ``duration / dt + 1``) in one flight: beyond, a typo in
#: ``dt`` or ``duration`` is likelier than a plan (10^9 steps take minutes to fly).
MAX_SAMPLES = 10**9
#: Most waypoints of a ``waypoints`` trajectory.
MAX_WAYPOINTS = schema.MAX_WAYPOINTS
#: Most waypoints of a ``minimum-snap`` trajectory: its dense linear system of
#: 16 (n - 1) unknowns takes about a second to solve at 200.
MAX_MINIMUM_SNAP_POINTS = schema.MAX_MINIMUM_SNAP_POINTS

#: Integers with more digits than this are described by their length in messages.
_LONGEST_INTEGER_SHOWN = 20


class ScenarioFileError(ValueError):
    """A scenario file that cannot be flown; ``str()`` is one line naming file and key.

    Attributes
    ----------
    path : str
        The file, as given.
    key : str or None
        Dotted key concerned (``vehicle.mass``, ``wind.gust[0].duration``);
        None for a file that cannot be read or parsed.
    reason : str
        What is wrong, with the value found.
    """

    def __init__(self, path: str, key: str | None, reason: str):
        self.path = path
        self.key = key
        # One line whatever the reason: messages are read in logs and terminals.
        self.reason = " ".join(str(reason).split())
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {self.reason}")


# --- Reading the file -------------------------------------------------------------
def load_scenario(path: str | os.PathLike, *, vehicle: str | None = None) -> RunSpec:
    """Read, check and translate a scenario file.

    Parameters
    ----------
    path : path-like
        A TOML file in the schema of ``docs/scenarios.md``.
    vehicle : str, optional
        Fly the scenario on this vehicle instead (``quadsim run --vehicle``; see
        :func:`run_spec_from_dict`).

    Returns
    -------
    RunSpec
        The flight, ready to :meth:`RunSpec.simulate`.

    Raises
    ------
    ScenarioFileError
        For a file that cannot be read or parsed, an unknown key, a value of
        the wrong type or out of range, or a combination the model cannot fly
        (e.g. a motor maximum below the hover speed). Its text is one line:
        ``<file>: <key>: <reason>``.
    """
    source = str(path)
    data = _read_toml(Path(path), source)
    sweep_keys = [key for key in SWEEP_SPEC_ONLY_KEYS if key in data]
    if sweep_keys:
        raise ScenarioFileError(
            source,
            sweep_keys[0],
            "a key of sweep specs, not of scenario files: this file looks like a sweep spec "
            "(docs/sweeps.md), which `quadsim sweep` reads",
        )
    spec, arrays = _run_spec(source, Path(path).stem, data, other=vehicle)
    return spec.with_flight(arrays)  # flown as checked: not built, nor its memory checked, again


def run_spec_from_dict(
    data: dict, source: str = "<scenario>", name: str = "scenario", *, vehicle: str | None = None
) -> RunSpec:
    """Check and translate a scenario already parsed into a dict (the TOML's tables).

    Parameters
    ----------
    data : dict
        The scenario in the schema of ``docs/scenarios.md``, as :mod:`tomllib`
        parses it; it is not modified.
    source : str
        What to name in error messages in place of a file name.
    name : str
        The run's name when ``data`` has no ``name`` key.
    vehicle : str, optional
        A preset or a library vehicle (``quadsim vehicles``) to fly the scenario
        on instead of its own. ``data`` is checked as written first. Then what
        it says about its vehicle gives way to the new one's: the ``[vehicle]``
        table, the rotors' limits, lag and inertia (:data:`VEHICLE_KEYS`), the
        drag coefficients (to a library vehicle's) and the seed PD's gains. The controllers'
        configurations, the mass the controller assumes and the open-loop inputs
        are carried over, scaled by the ratios of the masses and moments of
        inertia (:func:`carried_over`), so that they fly the same closed loop.
        The manoeuvre (setpoints, trajectory, start, wind) is left as it is.

    Raises
    ------
    ScenarioFileError
        As :func:`load_scenario`, with ``source`` in place of the file.
    """
    spec, arrays = _run_spec(source, name, data, other=vehicle)
    return spec.with_flight(arrays)


def checked_flight_from_dict(
    data: dict, source: str = "<scenario>", name: str = "scenario", *, batch: bool = False
) -> tuple[RunSpec, FlightArrays]:
    """:func:`run_spec_from_dict`, and the flight's arrays that its last check built.

    The arrays are :func:`quadsim.sim.flight_arrays.flight_arrays` of the RunSpec, what
    :func:`quadsim.sim.batch.fly_flights` takes: a sweep flies them without building
    them a second time. With ``batch`` the memory check is that of a batched
    flight (:func:`quadsim.sim.memory.batch_flight_memory`: no log), not of
    :func:`quadsim.simulate`'s.
    """
    return _run_spec(source, name, data, batch=batch)


def _read_toml(path: Path, source: str) -> dict:
    """The parsed file (:func:`quadsim.io.toml_input.read_toml`), or a ScenarioFileError."""
    return read_toml(path, lambda why: ScenarioFileError(source, None, why), "a scenario file")


def describe(value: object) -> str:
    """A value as the file spells it, for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        digits = str(abs(value))
        # tomllib reads integers of any size; a huge one is described, not printed.
        if len(digits) > _LONGEST_INTEGER_SHOWN:
            return f"an integer of {len(digits)} digits"
        return str(value)
    return f"{value} ({type(value).__name__})"


def suggest(word: str, choices) -> str:
    """ "; did you mean 'x'?" for the closest of ``choices`` to a misspelt ``word``, or ""."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _strip_name(message: str, name: str) -> str:
    """The library's message without its leading ``name``, if it starts with it."""
    rest = message[len(name) :]
    if message.startswith(name) and rest[:1] == " " and rest[1:2].isalnum():
        return rest[1:]
    return message


def _blame(source: str, message: str, fallback: str) -> ScenarioFileError:
    """The file error for a library ``ValueError``: the key its message names, or ``fallback``."""
    # Names the library's own messages start with, and the file key each one is.
    for name, key in schema.library_names():
        if message.startswith(name) and message[len(name) : len(name) + 1] in (" ", ":", ""):
            return ScenarioFileError(source, key, _strip_name(message, name))
    return ScenarioFileError(source, fallback, message)


def _build(source: str, fallback: str, factory, *args, **kwargs):
    """Call a library constructor; turn its ``ValueError`` into a :class:`ScenarioFileError`.

    The values are checked one by one before; what is left are the checks of
    combinations the constructors make (e.g. a step time after the end).
    """
    try:
        return factory(*args, **kwargs)
    except ValueError as error:
        raise _blame(source, str(error), fallback) from None


def _number(source: str, key: str, value: object, spec: schema.Key | None = None) -> float:
    """``value`` as a finite float in the range of ``spec`` (any finite float without one)."""
    # The exact type first: isinstance against a union costs several times this test.
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise ScenarioFileError(source, key, f"must be a number, got {describe(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        number = math.inf
    if not math.isfinite(number):
        raise ScenarioFileError(source, key, f"must be finite, got {describe(value)}")
    if spec is not None and (reason := spec.reason(value)):
        raise ScenarioFileError(source, key, f"{reason}, got {describe(value)}")
    return number


#: What :meth:`_Table.get` returns for a key left out: the schema's default.
_SCHEMA_DEFAULT = object()


class _Table:
    """One table of the file: its keys checked against the schema, typed access by name.

    Parameters
    ----------
    source : str
        The file, for messages.
    data : dict
        The table as :mod:`tomllib` parsed it; empty for a table the file omits.
    prefix : str
        Dotted key of the table ("" for the root).
    spec : quadsim.io.schema.Table
        The table's schema: its keys, their types, ranges and defaults.
    """

    __slots__ = ("data", "prefix", "source", "spec")

    def __init__(self, source: str, data: dict, prefix: str, spec: schema.Table):
        self.source = source
        self.data = data
        self.prefix = prefix
        self.spec = spec
        known = spec.by_name
        for name in data:
            if name not in known:
                where = f"[{prefix}]" if prefix else "[root]"
                allowed = spec.names
                hint = (
                    suggest(name, allowed)
                    or _elsewhere(name)
                    or f"; keys here: {', '.join(allowed)}"
                )
                raise self.error(name, f"unknown key in {where}{hint}")

    def __contains__(self, name: str) -> bool:
        return name in self.data

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, reason: str) -> ScenarioFileError:
        """A :class:`ScenarioFileError` about key ``name`` of this table."""
        return ScenarioFileError(self.source, self.key(name), reason)

    def get(self, name: str, default=_SCHEMA_DEFAULT):
        """The value of key ``name``, checked against its schema entry.

        A key left out is refused if the schema requires it; else it is
        ``default``, or the schema's default when none is given (the loader
        gives one where it depends on the file, e.g. the preset's mass).
        Numbers come back as floats, vectors as tuples of floats.
        """
        spec = self.spec.by_name[name]
        if name not in self.data:
            if spec.required:
                if spec.kind == "choice":
                    raise self.error(name, f"missing (required): one of {_quoted(spec.choices)}")
                raise self.error(name, "missing (required)")
            return spec.default if default is _SCHEMA_DEFAULT else default
        value = self.data[name]
        kind = spec.kind
        if kind == "number":
            return _number(self.source, self.key(name), value, spec)
        if kind == "vector":
            return _vector(self.source, self.key(name), value, spec.labels, spec)
        if kind == "choice":
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, got {describe(value)}")
            if value not in spec.choices:
                raise self.error(
                    name,
                    f"must be one of {_quoted(spec.choices)}; got {describe(value)}"
                    + suggest(value, spec.choices),
                )
            return value
        if kind == "boolean":
            if not isinstance(value, bool):
                raise self.error(name, f"must be true or false, got {describe(value)}")
            return value
        if kind == "string":
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, got {describe(value)}")
            return value
        if kind == "integer":
            return self._integer(name, value, spec)
        raise AssertionError(f"{self.key(name)}: kind {kind!r} is read by its own code")

    def _integer(self, name: str, value, spec: schema.Key) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {describe(value)}")
        low, high = spec.low, spec.high
        if low is not None and value < low and low != 0:
            raise self.error(name, f"must be at least {low}, got {describe(value)}")
        if (low is not None and value < low) or (high is not None and value >= high):
            span = f"[{low}, 2^{high.bit_length() - 1})"
            raise self.error(name, f"must lie in {span}, got {describe(value)}")
        return value

    def table(self, name: str) -> _Table:
        """The sub-table ``name`` (empty if the file omits it)."""
        value = self.data.get(name, {})
        if not isinstance(value, dict):
            raise self.error(name, f"must be a table ([{self.key(name)}]), got {describe(value)}")
        return _Table(self.source, value, self.key(name), self.spec.by_name[name])

    def tables(self, name: str) -> list[_Table]:
        """The array of tables ``name`` (``[[name]]``; empty if the file omits it)."""
        value = self.data.get(name, [])
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise self.error(
                name, f"must be an array of tables ([[{self.key(name)}]]), got {describe(value)}"
            )
        spec = self.spec.by_name[name].table
        return [
            _Table(self.source, item, f"{self.key(name)}[{i}]", spec)
            for i, item in enumerate(value)
        ]


def _elsewhere(name: str) -> str:
    """ "; it is a key of [x]" for a key of another table of the schema, or ""."""
    tables = schema.tables_with(name)
    if not tables:
        return ""
    shown = ", ".join(tables[:2]) + (", ..." if len(tables) > 2 else "")
    return f"; {name!r} is a key of {shown}"


def _quoted(choices: tuple[str, ...]) -> str:
    return ", ".join(repr(choice) for choice in choices)


def _vector(
    source: str, key: str, value: object, labels: tuple[str, ...], spec: schema.Key | None = None
):
    """``value`` as a tuple of ``len(labels)`` finite floats, each in ``spec``'s range."""
    if not isinstance(value, list):
        raise ScenarioFileError(
            source,
            key,
            f"must be an array of {len(labels)} numbers [{', '.join(labels)}], "
            f"got {describe(value)}",
        )
    if len(value) != len(labels):
        raise ScenarioFileError(
            source, key, f"must have {len(labels)} entries [{', '.join(labels)}], got {len(value)}"
        )
    return tuple(_number(source, f"{key}[{i}]", entry, spec) for i, entry in enumerate(value))


def _run_spec(
    source: str, stem: str, data: dict, batch: bool = False, other: str | None = None
) -> tuple[RunSpec, FlightArrays]:
    """Translate the parsed file ``data`` into a :class:`RunSpec`, checking every key;
    also the flight arrays that the last check built. ``other``: fly it on that vehicle,
    the ``vehicle`` of :func:`run_spec_from_dict`."""
    written = None
    if other is not None:
        written = _run_spec(source, stem, data, batch)[0]
        data = _without_vehicle(data, other)
    _load_plugin(source, data)
    root = _Table(source, data, "", schema.SCENARIO)
    name = root.get("name", stem)
    if not name or name in (".", "..") or any(c in name for c in "/\\\0"):
        raise root.error("name", f"must be usable as a folder name, got {describe(name)}")
    if written is not None:
        name = f"{name}-{other}"
    description = root.get("description")

    controller = root.table("controller")
    defaults = ModelOptions()
    controller_type = controller.get("type")
    record = registry.controller(controller_type)
    open_loop_flight = controller_type == "none"
    tracking = record.tracks_trajectory
    # Silently ignoring a key would fly something other than what the file says.
    for owner, entries in schema.controller_keys().items():
        if owner != controller_type:
            for entry in entries:
                if entry.name in controller:
                    raise controller.error(
                        entry.name, f"only used with controller.type = {owner!r}"
                    )
    if "setpoints" in root and not record.setpoint_steps:
        used_by = _or(registry.setpoint_names())
        raise root.error("setpoints", f"only used with controller.type = {used_by}")
    if "open_loop" in root and not open_loop_flight:
        raise root.error("open_loop", "only used with controller.type = 'none'")
    if "trajectory" in root and not tracking:
        used_by = _or(registry.tracking_names())
        raise root.error("trajectory", f"only used with controller.type = {used_by}")
    if tracking and "trajectory" not in root:
        raise root.error(
            "trajectory", f"missing: controller.type = {controller_type!r} follows one"
        )

    vehicle = root.table("vehicle")
    chosen = _preset(source, vehicle, controller)
    scenario = _scenario(source, root, not record.setpoint_steps)
    options = _options(source, root, vehicle, controller, controller_type, defaults)
    if written is not None:
        options = carried_over(written, chosen, options)
    output = root.table("output")
    figures = output.get("figures")
    record_every = output.get("record_every")
    if record_every > 1 and options.integrator == "reference":
        raise output.error("record_every", "the reference integrator logs every sample")
    _check_ground_start(root, scenario, options)
    arrays = _check_flight(source, chosen, scenario, options, record_every, batch=batch)
    spec = RunSpec(name, description, chosen, scenario, options, figures, record_every)
    return spec, arrays


def _load_plugin(source: str, data: dict) -> None:
    """Run ``[controller] plugin``, the file that registers the controller the file flies,
    before the controller's type (whose choices it adds to) is read."""
    controller = data.get("controller")
    if not isinstance(controller, dict) or "plugin" not in controller:
        return
    value = controller["plugin"]
    if not isinstance(value, str) or not value:
        raise ScenarioFileError(
            source, "controller.plugin", f"must be a file name, got {describe(value)}"
        )
    try:
        registry.load_plugin(Path(source).parent / value)
    except ValueError as error:
        raise ScenarioFileError(source, "controller.plugin", str(error)) from None


def _check_ground_start(root: _Table, scenario: StepScenario, options: ModelOptions) -> None:
    """Refuse a start on the ground moving downward (docs/scenarios.md, "The ground").

    A touchdown is a step from above the ground to it (:mod:`quadsim.physics.ground`); a
    vehicle that starts on it with a downward speed would lose that speed in the first
    step's contact, as neither a landing nor a crash: the speed would vanish unreported.
    """
    state = scenario.initial_state
    if options.ground.enabled and state[layout.Z] == 0.0 and state[layout.VZ] < 0.0:
        raise root.table("initial").error(
            "velocity",
            f"vz = {state[layout.VZ]:g} m/s downward at initial.position z = 0 with the "
            "ground on: the flight would start inside its touchdown, which is neither flown "
            "nor reported; start above the ground (z > 0) to fly the touchdown, or with vz >= 0",
        )


def _preset(source: str, vehicle: _Table, controller: _Table) -> Preset:
    """Vehicle, gains and thrust law: a preset, its overrides, or a vehicle given in full."""
    given = {field: vehicle.get(field) for field in layout.PARAM_FIELDS if field in vehicle}
    complete = len(given) == len(layout.PARAM_FIELDS)
    base_name = vehicle.get("preset", PRESET_NONE if complete else DEFAULT_PRESET)
    custom = base_name == PRESET_NONE
    if custom:
        missing = [field for field in layout.PARAM_FIELDS if field not in given]
        if missing:
            raise vehicle.error(
                missing[0],
                f"missing: preset = 'none' needs all of {', '.join(layout.PARAM_FIELDS)} "
                f"(missing {', '.join(missing)})",
            )
        base = preset(DEFAULT_PRESET)
        values = given
    else:
        base = vehicles.vehicle(base_name).preset
        values = {**vars(base.vehicle), **given}
    # Checked here, where the keys are known (each key's range is the schema's): an override
    # of one moment (a Crazyflie with Ix = 1) can break the inequality with the library's others.
    moments = [values[name] for name in INERTIA_FIELDS]
    if (reason := inertia_triangle(*moments, prefix="vehicle.")) is not None:
        raise vehicle.error(max(INERTIA_FIELDS, key=values.get), reason)
    params = _build(source, "vehicle", VehicleParams, **values)

    gain_table = controller.table("gains")
    gain_values = {
        field: gain_table.get(field) for field in layout.GAIN_FIELDS if field in gain_table
    }
    gains = _build(source, "controller.gains", dataclasses.replace, base.gains, **gain_values)
    law = controller.get("thrust_law")
    thrust_law = base.thrust_law if law is None else ThrustLaw(law)

    changed = [
        *(f"vehicle.{f}" for f in layout.PARAM_FIELDS
          if getattr(params, f) != getattr(base.vehicle, f)),
        *(f"controller.gains.{f}" for f in layout.GAIN_FIELDS
          if getattr(gains, f) != getattr(base.gains, f)),
        *(["controller.thrust_law"] if thrust_law is not base.thrust_law else []),
    ]  # fmt: skip
    if custom:
        return Preset(
            name=CUSTOM_PRESET_NAME,
            description=f"vehicle given in full in {source}; gains and thrust law of "
            f"preset {DEFAULT_PRESET!r} unless changed there",
            vehicle=params,
            gains=gains,
            thrust_law=thrust_law,
        )
    if not changed:
        # Same values, same preset: its name keeps the outputs those of the preset.
        return base
    return Preset(
        name=f"{base.name}{MODIFIED_SUFFIX}",
        description=f"{base.description}; changed by {source}: {', '.join(changed)}",
        vehicle=params,
        gains=gains,
        thrust_law=thrust_law,
    )


def _scenario(source: str, root: _Table, open_loop_flight: bool) -> StepScenario:
    """Steps, duration, step size and initial state."""
    simulation = root.table("simulation")
    duration = simulation.get("duration")
    dt = simulation.get("dt")
    _check_samples(simulation, duration, dt)

    if open_loop_flight:
        amplitudes, step_time = (0.0,) * len(SETPOINT_CHANNELS), 0.0
    elif "setpoints" in root:
        setpoints = root.table("setpoints")
        step_time = setpoints.get("step_time")
        amplitudes = tuple(setpoints.get(channel) for channel in SETPOINT_CHANNELS)
    else:
        # No [setpoints]: the seed's manoeuvre, every channel stepped.
        seed = StepScenario.seed()
        amplitudes, step_time = seed.amplitudes, seed.step_time

    initial = root.table("initial")
    if "euler" in initial and "quaternion" in initial:
        raise initial.error("quaternion", "give initial.euler or initial.quaternion, not both")
    state = (
        *initial.get("position"),
        *initial.get("velocity"),
        *initial.get("euler"),
        *initial.get("body_rates"),
    )
    quaternion = initial.get("quaternion")
    if quaternion is not None and math.hypot(*quaternion) == 0.0:
        raise initial.error("quaternion", "must have a non-zero norm, got [0, 0, 0, 0]")
    return _build(
        source,
        "simulation",
        StepScenario,
        amplitudes=amplitudes,
        step_time=step_time,
        duration=duration,
        dt=dt,
        initial_state=state,
        initial_quaternion=quaternion,
    )


def _check_samples(simulation: _Table, duration: float, dt: float) -> None:
    """Refuse more than :data:`MAX_SAMPLES` samples before anything is allocated."""
    ratio = duration / dt
    # StepScenario.n_samples, once the ratio is known to fit an integer (1e300 or inf would
    # not, and is refused as it is).
    samples = math.floor(ratio + 1e-9) + 1 if ratio < 2.0 * MAX_SAMPLES else ratio
    if samples > MAX_SAMPLES:
        name = "dt" if "dt" in simulation or "duration" not in simulation else "duration"
        raise simulation.error(
            name,
            f"simulation.duration = {duration:g} s at simulation.dt = {dt:g} s is "
            f"{samples:.3g} samples, more than the {MAX_SAMPLES} a flight may have",
        )


def _open_loop(source: str, root: _Table) -> OpenLoop:
    """The inputs of an open-loop flight: constant ``values`` or a time ``table``."""
    if "open_loop" not in root:
        raise root.error(
            "open_loop", "missing: controller.type = 'none' needs an [open_loop] table"
        )
    table = root.table("open_loop")
    kind = table.get("kind")
    labels = schema.OPEN_LOOP_LABELS[kind]
    # Rotor speeds are magnitudes; torques and even thrust may be negative.
    entry = _NONNEGATIVE if kind == "rotor_speeds" else None
    if "values" in table and "table" in table:
        raise table.error("table", "give open_loop.values or open_loop.table, not both")
    if "values" in table:
        values = _vector(source, table.key("values"), table.data["values"], labels, entry)
        return _build(source, table.key("values"), OpenLoop.constant, kind, values)
    if "table" not in table:
        raise table.error(
            "values",
            f"missing: give open_loop.values [{', '.join(labels)}] or open_loop.table "
            f"(rows [t, {', '.join(labels)}])",
        )
    rows = table.data["table"]
    key = table.key("table")
    if not isinstance(rows, list) or not rows:
        raise ScenarioFileError(
            source, key, f"must be a non-empty array of rows [t, {', '.join(labels)}], "
            f"got {describe(rows)}"
        )  # fmt: skip
    parsed = []
    for i, row in enumerate(rows):
        row_key = f"{key}[{i}]"
        time, *values = _vector(source, row_key, row, ("t", *labels))
        if time < 0.0:
            raise ScenarioFileError(source, f"{row_key}[0]", f"must be non-negative, got {time!r}")
        for j, value in enumerate(values, start=1):
            if entry is not None and value < 0.0:
                raise ScenarioFileError(
                    source, f"{row_key}[{j}]", f"must be non-negative, got {value!r}"
                )
        parsed.append((time, *values))
    return _build(source, key, OpenLoop, kind=kind, table=tuple(parsed))


#: The range of a rotor speed of an open-loop flight (the schema's ``values`` take any sign).
_NONNEGATIVE = schema.Key("rotor speed", "number", "", low=0.0)


def _wind(source: str, root: _Table) -> Wind:
    """Constant wind, steps, gusts and turbulence."""
    table = root.table("wind")
    constant = table.get("constant")
    steps = tuple(
        _build(source, step.prefix, WindStep, time=step.get("time"), velocity=step.get("velocity"))
        for step in table.tables("step")
    )
    gusts = tuple(
        _build(
            source,
            gust.prefix,
            WindGust,
            start=gust.get("start"),
            duration=gust.get("duration"),
            amplitude=gust.get("amplitude"),
        )
        for gust in table.tables("gust")
    )
    turbulence = None
    if "turbulence" in table:
        dryden = table.table("turbulence")
        turbulence = _build(
            source,
            dryden.prefix,
            DrydenTurbulence,
            sigma=dryden.get("sigma"),
            length_scale=dryden.get("length_scale"),
            airspeed=dryden.get("airspeed"),
            seed=dryden.get("seed"),
        )
    return _build(source, "wind", Wind, constant, steps, gusts, turbulence)


def _configuration(source: str, parent: _Table, base, name: str):
    """The table ``name`` of ``parent`` as a declared configuration like ``base``, whose
    fields are its keys (``[controller.cascade]`` -> :class:`CascadeController`, its
    declared sub-tables such as ``[controller.pid.roll]`` read alike); omitted keys keep
    those of ``base`` (e.g. no thrust limit, +inf, which a file cannot spell)."""
    table = parent.table(name)
    values = {
        f.name: _configuration(source, table, getattr(base, f.name), f.name)
        if spec.key["kind"] == "table"
        else table.get(f.name, getattr(base, f.name))
        for f, spec in declare.declared(base)
    }
    return _build(source, table.prefix, type(base), **values)


def _controller_tables() -> tuple[str, ...]:
    """The ``[controller.<table>]`` of every controller with a configuration."""
    return tuple(r.table for r in registry.records() if r.table is not None)


#: What a scenario says about its vehicle beyond [vehicle], by table: given way to another
#: vehicle's (run_spec_from_dict's ``vehicle``).
VEHICLE_KEYS = {
    "actuator": ("min_speed", "max_speed", "time_constant", "rotor_inertia"),
    "aerodynamics": ("linear_drag", "quadratic_drag"),
    "controller": ("gains", "assumed_mass"),  # and every controller's table
}


def _without_vehicle(data: dict, vehicle: str) -> dict:
    """``data`` with its vehicle replaced by the preset or library vehicle ``vehicle``
    and the keys of :data:`VEHICLE_KEYS` left out (``data`` is not modified); but the
    seed's presets, which have no drag of their own, keep the file's."""
    document = {**data, "vehicle": {"preset": vehicle}}
    chosen = vehicles.library().get(vehicle)
    for table, keys in VEHICLE_KEYS.items():
        if table == "aerodynamics" and (chosen is None or chosen.ideal):
            continue
        if table == "controller":
            keys = (*keys, *_controller_tables())
        if isinstance(document.get(table), dict):
            document[table] = {k: v for k, v in document[table].items() if k not in keys}
    return document


def _ratios(old: VehicleParams, new: VehicleParams) -> tuple:
    """(mass, (Ix, Iy, Iz)): vehicle ``new``'s over vehicle ``old``'s."""
    return new.mass / old.mass, (new.Ix / old.Ix, new.Iy / old.Iy, new.Iz / old.Iz)


def carried_over(written: RunSpec, flown: Preset, options: ModelOptions) -> ModelOptions:
    """``options`` with the controllers, the controller's mass and the open-loop inputs of
    ``written`` scaled from its vehicle to ``flown``'s: ``config.scaled`` of every
    controller (:mod:`quadsim.control.config`), the assumed mass times the mass ratio,
    open-loop forces and torques times the mass and inertia ratios, rotor speeds times
    the ratio of the hover speeds."""
    mass, inertia = _ratios(written.preset.vehicle, flown.vehicle)
    old = written.options
    assumed = None if old.controller_mass is None else old.controller_mass * mass
    open_loop = old.open_loop
    if open_loop is not None:
        from quadsim.sim.flight_arrays import hover_rotor_speed  # the compiled loops' module

        hover = hover_rotor_speed(flown, options.frame) / hover_rotor_speed(
            written.preset, old.frame
        )
        open_loop = open_loop.scaled(mass, inertia, hover)
    fields = (r.table for r in registry.BUILT_IN if r.table and r.code != layout.CONTROLLER_LAW)
    custom = None if old.custom is None else old.custom.scaled(mass, inertia)
    return dataclasses.replace(
        options, controller_mass=assumed, open_loop=open_loop, custom=custom,
        **{table: getattr(old, table).scaled(mass, inertia) for table in fields},
    )  # fmt: skip


def _scaled(config, vehicle: VehicleParams):
    """A controller's configuration, written for the seed's vehicle (the default preset), as
    the same closed loop on ``vehicle``: ``config.scaled`` by the ratios of the masses and of
    the moments of inertia (:mod:`quadsim.control.config`, docs/vehicles.md)."""
    return config.scaled(*_ratios(preset(DEFAULT_PRESET).vehicle, vehicle))


def _or(names: tuple[str, ...]) -> str:
    """'a', 'b' or 'c': controller names for a message."""
    quoted = [repr(name) for name in names]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"


def _trajectory(source: str, root: _Table):
    """[trajectory]: what a tracking controller follows, read as the record of its type
    declares it (:mod:`quadsim.control.trajectories.registry`)."""
    from quadsim.control.trajectories import registry as trajectories

    table = root.table("trajectory")
    kind = table.get("type")
    record = trajectories.trajectory(kind)
    for name in TRAJECTORY_KEYS:
        if name in table and name not in (*record.key_names, "type"):
            raise table.error(name, f"not used by trajectory.type = {kind!r}")
    arrays = [key for key in record.keys if key.kind in ("numbers", "vectors")]
    for key in arrays:
        value = table.data.get(key.name)
        if not isinstance(value, list):
            entry = (
                f"[{', '.join(key.labels)}]"
                if key.kind == "vectors"
                else f"{key.name} ({key.unit})"
            )
            raise table.error(key.name, f"missing or not a list of {entry}, got {describe(value)}")
    # The waypoints before their times: too many of both is said of the points.
    for key in sorted(arrays, key=lambda key: key.kind != "vectors"):
        if (n := len(table.data[key.name])) > record.max_points:
            raise table.error(
                key.name,
                f"{n} entries, more than the {record.max_points} a {kind!r} trajectory may have",
            )
    values = {}
    for key in record.keys:
        name = key.name
        if key.kind == "numbers":
            values[name] = tuple(
                _number(source, f"{table.key(name)}[{i}]", v)
                for i, v in enumerate(table.data[name])
            )
        elif key.kind == "vectors":
            values[name] = tuple(
                _vector(source, f"{table.key(name)}[{i}]", v, key.labels)
                for i, v in enumerate(table.data[name])
            )
        else:
            values[name] = table.get(name)
            if values[name] is None:
                # A key without a default is required by the types that read it.
                raise table.error(name, "missing (required)")
    return _build(source, table.prefix, record.build, **values)


def _options(
    source: str, root: _Table, vehicle: _Table, controller: _Table, controller_type: str,
    defaults: ModelOptions,
) -> ModelOptions:  # fmt: skip
    """Everything about the model beyond the vehicle and the manoeuvre (``defaults``:
    ``ModelOptions()``, what every key left out keeps)."""
    simulation = root.table("simulation")

    # A library vehicle's own frame, rotors, drag and ground are the defaults of the keys the
    # file leaves out; the seed's presets keep the schema's (the seed's model).
    chosen = vehicles.library().get(vehicle.get("preset"))
    real = chosen is not None and not chosen.ideal

    def own(table: _Table, key: str, value=None):
        """``key`` of ``table``; left out, the library vehicle's ``value`` (or number)."""
        if real and value is None:
            value = chosen.number(table.spec.name, key)
        return table.get(key) if not real or value is None else table.get(key, value)

    actuator_table = root.table("actuator")
    actuator = _build(
        source,
        "actuator",
        Actuator,
        model=own(actuator_table, "model", "rotors"),
        min_speed=own(actuator_table, "min_speed"),
        max_speed=own(actuator_table, "max_speed"),
        time_constant=own(actuator_table, "time_constant"),
    )

    # A table left out keeps the default object, already checked (sweeps load thousands
    # of variants of one file).
    still = defaults.aerodynamics
    if real:
        drag = {
            key: chosen.number("aerodynamics", key) for key in ("linear_drag", "quadratic_drag")
        }
        still = dataclasses.replace(still, **drag)
    aerodynamics = _aerodynamics(source, root, still) if "aerodynamics" in root else still
    ground = root.table("ground")
    sensors = _sensors(source, root, defaults.sensors) if "sensors" in root else defaults.sensors
    return _build(
        source,
        "simulation",
        ModelOptions,
        attitude=simulation.get("attitude"),
        integrator=simulation.get("integrator"),
        frame=own(vehicle, "frame", chosen.frame if real else None),
        control_rate=controller.get("rate"),
        controller=controller_type,
        open_loop=_open_loop(source, root) if controller_type == "none" else None,
        # Each controller's table, read by its reader; left out, the default object, which
        # a library vehicle scales to its mass and inertia as the library gives them, so
        # that overriding (or sweeping) its mass leaves the controller as it was designed.
        **{
            ("custom" if record.code == layout.CONTROLLER_LAW else record.table): (
                _configuration(source, controller, base, record.table)
                if record.table in controller
                else base
            )
            for record in registry.records()
            if record.table is not None
            and (record.code != layout.CONTROLLER_LAW or record.name == controller_type)
            for base in [
                _scaled(defaults.configuration(record), chosen.params)
                if real
                else defaults.configuration(record)
            ]
        },
        trajectory=_trajectory(source, root) if "trajectory" in root else None,
        controller_mass=controller.get("assumed_mass"),
        actuator=actuator,
        gyroscopic=actuator_table.get("gyroscopic"),
        rotor_inertia=own(actuator_table, "rotor_inertia"),
        aerodynamics=aerodynamics,
        wind=_wind(source, root),
        sensors=sensors,
        gimbal_limit_deg=simulation.get("gimbal_limit_deg"),
        ground=_build(
            source,
            "ground",
            Ground,
            enabled=own(ground, "enabled", True),
            touchdown_speed=ground.get("touchdown_speed"),
            friction=ground.get("friction"),
        ),
    )


def _aerodynamics(source: str, root: _Table, still: Aerodynamics) -> Aerodynamics:
    """[aerodynamics]; omitted keys keep those of ``still``."""
    table = root.table("aerodynamics")
    return _build(
        source,
        "aerodynamics",
        Aerodynamics,
        **{name: table.get(name, getattr(still, name)) for name in AERODYNAMICS_KEYS},
    )


def _sensors(source: str, root: _Table, default: Sensors) -> Sensors:
    """[sensors]: noise and bias per state (0 if omitted), and the seed (``default``'s)."""
    table = root.table("sensors")
    noise = table.table("noise")
    bias = table.table("bias")
    return _build(
        source,
        "sensors",
        Sensors,
        noise=tuple(noise.get(n) for n in layout.STATE_NAMES),
        bias=tuple(bias.get(n) for n in layout.STATE_NAMES),
        seed=table.get("seed", default.seed),
    )


def _check_flight(
    source: str, chosen: Preset, scenario: StepScenario, options: ModelOptions,
    record_every: int = 1, *, batch: bool = False,
) -> FlightArrays:  # fmt: skip
    """The checks the compiled loop makes before it flies, made now (nothing runs yet):
    the flight's memory against the budget first, then the flight's arrays, which
    those checks build."""
    # Imported here: the kernels need numba, which reading a file alone does not.
    from quadsim.sim.flight_arrays import flight_arrays
    from quadsim.sim.memory import (
        FlightTooLargeError,
        batch_flight_memory,
        check_flight_memory,
        format_size,
        memory_budget,
    )

    if options.integrator == "reference" and importlib.util.find_spec("scipy") is None:
        raise ScenarioFileError(
            source, "simulation.integrator", "'reference' needs scipy, which is not installed"
        )
    try:
        budget = memory_budget()
    except ValueError as error:
        raise ScenarioFileError(source, None, str(error)) from None
    if batch:
        needed = batch_flight_memory(scenario, options)
        if needed > budget:
            raise ScenarioFileError(
                source, "simulation.duration",
                f"{scenario.duration:g} s at simulation.dt = {scenario.dt:g} s: each flight's "
                f"trajectory tables need {format_size(needed)}, above the memory budget "
                f"of {format_size(budget)} (set QUADSIM_MEMORY_BUDGET); shorten the "
                "flights or raise simulation.dt",
            )  # fmt: skip
    else:
        try:
            check_flight_memory(
                scenario, options, record_every, budget=budget,
                setting="[output] record_every = {N}",
                measured="the metrics are still measured on every sample",
                alternative="fly it in a sweep (metrics only)",
            )  # fmt: skip
        except FlightTooLargeError as error:
            reason = str(error).replace(" at dt = ", " at simulation.dt = ", 1)
            raise ScenarioFileError(source, "simulation.duration", reason) from None
    try:
        return flight_arrays(chosen, scenario, options)
    except ValueError as error:
        if str(error).startswith(mixer.SINGULAR):
            # The matrix of eq. (7) is built from three keys: name them, with their values.
            v = chosen.vehicle
            raise ScenarioFileError(
                source, "vehicle",
                f"vehicle.arm_length = {v.arm_length:g} m, vehicle.thrust_factor = "
                f"{v.thrust_factor:g} N s² and vehicle.torque_factor = {v.torque_factor:g} "
                f"N m s² ({options.frame!r} frame): {error}",
            ) from None  # fmt: skip
        raise _blame(source, str(error), "simulation") from None
