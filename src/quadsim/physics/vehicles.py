"""The vehicle library: real quadcopters, every number with its source.

Each vehicle is one TOML file in ``vehicle_data/`` (``quadsim vehicles`` lists
them, ``quadsim vehicles NAME`` shows every value). A value is a small table:

``value``
    In quadsim's units (those of :class:`~quadsim.physics.params.VehicleParams`
    and of the scenario keys ``[actuator]`` and ``[aerodynamics]``).
``source``
    A key of the file's ``[sources]``: paper, thesis, datasheet or the peer's
    file, with the commit read.
``published``, ``conversion``, ``note``
    What the source prints, in its units, and the arithmetic from it to
    ``value``; anything else worth knowing.

The file's sections: ``[vehicle]`` (the eight parameters of the equations of
motion), ``[actuator]`` (rotor speed limits and motor lag, optionally the rotor
inertia), ``[aerodynamics]`` (drag), ``[gains]`` (PD gains of the seed's
controller that hover and settle a step on this vehicle, with the ``quadsim
tune`` commands that found them) and ``[published]`` (figures the sources
print, such as a hover speed, which ``tests/test_vehicles.py`` checks quadsim's
own figures against), and the onboard sensors' tables ``[sensors.imu]``,
``[sensors.imu.accelerometer]``, ``[sensors.imu.gyroscope]``, ``[sensors.barometer]``,
... (:data:`SENSOR_SECTIONS`, keys as :mod:`quadsim.physics.sensor_config` declares them),
from the sensors' datasheets. The seed report's two presets are in the library too,
built from :func:`quadsim.physics.params.preset`.

A scenario flies one with ``[vehicle] preset = "NAME"``; every key can still be
overridden. A library vehicle flies with its rotors (``actuator.model =
"rotors"``, its limits and lag) and its drag unless the scenario says otherwise.
Its sensors are fitted only where the scenario gives their table (``[sensors.imu]``,
even empty): the vehicle's values are then the defaults of the keys the table
leaves out (:meth:`Vehicle.sensor`).
"""

from __future__ import annotations

import functools
import json
import math
import os
import tomllib
from dataclasses import dataclass, fields
from functools import cache
from importlib import resources
from pathlib import Path

from quadsim._util import declare
from quadsim.physics.mixer import FRAMES
from quadsim.physics.params import (
    INERTIA_FIELDS,
    PRESET_NAMES,
    SCRIPT_MAX_ROTOR_SPEED,
    PDGains,
    Preset,
    ThrustLaw,
    VehicleParams,
    inertia_triangle,
    out_of_range,
    preset,
)
from quadsim.physics.sensor_config import SENSORS

#: Sections of a vehicle file and the keys each must (``True``) or may (``False``) give.
SECTIONS = {
    "vehicle": {f.name: True for f in fields(VehicleParams)},
    "actuator": {"min_speed": True, "max_speed": True, "time_constant": True,
                 "rotor_inertia": False, "thrust_curve": False},
    "aerodynamics": {"linear_drag": True, "quadratic_drag": True},
    "gains": {f.name: True for f in fields(PDGains)},
}  # fmt: skip
#: Units of the values, for ``quadsim vehicles NAME`` and docs/vehicles.md.
UNITS = {
    "mass": "kg", "arm_length": "m", "thrust_factor": "N s²", "torque_factor": "N m s²",
    "Ix": "kg m²", "Iy": "kg m²", "Iz": "kg m²", "g": "m/s²",
    "min_speed": "rad/s", "max_speed": "rad/s", "time_constant": "s", "rotor_inertia": "kg m²",
    "thrust_curve": "",
    "linear_drag": "N s/m", "quadratic_drag": "N s²/m²",
    "kp_z": "1/s²", "kd_z": "1/s", "kp_phi": "N m/rad", "kp_theta": "N m/rad",
    "kp_psi": "N m/rad", "kd_phi": "N m s/rad", "kd_theta": "N m s/rad", "kd_psi": "N m s/rad",
    "hover_speed": "rad/s", "hover_speed_rpm": "rpm", "thrust_to_weight": "",
}  # fmt: skip
_VALUE_KEYS = ("value", "source", "published", "conversion", "note")
_DATA = "vehicle_data"


