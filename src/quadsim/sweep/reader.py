"""Reading and checking a sweep spec, and an environment's domain randomisation.

:func:`load_sweep` checks a spec before anything runs, including the scenario
loader's own checks on the first flight and on the flights at every parameter's
extreme values, and returns a :class:`~quadsim.sweep.data.SweepSpec`;
:func:`randomisation` reads an environment's ``[random]`` parameters the same way.
The spec's declared keys (:data:`~quadsim.sweep.data.SWEEP_SPEC`) are read by the
scenario files' table reader (:class:`~quadsim.io.table_reader.FileTable`); the
parameter paths of ``[grid]`` and ``[random]`` (open tables), their ranges and
distributions, by :class:`_Reader`'s own code, whose messages name the path.
Every error is one line naming the file and the key.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from quadsim._jit import layout
from quadsim.io import scenario_file as sf
from quadsim.io import schema, sweep_paths
from quadsim.io.scenario_file import RunSpec, run_spec_from_dict
from quadsim.io.table_reader import FileTable, ScenarioFileError, describe, suggest
from quadsim.io.toml_input import read_toml
from quadsim.sim.batch import precision_refused
from quadsim.sweep import data as data_module
from quadsim.sweep.data import (
    DEFAULT_SEED,
    DISTRIBUTIONS,
    INTEGER_RANGE_LIMIT,
    LINSPACE_KEYS,
    MAX_FLIGHTS,
    MAX_GRID_VALUES,
    NORMAL_SPAN,
    PATH,
    RANDOM_PARAMETER_KEYS,
    RANDOM_SETTINGS,
    SEED_LIMIT,
    SPEC_KEYS,
    TABLE_LAYOUT_VERSION,
    GridAxis,
    RandomParameter,
    SweepSpec,
    SweepSpecError,
    path_tokens,
)
from quadsim.sweep.draws import (
    checked_flight,
    draw,
    flight_overrides,
    flight_values,
    value_range,
)

#: Flights drawn at once when scanning a whole sweep for extremes.
_SCAN_BLOCK = 1 << 16


# --- The scenario schema, as paths (quadsim.io.sweep_paths) -----------------------
#: An array of tables (``[[wind.gust]]``) in :func:`scenario_schema`: an index, then these keys.
_Tables = sweep_paths.TablesNode


def scenario_schema() -> dict:
    """The scenario file's sweepable tables and keys (:mod:`quadsim.io.schema`), as nested dicts.

    A value of None is a key holding a value; a dict is a table; a ``_Tables``
    is an array of tables. Derived from the schema the loader reads, so a key it
    gains is sweepable at once; ``name``, ``description`` and ``[output]`` are
    left out, as they change no flight.
    """
    return sweep_paths.sweep_tree()


def schema_paths(tree: dict | None = None, prefix: str = "") -> list[str]:
    """Every parameter path of ``tree`` (default: the schema's; arrays of tables with ``[0]``)."""
    if tree is None:
        return sweep_paths.sweep_paths()
    paths = []
    for name, child in tree.items():
        path = f"{prefix}{name}"
        if isinstance(child, _Tables):
            paths.extend(schema_paths(child, f"{path}[0]."))
        elif isinstance(child, dict):
            paths.extend(schema_paths(child, f"{path}."))
        else:
            paths.append(path)
    return paths


def _defaults(run: RunSpec) -> dict:
    """Values of keys a base scenario may omit, read from its RunSpec (what it flies).

    Used for a relative draw and to sweep one element of an omitted vector;
    any other omitted key must be written in the base scenario to be used so.
    """
    vehicle, gains = run.preset.vehicle, run.preset.gains
    scenario, options = run.scenario, run.options
    state = list(scenario.initial_state)
    values = {f"vehicle.{f}": getattr(vehicle, f) for f in layout.PARAM_FIELDS}
    values |= {f"controller.gains.{f}": getattr(gains, f) for f in layout.GAIN_FIELDS}
    values |= {
        "initial.position": state[layout.X : layout.Z + 1],
        "initial.velocity": state[layout.VX : layout.VZ + 1],
        "initial.euler": state[layout.PHI : layout.PSI + 1],
        "initial.body_rates": state[layout.P : layout.R + 1],
        "simulation.duration": scenario.duration,
        "simulation.dt": scenario.dt,
        "setpoints.step_time": scenario.step_time,
        "wind.constant": list(options.wind.constant),
    }
    values |= {
        f"setpoints.{channel}": amplitude
        for channel, amplitude in zip(schema.SETPOINT_CHANNELS, scenario.amplitudes, strict=True)
    }
    values |= {
        f"aerodynamics.{name}": list(getattr(options.aerodynamics, name))
        for name in schema.AERODYNAMICS.names
    }
    return values


# --- Reading and checking a spec -------------------------------------------------
def load_sweep(path, scenario=None) -> SweepSpec:
    """Read and check a sweep spec; nothing is flown or written.

    Parameters
    ----------
    path : path-like
        The TOML spec (``docs/sweeps.md``).
    scenario : path-like, optional
        The base scenario file to read instead of the one the spec's
        ``scenario`` key names: a sweep's folder holds copies of both
        (``spec.toml``, ``scenario.toml``), and the copied key still names the
        file relative to where the spec was.

    Returns
    -------
    SweepSpec

    Raises
    ------
    SweepSpecError
        One line, ``<file>: <key>: <reason>``, for anything the sweep could not
        run: an unknown key or parameter path (with the closest one suggested),
        a bad value or bound, an unreadable base scenario, or a parameter value
        the scenario loader refuses at the first flight or at an extreme.
    """
    source = str(path)
    data = _read_toml(Path(path), source, None)
    if scenario is not None:
        # _Reader joins the key to the spec's folder; an absolute path stays itself.
        data["scenario"] = str(Path(scenario).absolute())
    return _Reader(source, Path(path)).spec(data)


def randomisation(entries, base: dict, source: str, table: str) -> SweepSpec:
    """Check the domain randomisation of an environment: ``[random]`` parameters without
    ``samples`` and ``seed``, drawn anew for every episode (:mod:`quadsim.envs`).

    Each parameter's distribution is read as a sweep's ``[random]`` table reads
    it, and checked the same way: with the scenario loader, at the first draw
    and at each parameter's extremes, the others at their base values. A
    normal draw has no extremes: the environment keeps it within
    :data:`NORMAL_SPAN` standard deviations, and those ends are checked.

    Parameters
    ----------
    entries : dict
        Parameter path to distribution, e.g.
        ``{"vehicle.mass": {"uniform": [-0.2, 0.2], "relative": True}}``.
    base : dict
        The environment's scenario document.
    source, table : str
        How messages name the environment and the keyword (``<source>: <table>."path": ...``).

    Returns
    -------
    SweepSpec
        A spec of one flight whose :attr:`~SweepSpec.random` are the parameters
        and whose :attr:`~SweepSpec.base` is ``base`` with the omitted vectors
        that the paths index written out.

    Raises
    ------
    SweepSpecError
        As :func:`load_sweep` does, naming ``table`` and the path.
    """
    if not isinstance(entries, dict):
        raise SweepSpecError(source, table, f"must be a dict of parameter paths to "
                             f"distributions, got {describe(entries)}")  # fmt: skip
    for setting in RANDOM_SETTINGS:
        if setting in entries:
            raise SweepSpecError(
                source, f"{table}.{setting}", "belongs to sweep specs: an environment draws "
                "every episode's values from the generator its reset seeds",
            )  # fmt: skip
    reader = _Reader(source, Path(source), random_table=table, normal_span=NORMAL_SPAN)
    base_run = run_spec_from_dict(base, source=source, name=table)
    prepared = copy.deepcopy(base)
    parameters = reader.parameters(entries, base, _defaults(base_run), prepared)
    reader._check_overlaps([], parameters)
    spec = SweepSpec(
        name=table, description="", source=source, scenario_source=source, base=prepared,
        chunk_size=1, precision="float64", grid=(), random=tuple(parameters), samples=1,
        seed=DEFAULT_SEED,
        figures=False, heatmap=None, digest="",
    )  # fmt: skip
    reader._check_flights(spec)
    return spec


def _read_toml(path: Path, source: str, key: str | None) -> dict:
    """The parsed file ``path`` (:func:`quadsim.io.toml_input.read_toml`), or a SweepSpecError
    about ``key`` of ``source`` (None: the spec itself) naming ``path``."""
    where = f"{path}: " if key else ""
    what = "a scenario file" if key else "a sweep spec"
    return read_toml(path, lambda reason: SweepSpecError(source, key, f"{where}{reason}"), what)


def _plugin_digest(scenario_source: str, base: dict) -> str | None:
    """SHA-256 of the base scenario's ``[controller] plugin`` file (read already by the
    scenario's loader, which registered it), or None when it names none."""
    controller = base.get("controller")
    if not isinstance(controller, dict) or not isinstance(controller.get("plugin"), str):
        return None
    return hashlib.sha256(
        (Path(scenario_source).parent / controller["plugin"]).read_bytes()
    ).hexdigest()


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _folder_name(name) -> bool:
    """True for a string usable as one folder name (the default output is out/sweeps/<name>)."""
    return (
        isinstance(name, str)
        and name not in ("", ".", "..")
        and not any(c in name for c in "/\\\0")
    )


def _quoted_key(table: str, path: str) -> str:
    return f'{table}."{path}"'


_ABSENT = object()


def _not_finite(value) -> str | None:
    """Why the number ``value`` cannot be a float value of a sweep, or None if it can."""
    if isinstance(value, int):
        # tomllib reads integers of any size; beyond the float range they have no float.
        return None if abs(value) <= sys.float_info.max else "beyond the float range"
    return None if math.isfinite(value) else "NaN and infinities are not allowed"


class _Reader:
    """Checks one spec file; every error names the file and the key."""

    def __init__(self, source: str, path: Path, random_table: str = "random",
                 normal_span: float | None = None):  # fmt: skip
        self.source = source
        self.path = path
        self.schema = scenario_schema()
        #: The table of the random parameters, as messages name it.
        self.random_table = random_table
        #: Normal draws checked within mean +- normal_span std (None: the values drawn).
        self.normal_span = normal_span

    def error(self, key: str | None, reason: str) -> SweepSpecError:
        return SweepSpecError(self.source, key, reason)

    def spec(self, data: dict) -> SweepSpec:
        scenario_keys = [k for k in data if k in schema.scenario().names and k not in SPEC_KEYS]
        if scenario_keys and "scenario" not in data:
            raise self.error(
                scenario_keys[0],
                "a key of scenario files, not of sweep specs: this file looks like a scenario "
                "(docs/scenarios.md), which `quadsim run` flies; a sweep spec names its base "
                f'scenario with scenario = "{self.path.name}"',
            )
        # The declared keys, read as scenario files' are; looked up at each read, so that a
        # key added to the declaration is read (tests/test_sweep_keys.py).
        root = FileTable(self.source, data, "", data_module.SWEEP_SPEC, error=SweepSpecError,
                         elsewhere=False)  # fmt: skip
        values = root.values(name=self.path.stem)
        name, description, chunk_size = values["name"], values["description"], values["chunk_size"]
        if not _folder_name(name):
            raise self.error("name", f"must be usable as a folder name, got {describe(name)}")
        plots = root.table("plots").values()
        figures, heatmap = plots["figures"], plots["heatmap"]

        scenario_source, base = self._base(values["scenario"])
        try:
            base_run = run_spec_from_dict(base, source=scenario_source, name=name)
        except ScenarioFileError as error:
            raise self.error("scenario", str(error)) from None
        # The base scenario's model itself (its arrays as the loader built them).
        refused = precision_refused(values["precision"], base_run.flight)
        if refused is not None:
            raise self.error("precision", refused)
        # Again: the base's [controller] plugin may have registered its controller's table.
        self.schema = scenario_schema()
        defaults = _defaults(base_run)
        prepared = copy.deepcopy(base)

        grid = self._grid(root.table("grid"), base, defaults, prepared)
        random, samples, seed = self._random(
            root.table("random") if "random" in root else None, base, defaults, prepared
        )
        self._check_overlaps(grid, random)
        if not grid and not random:
            raise self.error("grid", "nothing to sweep: give a [grid] or a [random] table")
        flights = math.prod(len(axis.values) for axis in grid) * samples
        if flights > MAX_FLIGHTS:
            raise self.error(
                "grid" if grid else "random.samples",
                f"{flights} flights is more than {MAX_FLIGHTS}; split the sweep",
            )

        identity = {"layout": TABLE_LAYOUT_VERSION, "sweep": data, "scenario": base}
        plugin = _plugin_digest(scenario_source, base)
        if plugin is not None:
            # The law flown is the plugin's code: a resume after it changed would mix laws.
            identity["plugin"] = plugin
        digest = hashlib.sha256(
            json.dumps(identity, sort_keys=True, default=str).encode()
        ).hexdigest()
        spec = SweepSpec(
            name=name, description=description, source=self.source,
            scenario_source=scenario_source, base=prepared, chunk_size=chunk_size,
            precision=values["precision"], grid=tuple(grid), random=tuple(random),
            samples=samples, seed=seed, figures=figures, heatmap=heatmap, digest=digest,
        )  # fmt: skip
        self._check_flights(spec)
        return spec

    # --- top-level pieces
    def _base(self, relative: str) -> tuple[str, dict]:
        """The base scenario file the key ``scenario`` names, and its parsed content."""
        if not relative:
            raise self.error("scenario", f"must be a file name, got {describe(relative)}")
        path = self.path.parent / relative
        base = _read_toml(path, self.source, "scenario")
        marks = [key for key in sf.SWEEP_SPEC_ONLY_KEYS if key in base]
        if marks:
            raise self.error(
                "scenario", f"{path}: is a sweep spec (it has {marks[0]!r}), not a scenario file"
            )
        return str(path), base

    # --- paths
    def _walk(self, key: str, path: str, base: dict, defaults: dict):
        """Check ``path`` against the schema and the base; return its base value or _ABSENT."""
        if not isinstance(path, str) or not PATH.fullmatch(path):
            raise self.error(
                key, "not a parameter path: dotted keys of the scenario with optional [i] indices"
            )
        segments = [
            (name, [int(i) for i in re.findall(r"\[(\d+)\]", segment)])
            for segment in path.split(".")
            for name in [segment.split("[")[0]]
        ]
        schema, value, walked = self.schema, base, ""
        for number, (name, indices) in enumerate(segments):
            last = number == len(segments) - 1
            if schema is None or name not in schema:
                if name in ("name", "description", "output") and number == 0:
                    raise self.error(key, f"{name!r} changes no flight; it cannot be swept")
                raise self.error(
                    key,
                    "unknown parameter path"
                    + (suggest(path, schema_paths()) or " (see docs/scenarios.md)"),
                )
            child = schema[name]
            walked = f"{walked}.{name}" if walked else name
            value = value.get(name, _ABSENT) if isinstance(value, dict) else _ABSENT
            if isinstance(child, _Tables):
                if len(indices) != 1:
                    raise self.error(
                        key, f"{walked} is an array of tables: give one index, e.g. {walked}[0]"
                    )
                count = len(value) if isinstance(value, list) else 0
                if indices[0] >= count:
                    raise self.error(
                        key,
                        f"the base scenario has {count} [[{walked}]] table(s); "
                        f"{walked}[{indices[0]}] must be written there to be swept",
                    )
                value = value[indices[0]]
                walked = f"{walked}[{indices[0]}]"
                schema = child
            elif isinstance(child, dict):
                if indices:
                    raise self.error(key, f"{walked} is a table, not a vector")
                if last:
                    raise self.error(
                        key, f"{walked} is a table; give one of its keys: {', '.join(child)}"
                    )
                schema = child
            else:
                if not last:
                    raise self.error(key, f"{walked} holds a value, not a table")
                if walked.startswith("setpoints.") and "setpoints" not in base:
                    raise self.error(
                        key,
                        "the base scenario has no [setpoints] table, so it flies the seed's "
                        "four steps; write [setpoints] there to sweep its keys",
                    )
                if value is _ABSENT and walked in defaults:
                    value = copy.deepcopy(defaults[walked])
                if not indices:
                    if isinstance(value, list):
                        raise self.error(
                            key, f"{walked} is a vector; sweep its elements, e.g. {walked}[0]"
                        )
                    return value
                if value is _ABSENT:
                    raise self.error(
                        key,
                        f"{walked} is not in the base scenario; write it there in full "
                        "to sweep one of its elements",
                    )
                for index in indices:
                    if not isinstance(value, list) or index >= len(value):
                        size = len(value) if isinstance(value, list) else 0
                        raise self.error(key, f"index {index} out of range ({size} entries)")
                    value = value[index]
                if isinstance(value, list):
                    raise self.error(key, "names a vector; add an index for one element")
                return value
        raise AssertionError("unreachable")  # pragma: no cover

    def _materialise(self, path: str, base: dict, defaults: dict, prepared: dict) -> None:
        """Write out the omitted vector an indexed path sweeps an element of."""
        tokens = path_tokens(path)
        if not isinstance(tokens[-1], int):
            return
        names = [t for t in tokens if isinstance(t, str)]
        leaf = ".".join(names)
        node = base
        for name in names:
            node = node.get(name, _ABSENT) if isinstance(node, dict) else _ABSENT
        if node is _ABSENT and leaf in defaults:
            target = prepared
            for name in names[:-1]:
                target = target.setdefault(name, {})
            target.setdefault(names[-1], list(defaults[leaf]))

    def _flatten(self, table: dict, leaf_value, prefix: str = "") -> list[tuple[str, object]]:
        """Keys of [grid] or [random] as paths; unquoted dotted keys arrive as nested tables."""
        items = []
        for name, value in table.items():
            path = f"{prefix}{name}"
            if isinstance(value, dict) and not leaf_value(value) and self._is_table(path):
                items.extend(self._flatten(value, leaf_value, f"{path}."))
            else:
                items.append((path, value))
        return items

    def _is_table(self, path: str) -> bool:
        node = self.schema
        for name in path.split("."):
            if not isinstance(node, dict) or name not in node or node[name] is None:
                return False
            node = node[name]
        return not isinstance(node, _Tables)

    # --- [grid]
    def _grid(self, table: FileTable, base, defaults, prepared) -> list[GridAxis]:
        axes = []
        points = 1
        # [grid] declares no key of its own: each is a parameter path.
        for path, value in self._flatten(table.data, lambda v: any(k in v for k in LINSPACE_KEYS)):
            key = _quoted_key("grid", path)
            self._walk(key, path, base, defaults)
            self._materialise(path, base, defaults, prepared)
            axes.append(self._axis(key, path, value))
            # Checked axis by axis, so that no later axis is built for a grid already too big.
            points *= len(axes[-1].values)
            if points > MAX_FLIGHTS:
                raise self.error(
                    key, f"the grid has {points} points up to here, more than the "
                    f"{MAX_FLIGHTS} flights a sweep may have; split the sweep",
                )  # fmt: skip
        return axes

    def _axis(self, key: str, path: str, value) -> GridAxis:
        if isinstance(value, dict):
            for name in value:
                if name not in LINSPACE_KEYS:
                    raise self.error(
                        key, f"unknown key {name!r} in a range" + suggest(name, LINSPACE_KEYS)
                    )
            for name in LINSPACE_KEYS:
                if name not in value:
                    raise self.error(key, f"a range needs start, stop and num; {name} is missing")
            start, stop, num = (value[name] for name in LINSPACE_KEYS)
            for name, number in (("start", start), ("stop", stop)):
                if not _is_number(number) or _not_finite(number):
                    raise self.error(key, f"{name} must be a finite number, got {describe(number)}")
            # Floats: numpy makes an object array of an integer beyond 64 bits.
            start, stop = float(start), float(stop)
            if not _is_integer(num) or num < 1:
                raise self.error(key, f"num must be an integer >= 1, got {describe(num)}")
            if num > MAX_GRID_VALUES:
                raise self.error(
                    key, f"num = {describe(num)} is more than the {MAX_GRID_VALUES} values "
                    "an axis may have",
                )  # fmt: skip
            values = tuple(float(v) for v in np.linspace(start, stop, num))
            return GridAxis(path, values, "float")
        if not isinstance(value, list):
            raise self.error(
                key, f"must be a list of values or {{ start, stop, num }}, got {describe(value)}"
            )
        if not value:
            raise self.error(key, "empty list: give at least one value")
        if all(isinstance(v, bool) for v in value):
            kind = "bool"
        elif all(_is_integer(v) for v in value):
            kind = "int"
            if not all(-SEED_LIMIT <= v < SEED_LIMIT for v in value):
                raise self.error(key, "integers must lie in [-2^63, 2^63)")
        elif all(_is_number(v) for v in value):
            kind = "float"
            for i, v in enumerate(value):
                if reason := _not_finite(v):
                    raise self.error(key, f"value [{i}] is {describe(v)}: {reason}")
            value = [float(v) for v in value]
        elif all(isinstance(v, str) for v in value):
            kind = "str"
        else:
            raise self.error(
                key,
                "values must all be numbers, all strings or all booleans "
                "(sweep a vector element by element, e.g. initial.position[2])",
            )
        return GridAxis(path, tuple(value), kind)

    # --- [random]
    def _random(self, table: FileTable | None, base, defaults, prepared):
        if table is None:
            return [], 1, DEFAULT_SEED
        samples = table.data.get("samples")
        if _is_integer(samples) and samples > MAX_FLIGHTS:
            # Its declared upper end is the sweep's flights limit: said as such.
            raise table.error(
                "samples",
                f"{describe(samples)} is more than the {MAX_FLIGHTS} flights a sweep may have",
            )
        settings = table.values()
        samples, seed = settings["samples"], settings["seed"]
        # The keys [random] does not declare are the parameter paths.
        entries = {k: v for k, v in table.data.items() if k not in RANDOM_SETTINGS}
        return self.parameters(entries, base, defaults, prepared), samples, seed

    def parameters(self, entries, base, defaults, prepared) -> list[RandomParameter]:
        """The random parameters of ``entries`` (paths to distributions), checked against the
        base scenario; omitted vectors they index are written out in ``prepared``."""
        name = self.random_table
        parameters = []
        for path, value in self._flatten(
            entries, lambda v: any(k in v for k in RANDOM_PARAMETER_KEYS)
        ):
            key = _quoted_key(name, path)
            if "." not in path and not isinstance(value, dict):
                raise self.error(
                    f"{name}.{path}", f"unknown key in [{name}]" + (
                        suggest(path, RANDOM_SETTINGS) if name == "random" else "")
                )  # fmt: skip
            base_value = self._walk(key, path, base, defaults)
            self._materialise(path, base, defaults, prepared)
            parameters.append(self._parameter(key, path, value, base_value))
        if not parameters:
            raise self.error(name, "no parameter to draw: add e.g. \"vehicle.mass\" = "
                             "{ uniform = [-0.1, 0.1], relative = true }")  # fmt: skip
        return parameters

    def _parameter(self, key: str, path: str, value, base_value) -> RandomParameter:
        if not isinstance(value, dict):
            raise self.error(
                key, f"must be a table such as {{ uniform = [low, high] }}, got {describe(value)}"
            )
        choices = ", ".join(DISTRIBUTIONS)
        for name in value:
            if name not in RANDOM_PARAMETER_KEYS:
                raise self.error(
                    key,
                    f"unknown distribution {name!r}"
                    + (suggest(name, RANDOM_PARAMETER_KEYS) or f"; one of {choices}"),
                )
        given = [name for name in DISTRIBUTIONS if name in value]
        if len(given) != 1:
            raise self.error(key, f"give exactly one distribution of {choices}, got {len(given)}")
        distribution = given[0]
        bounds = value[distribution]
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise self.error(key, f"{distribution} must be an array of two numbers")
        low, high = bounds
        check = _is_integer if distribution == "integers" else _is_number
        names = ("mean", "std") if distribution == "normal" else ("low", "high")
        for name, v in zip(names, bounds, strict=True):
            if not check(v):
                kind = "an integer" if distribution == "integers" else "a number"
                raise self.error(
                    key, f"{distribution} = [{', '.join(names)}]: {name} must be {kind}, "
                    f"got {describe(v)}",
                )  # fmt: skip
            # Integer draws are checked against their own range below.
            if distribution != "integers" and (reason := _not_finite(v)):
                raise self.error(
                    key, f"{distribution} = [{', '.join(names)}]: {name} is {describe(v)}: "
                    f"{reason}",
                )  # fmt: skip
        if distribution == "normal":
            if high < 0:
                raise self.error(key, f"normal = [mean, std]: std must be >= 0, got {high!r}")
        elif low > high:
            raise self.error(key, f"{distribution} = [low, high]: low {low!r} > high {high!r}")
        if distribution == "integers":
            if low < -SEED_LIMIT or high >= SEED_LIMIT:
                raise self.error(key, "integers bounds must lie in [-2^63, 2^63)")
            if high - low >= INTEGER_RANGE_LIMIT:
                raise self.error(key, "integers range must be narrower than 2^53")
        else:
            low, high = float(low), float(high)
            # high - low beyond the float range would draw infinities and NaN (inf * 0). Normal
            # draws beyond it are found by the scan of the values drawn (_extremes).
            if distribution == "uniform" and not math.isfinite(high - low):
                raise self.error(
                    key, f"uniform = [{low!r}, {high!r}]: high - low is beyond the float range"
                )
        relative = value.get("relative", False)
        if not isinstance(relative, bool):
            raise self.error(key, f"relative must be true or false, got {describe(relative)}")
        base = None
        if relative:
            if distribution == "integers":
                raise self.error(key, "relative is for uniform and normal draws, not integers")
            if base_value is _ABSENT:
                raise self.error(
                    key,
                    f"relative: {path} is not in the base scenario and has no default to read; "
                    "write its value there",
                )
            if not _is_number(base_value):
                raise self.error(
                    key, f"relative needs a numeric base value; {path} is {describe(base_value)}"
                )
            if base_value == 0:
                raise self.error(
                    key, "relative to a base value of 0 is always 0; give absolute bounds"
                )
            base = float(base_value)
        digest = hashlib.sha256(path.encode()).digest()
        return RandomParameter(
            path, distribution, (low, high), relative, base, int.from_bytes(digest[:8], "little")
        )

    def _check_overlaps(self, grid, random) -> None:
        seen = []
        tables = [("grid", a.path) for a in grid] + [(self.random_table, p.path) for p in random]
        for table, path in tables:
            tokens = path_tokens(path)
            for other_table, other in seen:
                short = min(len(tokens), len(other))
                if tokens[:short] == other[:short]:
                    where = "both [grid] and [random]" if table != other_table else f"[{table}]"
                    raise self.error(
                        _quoted_key(table, path), f"sets the same value as another key in {where}"
                    )
            seen.append((table, tokens))

    # --- the flights themselves
    def _check_flights(self, spec: SweepSpec) -> None:
        """Build the first flight and every parameter's extremes with the scenario loader."""
        first = flight_overrides(spec, flight_values(spec, 0, 1), 0)
        keys = {a.path: _quoted_key("grid", a.path) for a in spec.grid}
        keys |= {p.path: _quoted_key(self.random_table, p.path) for p in spec.random}
        problem = self._try(spec, first)
        if problem is not None:
            for path, value in first.items():
                alone = self._try(spec, {path: value})
                if alone is not None:
                    raise self.error(keys[path], f"first value {describe(value)}: {alone}")
            raise self.error(keys[spec.parameters[0]], f"the first flight: {problem}")
        for path, label, value in self._extremes(spec):
            problem = self._try(spec, {**first, path: value})
            if problem is not None:
                raise self.error(keys[path], f"{label} {describe(value)}: {problem}")

    @staticmethod
    def _try(spec: SweepSpec, overrides: dict) -> str | None:
        try:
            _, arrays = checked_flight(spec, overrides, 0)
        except ScenarioFileError as error:
            return str(error)
        return precision_refused(spec.precision, arrays)

    def _extremes(self, spec: SweepSpec):
        """(path, label, value) of the lowest and highest value each parameter takes."""
        for axis in spec.grid:
            if axis.kind in ("float", "int"):
                yield axis.path, "lowest value", min(axis.values)
                yield axis.path, "highest value", max(axis.values)
            else:
                for value in dict.fromkeys(axis.values):
                    yield axis.path, "value", value
        for parameter in spec.random:
            if parameter.distribution == "normal" and self.normal_span is None:
                # Unbounded: scan the values the sweep will really draw.
                low, high = math.inf, -math.inf
                for start in range(0, spec.n_flights, _SCAN_BLOCK):
                    values = draw(
                        parameter, spec.seed, start, min(start + _SCAN_BLOCK, spec.n_flights)
                    )
                    low, high = min(low, float(values.min())), max(high, float(values.max()))
                yield parameter.path, "lowest value drawn", low
                yield parameter.path, "highest value drawn", high
                continue
            low, high = value_range(parameter, self.normal_span)
            cast = int if parameter.distribution == "integers" else float
            yield parameter.path, "lowest value", cast(low)
            yield parameter.path, "highest value", cast(high)
