"""Flying a scenario on another vehicle (``quadsim run --vehicle``).

:func:`without_vehicle` gives the document with what it says about its vehicle
(:data:`VEHICLE_KEYS`) left out, so that the new vehicle's values apply;
:func:`carried_over` scales the controllers and open-loop inputs written for the old
vehicle to the new one, so that they fly the same closed loop (docs/vehicles.md).
"""

from __future__ import annotations

import dataclasses

from quadsim._jit import layout
from quadsim.control import registry
from quadsim.physics import vehicles
from quadsim.physics.params import Preset, VehicleParams
from quadsim.sim.options import ModelOptions
from quadsim.sim.run_spec import RunSpec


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


def without_vehicle(data: dict, vehicle: str) -> dict:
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


def ratios(old: VehicleParams, new: VehicleParams) -> tuple:
    """(mass, (Ix, Iy, Iz)): vehicle ``new``'s over vehicle ``old``'s."""
    return new.mass / old.mass, (new.Ix / old.Ix, new.Iy / old.Iy, new.Iz / old.Iz)


def carried_over(written: RunSpec, flown: Preset, options: ModelOptions) -> ModelOptions:
    """``options`` with the controllers, the controller's mass and the open-loop inputs of
    ``written`` scaled from its vehicle to ``flown``'s: ``config.scaled`` of every
    controller (:mod:`quadsim.control.config`), the assumed mass times the mass ratio,
    open-loop forces and torques times the mass and inertia ratios, rotor speeds times
    the ratio of the hover speeds."""
    mass, inertia = ratios(written.preset.vehicle, flown.vehicle)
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
