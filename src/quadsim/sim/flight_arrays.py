"""The arrays one compiled flight takes, and its result: built once, checked, run."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim.control import registry
from quadsim.control.custom import NO_LAW, CompiledLaw
from quadsim.control.estimation.config import E, estimator_block
from quadsim.engine.accumulators import (
    MEASURE_NONE,
    MEASURE_SEED,
    N_ACCUMULATOR_SINGLE,
    THRESHOLDS,
)
from quadsim.engine.estimating import (
    ESTIMATE_COLUMNS,
    N_ESTIMATE_LOG,
    estimate_rows,
    estimator_arrays,
)
from quadsim.engine.inputs import (
    PER_FLIGHT,
    FlightInputs,
    FlightLog,
    FlightTables,
    RunSettings,
    Variant,
    flight_record,
    inputs_of,
)
from quadsim.engine.kernels import (
    FlightEnd,
    complete_log,
    fly_euler,
    fly_quaternion,
    switch_tag,
)
from quadsim.engine.onboard import SENSING
from quadsim.engine.sensing import N_HISTORY
from quadsim.physics.dynamics import euler_from_quaternion, quaternion_from_euler
from quadsim.physics.mixer import frame_mixer, mixer_inverse
from quadsim.physics.params import Preset
from quadsim.physics.sensors import (
    N_SENSOR_LOG,
    history_rows,
    reading_columns,
    sensor_block,
    sensor_rows,
)
from quadsim.physics.wind import dryden_discretisation
from quadsim.sim import registries
from quadsim.sim.options import OPEN_LOOP_CODES, ModelOptions
from quadsim.sim.result import (
    SimulationResult,
    find_motor_infeasibility,
    find_saturation,
)
from quadsim.sim.scenario import StepScenario


@dataclass(frozen=True, eq=False)
class KernelCall:
    """A compiled flight ready to run: :meth:`run` calls ``kernel`` with its named bundles.

    ``log`` (``out.log``), ``setpoints`` and ``times`` hold the logged samples
    only: every ``settings.record_every``-th sample from sample 0. With
    ``record_every > 1`` the loop also fills ``acc``
    (:data:`~quadsim.engine.accumulators.N_ACCUMULATOR_SINGLE` accumulators), the
    metrics of every sample.
    """

    kernel: object  #: kernels.fly_euler or kernels.fly_quaternion
    variant: Variant
    inputs: FlightInputs
    tables: FlightTables
    law: CompiledLaw  #: the controller's compiled law, or NO_LAW
    settings: RunSettings
    out: FlightLog
    setpoints: np.ndarray
    times: np.ndarray
    #: A tracking flight's position reference at the logged samples, (m, 3); else None.
    reference: np.ndarray | None = None

    @property
    def options(self) -> np.ndarray:
        """The integer options (layout.OPT_*) of the flight."""
        return self.inputs.options

    @property
    def physics(self) -> np.ndarray:
        """The further physical constants (layout.PHYS_*) of the flight."""
        return self.inputs.phys

    @property
    def h(self) -> float:
        """The plant step (s)."""
        return self.settings.h

    @property
    def record_every(self) -> int:
        """The log holds every this many samples."""
        return self.settings.record_every

    @property
    def log(self) -> np.ndarray:
        """The flight's log, one row per logged sample (layout.LOG_*)."""
        return self.out.log

    @property
    def acc(self) -> np.ndarray | None:
        """The accumulated metrics of every sample when the loop measured, else None."""
        return self.out.acc[:, self.out.column] if self.settings.measure else None

    def logged(self, n_valid: int) -> int:
        """How many of the first ``n_valid`` samples the log holds."""
        return (n_valid + self.record_every - 1) // self.record_every

    def run(self) -> FlightEnd:
        """Fly, complete the log; return the kernel's :class:`FlightEnd`."""
        law = self.law.address  # compiled on first use
        end = self.kernel(self.variant, self.inputs, self.tables, law, self.settings, self.out)
        ideal = self.options[layout.OPT_ACTUATOR] == layout.ACTUATOR_IDEAL
        complete_log(self.log, self.logged(end.samples), ideal)
        return end


def hover_speeds(par: np.ndarray, mixer: np.ndarray) -> np.ndarray:
    """Rotor speeds (rad/s) at which each vehicle's rotors together lift m g: sqrt(m g / sum
    of mixer row 0), from rows of parameters (N, layout.N_PARAM) and mixers (N, 4, 4)."""
    return np.sqrt(par[:, layout.PAR_MASS] * par[:, layout.PAR_G] / mixer[:, 0].sum(axis=1))


