"""The library entry point for one flight: :func:`simulate`."""

from __future__ import annotations

import numpy as np

from . import layout
from .kernels import fly_seed_pd
from .mixer import mixer_inverse, plus_mixer
from .params import Preset, preset
from .result import (
    STATUS_NONFINITE,
    STATUS_SUCCESS,
    SimulationResult,
    find_motor_infeasibility,
)
from .scenario import StepScenario


def _failure_message(t_fail: float, bad_index: int) -> str:
    if bad_index >= layout.N_STATE + layout.N_INPUT:
        what = f"squared speed of rotor {bad_index - layout.N_STATE - layout.N_INPUT + 1}"
    elif bad_index >= layout.N_STATE:
        what = f"input {layout.INPUT_NAMES[bad_index - layout.N_STATE]}"
    else:
        what = f"state {layout.STATE_NAMES[bad_index]}"
    return f"{what} became non-finite at t = {t_fail:.6g} s; the flight stopped there"


def simulate(
    config: str | Preset = "script", scenario: StepScenario | None = None
) -> SimulationResult:
    """Fly one PD-controlled quadcopter through a step manoeuvre.

    The time loop runs in compiled code (:func:`quadsim.kernels.fly_seed_pd`);
    its machine code is cached on disk after the first call.

    Parameters
    ----------
    config : str or Preset
        A preset name (``"script"`` or ``"report"``, see
        :func:`quadsim.params.preset`) or a :class:`~quadsim.params.Preset`
        with its own vehicle, gains and thrust law.
    scenario : StepScenario, optional
        What to fly; default the seed's combined manoeuvre,
        :meth:`StepScenario.seed`.

    Returns
    -------
    SimulationResult
        Time histories, status and message. A flight whose state leaves the
        finite numbers stops there with ``status == "nonfinite"``.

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

    vehicle = chosen.vehicle
    n = flown.n_samples
    setpoints = flown.setpoint_table()
    states = np.zeros((n, layout.N_STATE))
    inputs = np.zeros((n, layout.N_INPUT))
    w_sq = np.zeros((n, layout.N_INPUT))
    mixer_inv = mixer_inverse(
        plus_mixer(vehicle.thrust_factor, vehicle.torque_factor, vehicle.arm_length)
    )
    status, n_valid, bad_index = fly_seed_pd(
        np.asarray(flown.initial_state, dtype=float),
        setpoints,
        vehicle.to_array(),
        chosen.gains.to_array(),
        chosen.thrust_law.code,
        mixer_inv,
        flown.dt,
        states,
        inputs,
        w_sq,
    )
    t = flown.times()[:n_valid]
    w_sq = w_sq[:n_valid]
    if status == layout.STATUS_OK:
        outcome, message = STATUS_SUCCESS, f"flew {n} samples to t = {t[-1]:.6g} s"
    else:
        outcome = STATUS_NONFINITE
        message = _failure_message(flown.times()[n_valid], bad_index)
    infeasible = find_motor_infeasibility(t, w_sq)
    if infeasible:
        details = "; ".join(
            f"motor {m.motor}: {m.samples} samples from t = {m.first_time:.6g} s"
            for m in infeasible
        )
        message += f"; rotor speed squared negative (ideal actuator, not clipped) for {details}"
    return SimulationResult(
        t=t,
        states=states[:n_valid],
        inputs=inputs[:n_valid],
        motor_speed_sq=w_sq,
        setpoints=setpoints[:n_valid],
        status=outcome,
        message=message,
        preset=chosen.name,
    )