def _sensor_sections() -> dict[str, type]:
    """Each sensor table a vehicle file may give, by its dotted name, and its record."""
    sections = {}
    for key, record in SENSORS:
        sections[f"sensors.{key}"] = record
        for f, spec in declare.declared(record):
            if spec.key["kind"] == "table":
                sections[f"sensors.{key}.{spec.name or f.name}"] = declare.table_type(f)
    return sections


#: The sensor tables of a vehicle file (``"sensors.imu.gyroscope"``) and their records
#: (:data:`quadsim.physics.sensor_config.SENSORS` and their sub-tables).
SENSOR_SECTIONS = _sensor_sections()


def _numbers_of(record: type) -> dict[str, tuple[str, object]]:
    """The keys of ``record`` that hold a number or a vector: key -> (field name, spec)."""
    return {
        spec.name or f.name: (f.name, spec)
        for f, spec in declare.declared(record)
        if spec.key["kind"] in ("number", "vector")
    }


def unit(section: str, key: str) -> str:
    """The unit of ``key`` in ``section``: a sensor's from its declaration, else :data:`UNITS`."""
    if section in SENSOR_SECTIONS:
        return _numbers_of(SENSOR_SECTIONS[section])[key][1].key["unit"]
    return UNITS.get(key, "")


@dataclass(frozen=True)
class Value:
    """One number (or vector) of a vehicle, with where it comes from.

    Attributes
    ----------
    value : float or tuple of float
        In quadsim's units (:data:`UNITS`).
    source : str
        Key of the vehicle's :attr:`Vehicle.sources`.
    published, conversion, note : str
        What the source prints, the arithmetic to :attr:`value`, a remark.
    """

    value: float | tuple[float, ...]
    source: str
    published: str = ""
    conversion: str = ""
    note: str = ""


@dataclass(frozen=True)
class Vehicle:
    """A vehicle of the library: its values by section and the sources they cite.

    Attributes
    ----------
    name, title : str
        The name a scenario gives (``[vehicle] preset``) and a one-line description.
    frame : {"+", "x"}
        Rotor layout (:func:`quadsim.physics.mixer.rotor_positions`).
    note : str
        What a user should know about the set as a whole.
    sources : dict of str to str
        Citation of each source key.
    values : dict of str to dict of str to Value
        By section of :data:`SECTIONS`, plus ``"published"`` and the sensor sections of
        :data:`SENSOR_SECTIONS` the file gives.
    ideal : bool
        Flies with the ideal actuator by default (the seed's presets) instead of its rotors.
    """

    name: str
    title: str
    frame: str
    note: str
    sources: dict
    values: dict
    ideal: bool = False

    def number(self, section: str, key: str):
        """The value of ``key`` in ``section``, or None if the vehicle does not give it."""
        entry = self.values.get(section, {}).get(key)
        return None if entry is None else entry.value

    def sensor(self, key: str):
        """The onboard sensor ``key`` (``"imu"``, ``"barometer"``, ... of
        :data:`~quadsim.physics.sensor_config.SENSORS`) with this vehicle's values and the
        declared defaults elsewhere, or None if the vehicle gives none of its values."""
        return self._record(f"sensors.{key}", SENSOR_SECTIONS[f"sensors.{key}"])

    def _record(self, section: str, record: type):
        """``record`` (a sensor or one of its sub-tables) from ``section`` and its sub-tables'
        sections; None if none of them gives a value."""
        numbers = _numbers_of(record)
        given = {numbers[k][0]: v.value for k, v in self.values.get(section, {}).items()}
        for f, spec in declare.declared(record):
            if spec.key["kind"] == "table":
                table = self._record(f"{section}.{spec.name or f.name}", declare.table_type(f))
                if table is not None:
                    given[f.name] = table
        return record(**given) if given else None

    @property
    def params(self) -> VehicleParams:
        """The eight parameters of the equations of motion."""
        return VehicleParams(**{k: v.value for k, v in self.values["vehicle"].items()})

    @property
    def preset(self) -> Preset:
        """Vehicle, gains and thrust law, as :func:`quadsim.physics.params.preset` gives them."""
        if self.name in PRESET_NAMES:
            return preset(self.name)
        return Preset(
            name=self.name,
            description=self.title,
            vehicle=self.params,
            gains=PDGains(**{k: v.value for k, v in self.values["gains"].items()}),
            # The library's gains are tuned for the script's law: its altitude gains are
            # accelerations, the same whatever the mass.
            thrust_law=ThrustLaw.ACCELERATION,
        )

    def hover_speed(self) -> float:
        """Rotor speed at which the four rotors carry the weight, sqrt(m g / (4 b)) (rad/s)."""
        p = self.params
        return math.sqrt(p.mass * p.g / (4.0 * p.thrust_factor))

    def hover_thrust(self) -> float:
        """Thrust of each rotor in hover, m g / 4 (N)."""
        p = self.params
        return p.mass * p.g / 4.0

    def thrust_to_weight(self) -> float:
        """Thrust of the four rotors at the highest speed over the weight, 4 b w_max² / (m g)."""
        p = self.params
        return 4.0 * p.thrust_factor * self.number("actuator", "max_speed") ** 2 / (p.mass * p.g)