def hover_rotor_speed(chosen: Preset, frame: str) -> float:
    """Rotor speed (rad/s) at which the rotors of ``frame`` together lift m g."""
    vehicle = chosen.vehicle
    mixer = frame_mixer(frame, vehicle.thrust_factor, vehicle.torque_factor, vehicle.arm_length)
    return float(hover_speeds(vehicle.to_array()[None], mixer[None])[0])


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
    """One flight's constants in the compiled loops' layouts (see :func:`flight_arrays`).

    The fields of :class:`~quadsim.engine.inputs.FlightInputs` but the step (which
    single and batched flights set differently) are kept in one record, :attr:`row`
    (:func:`~quadsim.engine.inputs.flight_record`), and read by name:
    ``arrays.par`` is a view of the record's ``par``. The tables of
    :class:`~quadsim.engine.inputs.FlightTables` are read by name too
    (``arrays.reference``). :attr:`variant`, :meth:`inputs` and :attr:`tables`
    bundle them for the loops.
    """

    kernel: object  #: kernels.fly_euler or kernels.fly_quaternion
    general: tuple  #: the tag of :class:`~quadsim.engine.inputs.Variant`
    h: float  #: the plant step (s)
    row: np.ndarray  #: (1,) record of the :data:`~quadsim.engine.inputs.PER_FLIGHT` arrays
    tables: FlightTables
    law: CompiledLaw  #: the controller's compiled law (quadsim.control.custom), or NO_LAW
    #: What flights must share to fly in one batch: everything but the per-vehicle
    #: columns, the step's sample included, so that the vectorised loop starts the
    #: metrics of all its vehicles at one sample (:func:`group_key`).
    group: bytes

    def __getattr__(self, name: str):
        # Only called for names the tuple lacks: the record's fields and the tables'.
        if name in PER_FLIGHT:
            return self.row[name][0]
        if name in FlightTables._fields:
            return getattr(self.tables, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def variant(self) -> Variant:
        """The flight's compile-time tag."""
        return Variant(general=self.general)

    def inputs(self, step: np.ndarray) -> FlightInputs:
        """The flight's arrays as the loops take them, with ``step`` (setpoints after the step)."""
        return inputs_of(self, step)

    def sealed(self) -> FlightArrays:
        """These arrays, read-only from now on (in place): what a :class:`RunSpec` keeps,
        so that no caller changes the flight it was checked as."""
        for array in _arrays(self):
            array.flags.writeable = False
        return self

    def for_loop(self) -> FlightArrays:
        """These arrays with a writable copy of each read-only one (a sealed flight's): to
        numba a read-only array is another type, which would compile the loop again."""
        if all(array.flags.writeable for array in _arrays(self)):
            return self

        def writable(value):
            if isinstance(value, tuple):  # the Dryden filter's arrays
                return tuple(writable(array) for array in value)
            return value if value.flags.writeable else value.copy()

        return self._replace(
            row=writable(self.row), tables=FlightTables(*(writable(t) for t in self.tables))
        )


def _table_arrays(tables: FlightTables) -> tuple[np.ndarray, ...]:
    """The arrays of a :class:`~quadsim.engine.inputs.FlightTables`, the Dryden filter's
    one by one."""
    return tuple(
        array for table in tables for array in (table if isinstance(table, tuple) else (table,))
    )


def _arrays(arrays: FlightArrays) -> tuple[np.ndarray, ...]:
    """Every array a :class:`FlightArrays` holds: its record and its tables'."""
    return (arrays.row, *_table_arrays(arrays.tables))


def group_key(
    kernel, general: tuple, h: float, options: np.ndarray, tables: FlightTables, law: CompiledLaw,
    n: int, k0: int,
) -> bytes:  # fmt: skip
    """The :attr:`FlightArrays.group` of a flight of ``n`` samples stepping at sample ``k0``:
    its body, tag, step (s), options but the seeds, and its tables, shapes and bytes.

    One bytes object, not a tuple: Python keeps a bytes object's hash, so that a batch
    groups thousands of flights by their keys without hashing each key's parts again.
    The shapes come first, which makes the tables' bytes after them unambiguous.
    """
    shared = options.copy()
    shared[[layout.OPT_TURBULENCE_SEED, layout.OPT_SENSOR_SEED]] = 0
    arrays = _table_arrays(tables)
    # repr of a float round-trips exactly: equal keys are equal steps.
    # The law by its controller's name: a name is registered once at a time.
    head = repr((kernel is fly_euler, len(general), h, n, k0, law.name, *(a.shape for a in arrays)))
    return b"".join((head.encode(), shared.tobytes(), *(a.tobytes() for a in arrays)))


def kernel_arguments(
    chosen: Preset, scenario: StepScenario, options: ModelOptions, record_every: int = 1,
    *, arrays: FlightArrays | None = None,
) -> KernelCall:  # fmt: skip
    """Validate a flight and pack everything the compiled loop takes (see :func:`flight_arrays`).

    The log holds every ``record_every``-th sample from sample 0; above 1 the
    loop accumulates the metrics of every sample (:class:`KernelCall`).
    ``arrays``: the flight's :func:`flight_arrays`, built and checked already (a
    loaded run's, :attr:`quadsim.sim.run_spec.RunSpec.flight`); default built here.
    """
    arrays = (flight_arrays(chosen, scenario, options) if arrays is None else arrays).for_loop()
    n = scenario.n_samples
    k0 = scenario.step_index
    # What the loop's controllers see: the setpoint controllers step from sample k0 on.
    record = registry.controller(options.controller)
    closed_loop = record.setpoint_steps
    step = np.array(scenario.amplitudes if closed_loop else (0.0,) * layout.N_SETPOINT)
    # The logged samples and their setpoints, as the result gives them.
    recorded = np.arange(0, n, record_every)
    times = recorded * scenario.dt
    setpoints = np.zeros((recorded.size, layout.N_SETPOINT))
    reference = None
    if closed_loop:
        # Rows from the first logged sample at or after k0 (a slice: faster than a mask).
        setpoints[-(-k0 // record_every) :, :] = scenario.amplitudes
    elif record.tracks_trajectory:
        # The tracking controllers' altitude and yaw are the reference's.
        setpoints[:, layout.SP_Z] = arrays.reference[recorded, layout.REF_POSITION + 2]
        setpoints[:, layout.SP_PSI] = arrays.reference[recorded, layout.REF_YAW]
        # A view of the rows the loop reads (basic slicing): no copy, so flight_memory holds.
        position = slice(layout.REF_POSITION, layout.REF_POSITION + 3)
        reference = arrays.reference[::record_every, position]
    measure = MEASURE_SEED if record_every > 1 else MEASURE_NONE
    settings = RunSettings(
        h=arrays.h, n=n, k0=k0, record_every=record_every, measure=measure, thresholds=THRESHOLDS
    )
    return KernelCall(
        kernel=arrays.kernel,
        variant=arrays.variant,
        inputs=arrays.inputs(step),
        tables=arrays.tables,
        law=arrays.law,
        settings=settings,
        out=FlightLog(
            log=np.zeros((recorded.size, layout.N_LOG)),
            acc=np.zeros((N_ACCUMULATOR_SINGLE if measure else 0, 1)),
            column=0,
            readings=np.full((sensor_rows(arrays.sensor_block, n), N_SENSOR_LOG), np.nan),
            history=np.zeros((history_rows(arrays.sensor_block), N_HISTORY)),
            sensor_parameters=arrays.sensor_block,
            estimator=estimator_arrays(arrays.estimator_block),
            estimate=np.full((estimate_rows(arrays.estimator_block, n), N_ESTIMATE_LOG), np.nan),
        ),
        setpoints=setpoints,
        times=times,
        reference=reference,
    )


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
    events = wind.event_table()
    if (events.shape[0] or wind.turbulence is not None) and not (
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
    controller = registry.controller(options.controller)
    option_codes[layout.OPT_CONTROLLER] = controller.code
    option_codes[layout.OPT_TRACKING] = int(controller.tracks_trajectory)
    option_codes[layout.OPT_THRUST_LAW] = chosen.thrust_law.code
    option_codes[layout.OPT_CONTROL_DECIMATION] = decimation
    option_codes[layout.OPT_ACTUATOR] = registries.actuator(options.actuator.model).code
    open_loop = np.zeros((1, 5))
    if options.open_loop is not None:
        open_loop = options.open_loop.as_array()
        option_codes[layout.OPT_OPEN_LOOP_KIND] = OPEN_LOOP_CODES[options.open_loop.kind]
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
    option_codes[layout.OPT_GROUND] = int(options.ground.enabled)
    if options.ground.enabled and scenario.initial_state[layout.Z] < 0.0:
        raise ValueError(
            f"initial.position: z = {scenario.initial_state[layout.Z]:g} m is below the ground "
            "(z = 0); start on or above it, or set ground.enabled = false"
        )

    mixer = frame_mixer(
        options.frame, vehicle.thrust_factor, vehicle.torque_factor, vehicle.arm_length
    )
    reference = np.zeros((1, layout.N_REFERENCE))
    if options.trajectory is not None:
        reference = np.ascontiguousarray(options.trajectory.reference_table(scenario.times()))
        if reference.shape != (n, layout.N_REFERENCE) or not np.all(np.isfinite(reference)):
            raise ValueError("trajectory.reference_table(t) must give finite values, shape (n, 10)")
    general = int(
        registries.actuator(options.actuator.model).rotor_speeds
        or options.aerodynamics.enabled or options.gyroscopic
        or wind.turbulence is not None or events.shape[0] > 0
        or options.sensors.enabled or options.ground.enabled
    )  # fmt: skip
    fitted = options.sensors.fitted
    # Onboard sensors fly a loop of their own (quadsim.engine.onboard): the others do not
    # compile them.
    tag = switch_tag(SENSING if fitted else general)
    estimator = estimator_block(options.estimator, fitted, dt)
    if estimator[E.type] and decimation % estimator[E.imu_decimation]:
        raise ValueError(
            f"control_rate {1.0 / (decimation * dt):g} Hz must divide the IMU's "
            f"{fitted['imu'].rate:g} Hz: the controllers fly on the estimate at IMU samples"
        )
    tables = FlightTables(
        reference=reference, open_loop=open_loop, wind_events=events,
        dryden=dryden_arrays,
    )  # fmt: skip
    law = controller.law or NO_LAW
    row = flight_record(
        {
            "x0": x0,
            "initial_euler": np.array(euler_state),
            "options": option_codes,
            "par": vehicle.to_array(),
            "gains": chosen.gains.to_array(),
            "phys": options.physics_array(),
            "mixer": mixer,
            "mixer_inv": mixer_inverse(mixer),
            "ctrl": options.controller_array(vehicle.to_array()),
            "sensors": sensors,
            "sensor_block": sensor_block(fitted, dt),
            "estimator_block": estimator,
        }
    )
    return FlightArrays(
        kernel=kernel, general=tag, h=dt, row=row, tables=tables, law=law,
        group=group_key(kernel, tag, dt, option_codes, tables, law, n, scenario.step_index),
    )  # fmt: skip


def _touchdown(end: FlightEnd) -> tuple[float, float] | None:
    """(time, speed) of the touchdown that ended the flight, else None."""
    if end.status in (layout.STATUS_LANDED, layout.STATUS_CRASHED):
        return end.touchdown_time, end.touchdown_speed
    return None


def _failure_message(t_fail: float, end: FlightEnd, gimbal_limit: float) -> str:
    status, bad_index = end.status, end.bad_index
    touchdown = _touchdown(end)
    if touchdown is not None:
        return f"touched the ground at t = {t_fail:.6g} s descending at {touchdown[1]:.4g} m/s"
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


def _readings(call: KernelCall, n_valid: int) -> dict | None:
    """The sensor log's rows of the valid samples, by column (SimulationResult.sensors)."""
    block = call.inputs.sensor_block
    rows = sensor_rows(block, n_valid)
    if rows == 0:
        return None
    log = call.out.readings[:rows]
    return {name: log[:, column] for name, column in reading_columns(block).items()}


def _estimate(call: KernelCall, n_valid: int) -> dict | None:
    """The estimate log's rows of the valid samples, by column (SimulationResult.estimate)."""
    rows = estimate_rows(call.inputs.estimator_block, n_valid)
    if rows == 0:
        return None
    log = call.out.estimate[:rows]
    return {name: log[:, i] for i, name in enumerate(ESTIMATE_COLUMNS)}


def build_result(chosen: Preset, call: KernelCall, end: FlightEnd):
    """Turn a finished kernel call into a :class:`SimulationResult` with its message."""
    status, n_valid = end.status, end.samples
    logged = call.logged(n_valid)
    t = call.times[:logged]
    log = call.log[:logged]
    outcome = Status.label_of(status)
    h = call.h
    if status == layout.STATUS_OK:
        message = f"flew {n_valid} samples to t = {(n_valid - 1) * h:.6g} s"
        if call.record_every > 1:
            message += f", logged every {call.record_every}th ({t.size} samples)"
    else:
        message = _failure_message(n_valid * h, end, call.physics[layout.PHYS_GIMBAL_LIMIT])
    result = SimulationResult(
        t=t,
        log=log,
        setpoints=call.setpoints[:logged],
        status=outcome,
        message=message,
        preset=chosen.name,
        attitude="euler" if call.kernel is fly_euler else "quaternion",
        record_every=call.record_every,
        samples=n_valid,
        accumulated=call.acc,
        reference=None if call.reference is None else call.reference[:logged],
        touchdown=_touchdown(end),
        sensors=_readings(call, n_valid),
        estimate=_estimate(call, n_valid),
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
