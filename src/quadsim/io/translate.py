"""The translation of a scenario file into the library's objects.

From the tables of a parsed file (:class:`~quadsim.io.table_reader.FileTable`, each
key already checked against the schema): the vehicle, gains and thrust law
(:func:`read_preset` -> :class:`~quadsim.physics.params.Preset`), the manoeuvre
(:func:`read_scenario` -> :class:`~quadsim.sim.scenario.StepScenario`) and everything
else about the model (:func:`read_options` -> :class:`~quadsim.sim.options.ModelOptions`),
with the checks of combinations the schema cannot express.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from quadsim._jit import layout
from quadsim._util import declare
from quadsim.control import registry
from quadsim.control.estimation.config import Estimator
from quadsim.io import schema
from quadsim.io.checks import check_samples
from quadsim.io.table_reader import (
    FileTable,
    ScenarioFileError,
    build,
    describe,
    read_number,
    read_vector,
)
from quadsim.io.vehicle_swap import ratios
from quadsim.physics import vehicles
from quadsim.physics.params import (
    INERTIA_FIELDS,
    Preset,
    ThrustLaw,
    VehicleParams,
    inertia_triangle,
    preset,
)
from quadsim.physics.sensor_config import SENSORS
from quadsim.physics.wind import Wind
from quadsim.sim.options import (
    Actuator,
    Aerodynamics,
    Ground,
    ModelOptions,
    OpenLoop,
    Sensors,
)
from quadsim.sim.scenario import StepScenario

#: ``vehicle.preset`` values: a preset, or "none" (all eight parameters given).
PRESET_NONE = "none"
#: Preset whose vehicle, gains and thrust law apply when the file names none.
DEFAULT_PRESET = schema.VEHICLE["preset"].default
#: Name of the configuration when the vehicle is given in full.
CUSTOM_PRESET_NAME = "custom"
#: Appended to a preset's name when the file changes any of its values.
MODIFIED_SUFFIX = "-modified"
TRAJECTORY_KEYS = schema.TRAJECTORY.names


def library_vehicle(source: str, vehicle: FileTable) -> vehicles.Vehicle | None:
    """The library vehicle the ``[vehicle]`` table flies: its ``file``'s (relative to the
    scenario file) or its ``preset``'s (a seed preset's too); None for ``preset = "none"``."""
    if "file" not in vehicle:
        return vehicles.library().get(vehicle.get("preset"))
    if "preset" in vehicle:
        raise vehicle.error("file", "give a preset or a file, not both")
    try:
        return vehicles.read_vehicle_file(Path(source).parent / vehicle.get("file"))
    except ValueError as error:
        raise vehicle.error("file", str(error)) from None


def read_preset(source: str, vehicle: FileTable, controller: FileTable) -> Preset:
    """Vehicle, gains and thrust law: a preset, its overrides, a vehicle file's, or a vehicle
    given in full."""
    given = {field: vehicle.get(field) for field in layout.PARAM_FIELDS if field in vehicle}
    complete = len(given) == len(layout.PARAM_FIELDS)
    from_file = library_vehicle(source, vehicle) if "file" in vehicle else None
    base_name = vehicle.get("preset", PRESET_NONE if complete else DEFAULT_PRESET)
    custom = from_file is None and base_name == PRESET_NONE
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
        base = (from_file or vehicles.vehicle(base_name)).preset
        values = {**vars(base.vehicle), **given}
    # Checked here, where the keys are known (each key's range is the schema's): an override
    # of one moment (a Crazyflie with Ix = 1) can break the inequality with the library's others.
    moments = [values[name] for name in INERTIA_FIELDS]
    if (reason := inertia_triangle(*moments, prefix="vehicle.")) is not None:
        raise vehicle.error(max(INERTIA_FIELDS, key=values.get), reason)
    params = build(source, "vehicle", VehicleParams, **values)

    gain_table = controller.table("gains")
    gain_values = {
        field: gain_table.get(field) for field in layout.GAIN_FIELDS if field in gain_table
    }
    gains = build(source, "controller.gains", dataclasses.replace, base.gains, **gain_values)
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


def read_scenario(source: str, root: FileTable, open_loop_flight: bool) -> StepScenario:
    """Steps, duration, step size and initial state."""
    simulation = root.table("simulation")
    duration = simulation.get("duration")
    dt = simulation.get("dt")
    check_samples(simulation, duration, dt)

    if open_loop_flight:
        amplitudes, step_time = (0.0,) * len(schema.SETPOINT_CHANNELS), 0.0
    elif "setpoints" in root:
        setpoints = root.table("setpoints")
        step_time = setpoints.get("step_time")
        amplitudes = tuple(setpoints.get(channel) for channel in schema.SETPOINT_CHANNELS)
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
    return build(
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


def _open_loop(source: str, root: FileTable) -> OpenLoop:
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
        values = read_vector(source, table.key("values"), table.data["values"], labels, entry)
        return build(source, table.key("values"), OpenLoop.constant, kind, values)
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
        time, *values = read_vector(source, row_key, row, ("t", *labels))
        if time < 0.0:
            raise ScenarioFileError(source, f"{row_key}[0]", f"must be non-negative, got {time!r}")
        for j, value in enumerate(values, start=1):
            if entry is not None and value < 0.0:
                raise ScenarioFileError(
                    source, f"{row_key}[{j}]", f"must be non-negative, got {value!r}"
                )
        parsed.append((time, *values))
    return build(source, key, OpenLoop, kind=kind, table=tuple(parsed))


#: The range of a rotor speed of an open-loop flight (the schema's ``values`` take any sign).
_NONNEGATIVE = schema.Key("rotor speed", "number", "", low=0.0)


def _configuration(source: str, parent: FileTable, base, name: str):
    """The table ``name`` of ``parent`` as a declared configuration like ``base``, whose
    fields are its keys (``[controller.cascade]`` -> :class:`CascadeController`, its
    declared sub-tables such as ``[controller.pid.roll]`` read alike); omitted keys keep
    those of ``base`` (e.g. no thrust limit, +inf, which a file cannot spell)."""
    return _declared(source, parent.table(name), type(base), base)


def _declared(source: str, table: FileTable, cls: type, base=None):
    """``table`` read as the declared dataclass ``cls``: each declared field from its key
    (:func:`quadsim._util.declare.param`), a declared sub-table read alike, an array of
    tables entry by entry (``[[wind.gust]]``), an optional table only where the file
    gives it. Omitted keys keep ``base``'s values, or with no ``base`` the declared
    defaults (a required key is refused)."""
    values = {}
    for f, spec in declare.declared(cls):
        name, kind = spec.name or f.name, spec.key["kind"]
        own = getattr(base, f.name) if base is not None else None
        if kind == "labelled":  # a table of its labels' numbers ([sensors.noise])
            entries = table.table(name)
            values[f.name] = tuple(
                entries.get(label) if base is None else entries.get(label, own[i])
                for i, label in enumerate(spec.key["labels"])
            )
        elif kind == "tables":
            values[f.name] = tuple(
                _declared(source, entry, spec.item) for entry in table.tables(name)
            )
        elif kind == "table" and own is None and spec.item is not None:
            values[f.name] = (
                _declared(source, table.table(name), spec.item) if name in table else None
            )
        elif kind == "table":
            # A sub-table of a table the file gives whole (an IMU's accelerometer): its
            # declared defaults where the file leaves it out.
            base_table = declare.table_type(f)() if own is None else own
            values[f.name] = _declared(source, table.table(name), type(base_table), base_table)
        else:
            values[f.name] = table.get(name) if base is None else table.get(name, own)
    return build(source, table.prefix, cls, **values)


def _scaled(config, vehicle: VehicleParams):
    """A controller's configuration, written for the seed's vehicle (the default preset), as
    the same closed loop on ``vehicle``: ``config.scaled`` by the ratios of the masses and of
    the moments of inertia (:mod:`quadsim.control.config`, docs/vehicles.md)."""
    return config.scaled(*ratios(preset(DEFAULT_PRESET).vehicle, vehicle))


def _trajectory(source: str, root: FileTable):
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
                read_number(source, f"{table.key(name)}[{i}]", v)
                for i, v in enumerate(table.data[name])
            )
        elif key.kind == "vectors":
            values[name] = tuple(
                read_vector(source, f"{table.key(name)}[{i}]", v, key.labels)
                for i, v in enumerate(table.data[name])
            )
        else:
            values[name] = table.get(name)
            if values[name] is None:
                # A key without a default is required by the types that read it.
                raise table.error(name, "missing (required)")
    return build(source, table.prefix, record.build, **values)


def read_options(
    source: str, root: FileTable, vehicle: FileTable, controller: FileTable, controller_type: str,
    defaults: ModelOptions,
) -> ModelOptions:  # fmt: skip
    """Everything about the model beyond the vehicle and the manoeuvre (``defaults``:
    ``ModelOptions()``, what every key left out keeps)."""
    simulation = root.table("simulation")

    # A library vehicle's own frame, rotors, drag and ground are the defaults of the keys the
    # file leaves out; the seed's presets keep the schema's (the seed's model).
    chosen = library_vehicle(source, vehicle)
    real = chosen is not None and not chosen.ideal

    def own(table: FileTable, key: str, value=None):
        """``key`` of ``table``; left out, the library vehicle's ``value`` (or number)."""
        if real and value is None:
            value = chosen.number(table.spec.name, key)
        return table.get(key) if not real or value is None else table.get(key, value)

    def library_base(table: str, base, **fixed):
        """``base`` with a library vehicle's own values of its declared fields (its file's
        ``[table]``) and ``fixed``; the seed's presets keep ``base``."""
        if not real:
            return base
        found = {
            f.name: chosen.number(table, spec.name or f.name) for f, spec in declare.declared(base)
        }
        found = {name: value for name, value in found.items() if value is not None}
        return dataclasses.replace(base, **{**found, **fixed})

    def library_sensors(table: FileTable, base: Sensors) -> Sensors:
        """``base`` with a library vehicle's own sensor (its file's ``[sensors.KEY]``) for each
        sensor table the file gives, whose keys it leaves out take the vehicle's values; a
        sensor the file does not give stays unfitted, as on the seed's presets."""
        if not real:
            return base
        own_sensors = {key: chosen.sensor(key) for key, _ in SENSORS if key in table}
        return dataclasses.replace(
            base, **{key: record for key, record in own_sensors.items() if record is not None}
        )

    actuator_table = root.table("actuator")
    actuator = _declared(
        source, actuator_table, Actuator,
        library_base("actuator", defaults.actuator, model="rotors"),
    )  # fmt: skip
    # A table left out keeps the default object, already checked (sweeps load thousands
    # of variants of one file).
    still = library_base("aerodynamics", defaults.aerodynamics)
    aerodynamics = (
        _declared(source, root.table("aerodynamics"), Aerodynamics, still)
        if "aerodynamics" in root
        else still
    )
    sensors = (
        _declared(
            source, root.table("sensors"), Sensors,
            library_sensors(root.table("sensors"), defaults.sensors),
        )
        if "sensors" in root
        else defaults.sensors
    )  # fmt: skip
    return build(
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
        wind=_declared(source, root.table("wind"), Wind),
        sensors=sensors,
        estimator=_declared(source, root.table("estimator"), Estimator),
        gimbal_limit_deg=simulation.get("gimbal_limit_deg"),
        ground=_declared(
            source,
            root.table("ground"),
            Ground,
            library_base("ground", defaults.ground, enabled=True),
        ),
    )