def _value(where: str, entry, sources: dict, vector: bool) -> Value:
    """One value table of a vehicle file, checked."""
    if not isinstance(entry, dict) or "value" not in entry or "source" not in entry:
        raise ValueError(f"{where}: must be a table with 'value' and 'source'")
    unknown = sorted(set(entry) - set(_VALUE_KEYS))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}")
    if entry["source"] not in sources:
        raise ValueError(f"{where}: source {entry['source']!r} is not in [sources]")
    raw = entry["value"]
    numbers = raw if vector else [raw]
    if (
        not isinstance(numbers, list)
        or (vector and len(numbers) != 3)
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in numbers)
        or not all(math.isfinite(x) and x >= 0.0 for x in numbers)
    ):
        shape = "three numbers >= 0" if vector else "a finite number >= 0"
        raise ValueError(f"{where}: value must be {shape}")
    value = tuple(float(x) for x in numbers) if vector else float(raw)
    return Value(value, **{k: str(entry[k]) for k in _VALUE_KEYS[1:] if k in entry})


def _sensor_values(where: str, document: dict, sources: dict) -> dict:
    """The value tables of a file's ``[sensors.*]`` sections, by dotted section name (each
    value, as every value of a vehicle file, a finite number >= 0, or three of them)."""
    found = {}

    def read(section: str, table, record: type) -> None:
        if not isinstance(table, dict):
            raise ValueError(f"{where}: [{section}] must be a table")
        numbers = _numbers_of(record)
        tables = {
            spec.name or f.name: declare.table_type(f)
            for f, spec in declare.declared(record)
            if spec.key["kind"] == "table"
        }
        for key in sorted(set(table) - set(numbers) - set(tables)):
            raise ValueError(f"{where}: [{section}] has no key {key!r}")
        values = {
            key: _value(
                f"{where}: {section}.{key}", entry, sources, numbers[key][1].key["kind"] == "vector"
            )
            for key, entry in table.items()
            if key in numbers
        }
        if values:
            found[section] = values
        for key, item in tables.items():
            if key in table:
                read(f"{section}.{key}", table[key], item)

    sensors = document.get("sensors", {})
    for key in sorted(set(sensors) - {key for key, _ in SENSORS}):
        raise ValueError(f"{where}: [sensors] has no sensor {key!r}")
    for key, record in SENSORS:
        if key in sensors:
            read(f"sensors.{key}", sensors[key], record)
    return found


