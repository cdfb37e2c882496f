"""The pre-flight checks of a scenario file: what the compiled loop would refuse, refused first.

The number of samples before anything is allocated, a start on the ground moving
down, the flight's memory against the budget, and the flight's arrays
(:func:`quadsim.sim.flight_arrays.flight_arrays`), which :func:`check_flight` builds
and returns so that the flight is flown as checked.
"""

from __future__ import annotations

import importlib.util
import math
from typing import TYPE_CHECKING

from quadsim._jit import layout
from quadsim.io.table_reader import FileTable, ScenarioFileError, blame
from quadsim.physics import mixer
from quadsim.physics.params import Preset
from quadsim.sim.options import ModelOptions
from quadsim.sim.scenario import StepScenario

if TYPE_CHECKING:  # the kernels need numba, which reading a file alone does not
    from quadsim.sim.flight_arrays import FlightArrays

#: Most samples (time steps, ``duration / dt + 1``) in one flight: beyond, a typo in
#: ``dt`` or ``duration`` is likelier than a plan (10^9 steps take minutes to fly).
MAX_SAMPLES = 10**9


def check_samples(simulation: FileTable, duration: float, dt: float) -> None:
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


def check_ground_start(root: FileTable, scenario: StepScenario, options: ModelOptions) -> None:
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


def check_flight(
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
        raise blame(source, str(error), "simulation") from None
