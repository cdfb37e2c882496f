"""The library entry point for one flight: :func:`simulate`."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import layout
from .dynamics import euler_from_quaternion, quaternion_from_euler
from .kernels import complete_log, fly_euler, fly_quaternion, switch_tag
from .mixer import frame_mixer, mixer_inverse
from .model import ModelOptions
from .params import Preset, preset
from .result import (
    STATUS_GIMBAL_LOCK,
    STATUS_NONFINITE,
    STATUS_SUCCESS,
    SimulationResult,
    find_motor_infeasibility,
    find_saturation,
)
from .scenario import StepScenario
from .wind import dryden_discretisation

_STATUS_NAMES = (
    (layout.STATUS_OK, STATUS_SUCCESS),
    (layout.STATUS_NONFINITE, STATUS_NONFINITE),
    (layout.STATUS_GIMBAL_LOCK, STATUS_GIMBAL_LOCK),
)


@dataclass(frozen=True, eq=False)
class KernelCall:
    """A compiled flight ready to run: ``kernel(*arguments)`` fills ``log``."""

    kernel: object
    arguments: tuple
    log: np.ndarray
    setpoints: np.ndarray
    times: np.ndarray

    @property
    def options(self) -> np.ndarray:
        """The integer options (layout.OPT_*) of the flight."""
        return self.arguments[5]

    @property
    def physics(self) -> np.ndarray:
        """The further physical constants (layout.PHYS_*) of the flight."""
        return self.arguments[8]

    def run(self) -> tuple[int, int, int]:
        """Fly, complete the log; return the kernel's (status, n_valid, bad_index)."""
        status, n_valid, bad_index = self.kernel(*self.arguments)
        ideal = self.options[layout.OPT_ACTUATOR] == layout.ACTUATOR_IDEAL
        complete_log(self.log, n_valid, ideal)
        return status, n_valid, bad_index


def hover_rotor_speed(chosen: Preset, frame: str) -> float:
    """Rotor speed (rad/s) at which the rotors of ``frame`` together lift m g."""
    vehicle = chosen.vehicle
    mixer = frame_mixer(frame, vehicle.thrust_factor, vehicle.torque_factor, vehicle.arm_length)
    return math.sqrt(vehicle.mass * vehicle.g / mixer[0].sum())