def parse_vehicle(name: str, document: dict) -> Vehicle:
    """The vehicle a file's tables describe (``tomllib.loads`` of it).

    Raises
    ------
    ValueError
        If a section or key is missing or unknown, a value is not a number, a source is
        not cited, or the parameters are not physical; the message names the key.
    """
    where = f"vehicle {name!r}"
    for key in ("title", "frame", "sources"):
        if key not in document:
            raise ValueError(f"{where}: missing {key!r}")
    if document["frame"] not in FRAMES:
        raise ValueError(f"{where}: frame must be one of {', '.join(FRAMES)}")
    sources = {str(k): str(v) for k, v in document["sources"].items()}
    known = {"title", "frame", "note", "sources", "published", "sensors", *SECTIONS}
    unknown = sorted(set(document) - known)
    if unknown:
        raise ValueError(f"{where}: unknown table or key {unknown[0]!r}")
    values = {}
    for section, keys in SECTIONS.items():
        table = document.get(section, {})
        for key in sorted(set(table) - set(keys)):
            raise ValueError(f"{where}: [{section}] has no key {key!r}")
        for key in (k for k, required in keys.items() if required and k not in table):
            raise ValueError(f"{where}: [{section}] misses {key!r}")
        values[section] = {
            key: _value(f"{where}: {section}.{key}", entry, sources, section == "aerodynamics")
            for key, entry in table.items()
        }
    values["published"] = {
        key: _value(f"{where}: published.{key}", entry, sources, False)
        for key, entry in document.get("published", {}).items()
    }
    values.update(_sensor_values(where, document, sources))
    vehicle = Vehicle(
        name, str(document["title"]), document["frame"], str(document.get("note", "")),
        sources, values,
    )  # fmt: skip
    # Named as the file spells them (VehicleParams would check them too, by its own names).
    given = {key: entry.value for key, entry in values["vehicle"].items()}
    for key, value in given.items():
        if (reason := out_of_range(key, value)) is not None:
            raise ValueError(f"{where}: vehicle.{key} {reason}")
    if (reason := inertia_triangle(*(given[k] for k in INERTIA_FIELDS), "vehicle.")) is not None:
        raise ValueError(f"{where}: {reason}")
    vehicle.params  # noqa: B018 - checks them (positive, finite)
    if vehicle.number("actuator", "max_speed") <= vehicle.number("actuator", "min_speed"):
        raise ValueError(f"{where}: actuator.max_speed must exceed actuator.min_speed")
    if vehicle.hover_speed() >= vehicle.number("actuator", "max_speed"):
        raise ValueError(f"{where}: the rotors cannot carry the weight below actuator.max_speed")
    for key, _ in SENSORS:
        try:
            vehicle.sensor(key)  # checks each value against its declaration (range, shape)
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from None
    return vehicle


def _seed_vehicle(name: str) -> Vehicle:
    """One of the seed report's presets as a library entry (its numbers from the code)."""
    chosen = preset(name)
    table = "Table 1 of the seed report"
    cite = {
        "seed": '"Modeling and Simulation of a Quadcopter" (the seed report), Tables 1 and 2',
        "script": "The author's script, as shared/seed/script-facts.md records it",
    }
    vehicle = {
        f.name: Value(getattr(chosen.vehicle, f.name), "seed", table) for f in fields(VehicleParams)
    }
    if name == "script":
        vehicle["Iz"] = Value(chosen.vehicle.Iz, "script", "Iz = 1.3e-2 kg m² in the script")
    gains = {
        f.name: Value(getattr(chosen.gains, f.name), "seed", "Table 2 of the seed report")
        for f in fields(PDGains)
    }
    limit = "the script's motor limit (used with actuator.model = 'rotors')"
    actuator = {
        "min_speed": Value(0.0, "script", "no lower limit"),
        "max_speed": Value(SCRIPT_MAX_ROTOR_SPEED, "script", limit),
        "time_constant": Value(0.0, "script", "no motor lag"),
    }
    still = Value((0.0, 0.0, 0.0), "seed", "no drag")
    return Vehicle(
        name=name,
        title=f"the seed report's vehicle, preset {name!r}: {chosen.description}",
        frame="+",
        note="Flies with the ideal actuator (U1..U4 as commanded), as in the report.",
        sources=cite,
        values={
            "vehicle": vehicle,
            "actuator": actuator,
            "aerodynamics": {"linear_drag": still, "quadratic_drag": still},
            "gains": gains,
            "published": {},
        },
        ideal=True,
    )


