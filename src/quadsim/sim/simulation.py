"""The library entry point for one flight: :func:`simulate`."""

from __future__ import annotations

import numpy as np

from quadsim.physics.params import Preset, preset
from quadsim.sim.flight_arrays import FlightArrays, build_result, kernel_arguments
from quadsim.sim.memory import check_flight_memory
from quadsim.sim.options import ModelOptions
from quadsim.sim.reference import simulate_reference
from quadsim.sim.result import (
    SimulationResult,
)
from quadsim.sim.scenario import StepScenario


def simulate(
    config: str | Preset = "script",
    scenario: StepScenario | None = None,
    options: ModelOptions | None = None,
    *,
    record_every: int = 1,
) -> SimulationResult:
    """Fly one quadcopter through a manoeuvre.

    The time loop runs in compiled code (:mod:`quadsim.engine.kernels`); its machine
    code is cached on disk after the first call.

    Parameters
    ----------
    config : str or Preset
        A preset name (``"script"`` or ``"report"``, see
        :func:`quadsim.physics.params.preset`) or a :class:`~quadsim.physics.params.Preset`
        with its own vehicle, gains and thrust law.
    scenario : StepScenario, optional
        What to fly; default the seed's combined manoeuvre,
        :meth:`StepScenario.seed`.
    options : ModelOptions, optional
        The model beyond the seed (body, integrator, actuator, drag, wind,
        sensors); default the seed's model.
    record_every : int
        Keep every this many samples from sample 0 in the result (default 1:
        all). Above 1 the step metrics of every sample are accumulated while
        flying (``result.accumulated``); a long flight then needs memory for
        n / record_every samples only. Not with the reference integrator.

    Returns
    -------
    SimulationResult
        Time histories, status and message. A flight whose state stops being
        finite, or whose Euler angles reach gimbal lock, stops there with
        ``status`` saying so.

    Raises
    ------
    FlightTooLargeError
        (a ValueError) Before anything is allocated, if the flight's arrays
        (:func:`flight_memory`) exceed :func:`memory_budget`.
    ValueError
        For arguments of the wrong type and flights the model cannot fly.

    Examples
    --------
    >>> import quadsim
    >>> result = quadsim.simulate("script")
    >>> float(result.t[-1]), result.status
    (10.0, 'success')
    """
    chosen = preset(config) if isinstance(config, str) else config
    if not isinstance(chosen, Preset):
        raise ValueError(f"config must be a preset name or a Preset, got {config!r}")
    flown = StepScenario.seed() if scenario is None else scenario
    if not isinstance(flown, StepScenario):
        raise ValueError(f"scenario must be a StepScenario, got {scenario!r}")
    model = ModelOptions() if options is None else options
    if not isinstance(model, ModelOptions):
        raise ValueError(f"options must be ModelOptions, got {options!r}")
    if isinstance(record_every, bool) or not isinstance(record_every, int | np.integer):
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    if record_every < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every!r}")
    record_every = int(record_every)
    if model.integrator == "reference" and record_every != 1:
        raise ValueError("record_every: the reference integrator logs every sample")
    check_flight_memory(flown, model, record_every)
    return fly_checked(chosen, flown, model, None, record_every=record_every)


def fly_checked(
    chosen: Preset,
    scenario: StepScenario,
    options: ModelOptions,
    arrays: FlightArrays | None,
    *,
    record_every: int = 1,
) -> SimulationResult:
    """:func:`simulate` of a flight whose arguments and memory are checked already.

    ``arrays``: the flight's :func:`~quadsim.sim.flight_arrays.flight_arrays`, built
    and checked (a loaded run's, :attr:`quadsim.sim.run_spec.RunSpec.flight`), or
    None to build them here. The reference integrator builds its own.
    """
    if options.integrator == "reference":
        return simulate_reference(chosen, scenario, options)
    call = kernel_arguments(chosen, scenario, options, record_every, arrays=arrays)
    return build_result(chosen, call, call.run())