def initial_attitude(scenario: StepScenario) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The initial 12-entry Euler-angle state and quaternion of a scenario."""
    state = scenario.initial_state
    if scenario.initial_quaternion is None:
        return state, quaternion_from_euler(
            state[layout.PHI], state[layout.THETA], state[layout.PSI]
        )
    quaternion = scenario.initial_quaternion
    angles = euler_from_quaternion(*quaternion)
    return (*state[:6], *angles, *state[9:]), quaternion


class FlightArrays(NamedTuple):
    """One flight's constants in the compiled loops' layouts (see :func:`flight_arrays`)."""

    kernel: object  #: kernels.fly_euler or kernels.fly_quaternion
    x0: np.ndarray
    integrator: tuple
    controller: tuple
    general: tuple
    initial_euler: np.ndarray
    options: np.ndarray
    par: np.ndarray
    gains: np.ndarray
    phys: np.ndarray
    mixer: np.ndarray
    mixer_inv: np.ndarray
    ctrl: np.ndarray
    h: float
    reference: np.ndarray
    open_loop: np.ndarray
    wind_events: np.ndarray
    dryden: tuple
    sensors: np.ndarray


def kernel_arguments(chosen: Preset, scenario: StepScenario, options: ModelOptions) -> KernelCall:
    """Validate a flight and pack everything the compiled loop takes (see :func:`flight_arrays`)."""
    arrays = flight_arrays(chosen, scenario, options)
    setpoints = scenario.setpoint_table()
    if options.controller in ("none", "cascade", "geometric"):
        # No angle setpoints; the tracking controllers' altitude and yaw are the reference's.
        setpoints[:] = 0.0
        if options.controller != "none":
            setpoints[:, layout.SP_Z] = arrays.reference[:, layout.REF_POSITION + 2]
            setpoints[:, layout.SP_PSI] = arrays.reference[:, layout.REF_YAW]
    log = np.zeros((scenario.n_samples, layout.N_LOG))
    # The loop's argument order: the constants up to h, the setpoint table, the rest, the log.
    arguments = (*arrays[1:14], setpoints, *arrays[14:], log)
    return KernelCall(arrays.kernel, arguments, log, setpoints, scenario.times())


def flight_arrays(chosen: Preset, scenario: StepScenario, options: ModelOptions) -> FlightArrays:
    """Validate a flight and give its constants as the compiled loops take them.

    Raises
    ------
    ValueError
        For combinations the parts cannot check alone: a control rate that
        does not divide the plant rate, a motor maximum below the hover speed,
        wind without drag to act through.
    """
    vehicle = chosen.vehicle
    dt = scenario.dt
    n = scenario.n_samples
    decimation = options.control_decimation(dt)
    if options.actuator.model == "rotors":
        hover = hover_rotor_speed(chosen, options.frame)
        if options.actuator.max_speed < hover:
            raise ValueError(
                f"actuator.max_speed {options.actuator.max_speed:g} rad/s is below the hover "
                f"speed {hover:.4g} rad/s of this vehicle"
            )
    wind = options.wind
    if (wind.event_table().shape[0] or wind.turbulence is not None) and not (
        any(options.aerodynamics.linear_drag) or any(options.aerodynamics.quadratic_drag)
    ):
        raise ValueError(
            "wind acts on the vehicle only through drag: give aerodynamics.linear_drag "
            "or aerodynamics.quadratic_drag"
        )

    euler_state, quaternion = initial_attitude(scenario)
    rotors = (0.0,) * layout.N_ROTOR
    if options.attitude == "quaternion":
        kernel = fly_quaternion
        x0 = np.array((*euler_state[:6], *quaternion, *euler_state[9:], *rotors))
    else:
        kernel = fly_euler
        x0 = np.array((*euler_state, *rotors))

    option_codes = np.zeros(layout.N_OPTION, dtype=np.int64)
    option_codes[layout.OPT_INTEGRATOR] = options.integrator_code()
    option_codes[layout.OPT_CONTROLLER] = options.controller_code()
    option_codes[layout.OPT_THRUST_LAW] = chosen.thrust_law.code
    option_codes[layout.OPT_CONTROL_DECIMATION] = decimation
    option_codes[layout.OPT_ACTUATOR] = (
        layout.ACTUATOR_ROTORS if options.actuator.model == "rotors" else layout.ACTUATOR_IDEAL
    )
    open_loop = np.zeros((1, 5))
    if options.open_loop is not None:
        open_loop = options.open_loop.as_array()
        option_codes[layout.OPT_OPEN_LOOP_KIND] = (
            layout.OPEN_LOOP_ROTOR_SPEEDS
            if options.open_loop.kind == "rotor_speeds"
            else layout.OPEN_LOOP_INPUTS
        )
    option_codes[layout.OPT_AERODYNAMICS] = int(options.aerodynamics.enabled)
    option_codes[layout.OPT_GYROSCOPIC] = int(options.gyroscopic)
    if wind.turbulence is not None:
        option_codes[layout.OPT_TURBULENCE] = 1
        option_codes[layout.OPT_TURBULENCE_SEED] = wind.turbulence.seed
        dryden = dryden_discretisation(wind.turbulence, dt)
        dryden_arrays = (dryden.phi, dryden.chol, dryden.c, dryden.p_inf_chol)
    else:
        dryden_arrays = (np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), np.zeros((3, 2)),
                         np.zeros((3, 2, 2)))  # fmt: skip
    sensors = np.array((options.sensors.noise, options.sensors.bias))
    option_codes[layout.OPT_SENSORS] = int(options.sensors.enabled)
    option_codes[layout.OPT_SENSOR_SEED] = options.sensors.seed

    mixer = frame_mixer(
        options.frame, vehicle.thrust_factor, vehicle.torque_factor, vehicle.arm_length
    )
    reference = np.zeros((1, layout.N_REFERENCE))
    if options.trajectory is not None:
        reference = np.ascontiguousarray(options.trajectory.reference_table(scenario.times()))
        if reference.shape != (n, layout.N_REFERENCE) or not np.all(np.isfinite(reference)):
            raise ValueError("trajectory.reference_table(t) must give finite values, shape (n, 10)")
    general = int(
        options.actuator.model == "rotors" or options.aerodynamics.enabled or options.gyroscopic
        or wind.turbulence is not None or wind.event_table().shape[0] > 0
        or options.sensors.enabled
    )  # fmt: skip
    return FlightArrays(
        kernel, x0, switch_tag(option_codes[layout.OPT_INTEGRATOR]),
        switch_tag(option_codes[layout.OPT_CONTROLLER]), switch_tag(general),
        np.array(euler_state), option_codes, vehicle.to_array(), chosen.gains.to_array(),
        options.physics_array(), mixer, mixer_inverse(mixer),
        options.controller_array(vehicle.mass, vehicle.g), dt, reference, open_loop,
        wind.event_table(), dryden_arrays, sensors,
    )  # fmt: skip


def _failure_message(t_fail: float, status: int, bad_index: int, gimbal_limit: float) -> str:
    if status == layout.STATUS_GIMBAL_LOCK:
        return (
            f"pitch passed +-{math.degrees(gimbal_limit):.4g} deg at t = {t_fail:.6g} s: "
            "the Euler-angle body is singular at +-90 deg (gimbal lock); "
            "fly attitude = 'quaternion' to pass through it"
        )
    if bad_index >= layout.N_STATE + layout.N_INPUT:
        what = f"squared speed of rotor {bad_index - layout.N_STATE - layout.N_INPUT + 1}"
    elif bad_index >= layout.N_STATE:
        what = f"input {layout.INPUT_NAMES[bad_index - layout.N_STATE]}"
    else:
        what = f"state {layout.STATE_NAMES[bad_index]}"
    return f"{what} became non-finite at t = {t_fail:.6g} s; the flight stopped there"


def simulate(
    config: str | Preset = "script",
    scenario: StepScenario | None = None,
    options: ModelOptions | None = None,
) -> SimulationResult:
    """Fly one quadcopter through a manoeuvre.

    The time loop runs in compiled code (:mod:`quadsim.kernels`); its machine
    code is cached on disk after the first call.

    Parameters
    ----------
    config : str or Preset
        A preset name (``"script"`` or ``"report"``, see
        :func:`quadsim.params.preset`) or a :class:`~quadsim.params.Preset`
        with its own vehicle, gains and thrust law.
    scenario : StepScenario, optional
        What to fly; default the seed's combined manoeuvre,
        :meth:`StepScenario.seed`.
    options : ModelOptions, optional
        The model beyond the seed (body, integrator, actuator, drag, wind,
        sensors); default the seed's model.

    Returns
    -------
    SimulationResult
        Time histories, status and message. A flight whose state stops being
        finite, or whose Euler angles reach gimbal lock, stops there with
        ``status`` saying so.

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
    if model.integrator == "reference":
        from .reference import simulate_reference

        return simulate_reference(chosen, flown, model)

    call = kernel_arguments(chosen, flown, model)
    status, n_valid, bad_index = call.run()
    return build_result(chosen, call, status, n_valid, bad_index)