@cache
def library() -> dict[str, Vehicle]:
    """Every vehicle by name: the seed's presets, then the files of ``vehicle_data/``."""
    vehicles = {name: _seed_vehicle(name) for name in PRESET_NAMES}
    folder = resources.files("quadsim.physics").joinpath(_DATA)
    for item in sorted(folder.iterdir(), key=lambda entry: entry.name):
        if item.name.endswith(".toml"):
            name = item.name.removesuffix(".toml")
            vehicles[name] = parse_vehicle(name, tomllib.loads(item.read_text("utf-8")))
    return vehicles


def _toml_string(text: str) -> str:
    """A TOML basic string of ``text`` (JSON's escapes are TOML's)."""
    return json.dumps(text, ensure_ascii=False)


def _toml_number(value) -> str:
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml_number(v) for v in value) + "]"
    return repr(float(value))


def vehicle_toml(vehicle: Vehicle, header: str = "") -> str:
    """The text of a vehicle file of ``vehicle`` (:func:`parse_vehicle` reads it back to an
    equal vehicle), with ``header`` as its opening comment lines."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"title = {_toml_string(vehicle.title)}", f"frame = {_toml_string(vehicle.frame)}"]
    if vehicle.note:
        lines.append(f"note = {_toml_string(vehicle.note)}")
    lines += ["", "[sources]"]
    lines += [f"{_toml_string(k)} = {_toml_string(v)}" for k, v in vehicle.sources.items()]
    for section, entries in vehicle.values.items():
        if not entries:
            continue
        lines += ["", f"[{section}]"]
        for key, entry in entries.items():
            fields_ = [
                f"value = {_toml_number(entry.value)}",
                f"source = {_toml_string(entry.source)}",
            ]
            texts = {name: getattr(entry, name) for name in ("published", "conversion", "note")}
            fields_ += [f"{name} = {_toml_string(text)}" for name, text in texts.items() if text]
            lines.append(f"{key} = {{ {', '.join(fields_)} }}")
    return "\n".join(lines) + "\n"


def read_vehicle_file(path: str | os.PathLike) -> Vehicle:
    """The vehicle of a file in the library's format (``quadsim identify`` writes one), named
    by the file's stem.

    Read again only when the file changes (its size and modification time): a sweep loads a
    scenario per flight.

    Raises
    ------
    ValueError
        In one line: a file that cannot be read or parsed, or what :func:`parse_vehicle`
        refuses, the file named.
    """
    path = Path(path)
    try:
        status = path.stat()
    except OSError as error:
        raise ValueError(f"{str(path)!r}: {error.strerror or error}") from None
    return _vehicle_file(str(path.resolve()), status.st_size, status.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _vehicle_file(path: str, size: int, mtime: int) -> Vehicle:
    """:func:`read_vehicle_file` of a resolved path at one size and modification time."""
    try:
        document = tomllib.loads(Path(path).read_text("utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"{path!r}: {error}") from None
    return parse_vehicle(Path(path).stem, document)


def vehicle(name: str) -> Vehicle:
    """The vehicle called ``name``.

    Raises
    ------
    ValueError
        If there is none; the message lists the names, nearest first.
    """
    vehicles = library()
    if name not in vehicles:
        from difflib import get_close_matches

        near = get_close_matches(name, vehicles, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ValueError(f"no vehicle {name!r}{hint}; vehicles: {', '.join(vehicles)}")
    return vehicles[name]
