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

The work is shared by the modules of :mod:`quadsim.io`: :mod:`~quadsim.io.table_reader`
reads each table against its schema, :mod:`~quadsim.io.translate` turns the tables into
the library's objects, :mod:`~quadsim.io.vehicle_swap` flies a file on another vehicle
and :mod:`~quadsim.io.checks` makes the compiled loop's checks before it flies; this
module holds the entry points, the cross-key rules of the controller and the plugin.

What ``quadsim run`` then writes and prints is :mod:`quadsim.report.run_outputs`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from quadsim.control import registry
from quadsim.io import schema
from quadsim.io.checks import check_flight, check_ground_start
from quadsim.io.table_reader import FileTable, ScenarioFileError, describe
from quadsim.io.toml_input import read_toml
from quadsim.io.translate import read_options, read_preset, read_scenario
from quadsim.io.vehicle_swap import carried_over, without_vehicle
from quadsim.sim.options import ModelOptions
from quadsim.sim.run_spec import RunSpec

if TYPE_CHECKING:  # the kernels need numba, which reading a file alone does not
    from quadsim.sim.flight_arrays import FlightArrays


#: Root keys of a sweep spec that no scenario file has: a file with one is a sweep spec.
SWEEP_SPEC_ONLY_KEYS = ("scenario", "chunk_size", "grid", "random", "plots")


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
        table, the rotors' limits, lag and inertia
        (:data:`~quadsim.io.vehicle_swap.VEHICLE_KEYS`), the drag coefficients (to a
        library vehicle's) and the seed PD's gains. The controllers' configurations,
        the mass the controller assumes and the open-loop inputs are carried over,
        scaled by the ratios of the masses and moments of inertia
        (:func:`~quadsim.io.vehicle_swap.carried_over`), so that they fly the same closed loop.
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


def _run_spec(
    source: str, stem: str, data: dict, batch: bool = False, other: str | None = None
) -> tuple[RunSpec, FlightArrays]:
    """Translate the parsed file ``data`` into a :class:`RunSpec`, checking every key;
    also the flight arrays that the last check built. ``other``: fly it on that vehicle,
    the ``vehicle`` of :func:`run_spec_from_dict`."""
    written = None
    if other is not None:
        written = _run_spec(source, stem, data, batch)[0]
        data = without_vehicle(data, other)
    _load_plugin(source, data)
    root = FileTable(source, data, "", schema.SCENARIO)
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
    chosen = read_preset(source, vehicle, controller)
    scenario = read_scenario(source, root, not record.setpoint_steps)
    options = read_options(source, root, vehicle, controller, controller_type, defaults)
    if written is not None:
        options = carried_over(written, chosen, options)
    output = root.table("output")
    figures = output.get("figures")
    record_every = output.get("record_every")
    if record_every > 1 and options.integrator == "reference":
        raise output.error("record_every", "the reference integrator logs every sample")
    check_ground_start(root, scenario, options)
    arrays = check_flight(source, chosen, scenario, options, record_every, batch=batch)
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


def _or(names: tuple[str, ...]) -> str:
    """'a', 'b' or 'c': controller names for a message."""
    quoted = [repr(name) for name in names]
    return quoted[0] if len(quoted) == 1 else f"{', '.join(quoted[:-1])} or {quoted[-1]}"