def build_result(chosen: Preset, call: KernelCall, status: int, n_valid: int, bad_index: int):
    """Turn a finished kernel call into a :class:`SimulationResult` with its message."""
    t = call.times[:n_valid]
    log = call.log[:n_valid]
    outcome = dict(_STATUS_NAMES)[status]
    if status == layout.STATUS_OK:
        message = f"flew {t.size} samples to t = {t[-1]:.6g} s"
    else:
        message = _failure_message(
            call.times[n_valid], status, bad_index, call.physics[layout.PHYS_GIMBAL_LIMIT]
        )
    result = SimulationResult(
        t=t,
        log=log,
        setpoints=call.setpoints[:n_valid],
        status=outcome,
        message=message,
        preset=chosen.name,
        attitude="euler" if call.kernel is fly_euler else "quaternion",
    )
    infeasible = find_motor_infeasibility(t, result.motor_speed_sq)
    actuator = call.options[layout.OPT_ACTUATOR]
    if infeasible and actuator == layout.ACTUATOR_IDEAL:
        details = "; ".join(
            f"motor {m.motor}: {m.samples} samples from t = {m.first_time:.6g} s"
            for m in infeasible
        )
        message += f"; rotor speed squared negative (ideal actuator, not clipped) for {details}"
    saturation = find_saturation(t, result.saturated)
    if saturation.samples:
        message += (
            f"; rotors saturated on {saturation.samples} samples ({saturation.duration:.6g} s "
            f"in {saturation.intervals} stretches) from t = {saturation.first_time:.6g} s"
        )
    return dataclasses.replace(result, message=message)
