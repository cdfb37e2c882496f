"""N vehicles of one model stepped one control period per call: :class:`Fleet`.

The Gymnasium environments (:mod:`quadsim.envs`) keep their vehicles here; it
needs no Gymnasium. A :class:`Fleet`
packs one flight's arrays (:func:`quadsim.sim.flight_arrays.flight_arrays`)
once per vehicle, as a sweep does (:meth:`quadsim.sim.batch.BatchInputs.repeated`),
with the flight's controller replaced by the open-loop kind of the action
mode (or kept, in mode ``setpoints``), and advances all of them in one call of
:func:`quadsim.engine.env_kernel.step_envs`.

An *action mode* is one record of :data:`ACTION_MODES`: the open-loop kind it
commands (or the flight's own controller) and how a normalised action in
[-1, 1]^4 maps onto that kind's physical values.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np

from quadsim._jit import layout
from quadsim._jit.resolved import KEPT, ResolvedCall
from quadsim._jit.rng import stream_key
from quadsim.control import registry
from quadsim.engine.env_kernel import (
    N_CONSTANT_ROWS,
    N_CONTROL_ROWS,
    Period,
    Turbulence,
    Vehicles,
    constants_tables,
    place_states,
    start_gusts,
    step_envs,
    take_actions,
    write_constants,
)
from quadsim.engine.env_observe import Seen, unobserved
from quadsim.engine.env_onboard import (
    OBSERVATIONS,
    onboard_arrays,
    onboard_memory,
    onboard_tag,
    start_onboard,
)
from quadsim.engine.inputs import PER_FLIGHT, inputs_of
from quadsim.engine.kernels import fly_euler, switch_tag
from quadsim.physics.sensors import DECIMATION, DELAY, FITTED, SLOTS, history_rows
from quadsim.physics.wind import (
    TURBULENCE_STREAM,
    deterministic_wind,
    dryden_discretisation,
    dryden_output,
)
from quadsim.sim.batch import (
    PRECISIONS,
    BatchInputs,
    check_precision,
    flight_triple,
    numba_threads,
)
from quadsim.sim.flight_arrays import FlightArrays, flight_arrays, hover_speeds
from quadsim.sim.memory import MEMORY_BUDGET_VARIABLE, format_size, memory_budget
from quadsim.sim.options import OpenLoop

#: Largest body rate an action commands in mode "thrust_rates" (rad/s), per axis.
MAX_RATE = 2.0 * math.pi
#: Largest roll and pitch an action commands in modes "attitude_thrust" and "setpoints"
#: (rad); yaw spans +-pi.
MAX_TILT = math.pi / 6.0
#: Highest altitude setpoint of mode "setpoints" (m): -1 is the ground, +1 this.
MAX_ALTITUDE = 4.0
#: Bytes a fleet of N vehicles holds beyond its per-vehicle arrays, in the memory estimate
#: of :func:`fleet_memory`: their temporaries while a reset or a step runs (the start's
#: states and quaternions, the physical rows, the copies a step returns) are under half of
#: them (measured with tracemalloc, ``tests/test_envs.py``).
TRANSIENT_SHARE = 0.5


@dataclass(frozen=True)
class ActionMode:
    """How a normalised action a in [-1, 1]^4 becomes the open-loop row of a kind.

    Attributes
    ----------
    kind : str or None
        The open-loop kind the fleet flies (:data:`quadsim.sim.options.OPEN_LOOP_KINDS`);
        None: the flight's own controller flies, the action its setpoints.
    doc : str
        What each of the four entries commands, for the docs and errors.
    """

    kind: str | None
    doc: str


#: The action modes, by name (``action_mode=`` of every task).
ACTION_MODES = {
    "rotor_speeds": ActionMode(
        "rotor_speeds",
        "the four rotor speeds, -1 the vehicle's lowest and +1 its highest (rad/s)",
    ),
    "thrust_rates": ActionMode(
        "thrust_rates",
        f"collective thrust, -1 none and +1 all rotors at their highest; then body rates "
        f"p, q, r, +-1 = +-{MAX_RATE:.4g} rad/s (the seed's derivative gains as rate loop)",
    ),
    "attitude_thrust": ActionMode(
        "attitude_thrust",
        f"collective thrust as in thrust_rates; then roll and pitch, +-1 = +-{MAX_TILT:.4g} rad, "
        "and yaw, +-1 = +-pi (the seed's attitude PD, eqs. (26)-(28))",
    ),
    "setpoints": ActionMode(
        None,
        f"the scenario's controller's setpoints (a controller that flies [setpoints]: "
        f"seed-pd, pid, lqr, rate-pid or your own): altitude z, -1 = 0 m and "
        f"+1 = {MAX_ALTITUDE:g} m; then roll and pitch, +-1 = +-{MAX_TILT:.4g} rad, and yaw, "
        "+-1 = +-pi",
    ),
}


class FleetTooLargeError(ValueError):
    """A fleet whose arrays would exceed the memory budget; raised before any is allocated.

    Attributes
    ----------
    needed : int
        Bytes the fleet would allocate (:func:`fleet_memory`).
    budget : int
        The memory budget (bytes, :func:`quadsim.sim.memory.memory_budget`).
    fitting : int
        The most vehicles that fit in the budget (0 if not one does).
    """

    def __init__(self, message: str, needed: int, budget: int, fitting: int) -> None:
        super().__init__(message)
        self.needed = needed
        self.budget = budget
        self.fitting = fitting


def vehicle_memory(arrays: FlightArrays, steps: int) -> int:
    """Bytes a :class:`Fleet` holds per vehicle: the flight's per-vehicle arrays, repeated
    once per vehicle (:data:`quadsim.engine.inputs.PER_FLIGHT` and the ``steps`` setpoint
    amplitudes), and the fleet's own rows (states, measurements, turbulence filter and
    key, sample, status, action rows and maps, hover speed, the constants and control
    constants in the kernel's lanes).

    Parameters
    ----------
    arrays : FlightArrays
        One flight's arrays (what :meth:`Fleet.__init__` repeats).
    steps : int
        Setpoint amplitudes per flight.
    """
    repeated = sum(getattr(arrays, name).nbytes for name in PER_FLIGHT) + 8 * steps
    state = arrays.x0.nbytes + arrays.initial_euler.nbytes
    # gust (6), gust key, sample, status, open-loop row (4), held flag, hover speed,
    # offset and scale (4 each), controller memory, the lanes' constants and control
    # constants: 8-byte numbers but the flag.
    own = 8 * (6 + 1 + 1 + 1 + 4 + 1 + 4 + 4 + layout.N_CONTROLLER_STATE + N_CONSTANT_ROWS
               + N_CONTROL_ROWS) + 1  # fmt: skip
    return repeated + state + own


def fleet_memory(size: int, per_vehicle: int) -> int:
    """Bytes estimated for ``size`` vehicles of ``per_vehicle`` bytes each: with
    :data:`TRANSIENT_SHARE` more for the temporaries of a reset or a step."""
    return math.ceil(size * per_vehicle * (1.0 + TRANSIENT_SHARE))


def check_fleet_memory(size: int, per_vehicle: int, budget: int | None = None) -> None:
    """Refuse, before anything is allocated, ``size`` vehicles above the memory budget.

    Parameters
    ----------
    size : int
        Number of vehicles (``num_envs``).
    per_vehicle : int
        Bytes each holds (:func:`vehicle_memory` and what the caller adds per vehicle).
    budget : int, optional
        Bytes; default :func:`quadsim.sim.memory.memory_budget`.

    Raises
    ------
    FleetTooLargeError
        With one line: the estimate, the budget and how many vehicles fit.
    """
    needed = fleet_memory(size, per_vehicle)
    budget = memory_budget() if budget is None else budget
    if needed <= budget:
        return
    fitting = int(budget // (per_vehicle * (1.0 + TRANSIENT_SHARE)))
    while fitting > 0 and fleet_memory(fitting, per_vehicle) > budget:
        fitting -= 1
    raise FleetTooLargeError(
        f"num_envs = {size}: the vehicles need an estimated {format_size(needed)} "
        f"({per_vehicle * (1.0 + TRANSIENT_SHARE):.0f} bytes each), above the memory budget "
        f"of {format_size(budget)} (set {MEMORY_BUDGET_VARIABLE}); at most {fitting} fit",
        needed, budget, fitting,
    )  # fmt: skip


class Fleet:
    """N vehicles of one flight's model, advanced one control period per :meth:`step`.

    Parameters
    ----------
    run : RunSpec or tuple
        A :class:`~quadsim.io.scenario_file.RunSpec` or ``(Preset, StepScenario,
        ModelOptions)``: the model: vehicle, body, options and plant step; its controller rate
        is the control rate (a period is one control interval). Its controller
        and trajectory are replaced by the action mode's open-loop kind; in mode
        ``setpoints`` its controller flies (one that flies setpoints).
    size : int
        Number of vehicles (>= 1).
    action_mode : str
        A key of :data:`ACTION_MODES`.
    threads : int, optional
        numba threads; default all.
    extra_memory : int
        Bytes the caller allocates per vehicle besides the fleet (the environments'
        observations, generators...), counted with the fleet's in the memory check.
    observation : str
        A key of :data:`quadsim.engine.env_onboard.OBSERVATIONS`: ``"truth"`` (no onboard
        sensor sampled), ``"imu"`` (the scenario's onboard sensors sampled at every
        control sample) or ``"estimate"`` (and the estimator run on them, the ESKF by default;
        the controllers of the action modes fly on its estimate). See :func:`onboard_model`.
    precision : str
        A key of :data:`quadsim.sim.batch.PRECISIONS`: the plant states' float type and
        the plant steps' arithmetic; the control sample computes in float64 either way.

    Raises
    ------
    FleetTooLargeError
        If the vehicles' arrays would exceed the memory budget (checked before they are
        allocated; :func:`check_fleet_memory`).
    """

    def __init__(self, run, size: int, action_mode: str, threads: int | None = None,
                 extra_memory: int = 0, observation: str = "truth",
                 precision: str = "float64") -> None:  # fmt: skip
        check_precision(precision)
        if not isinstance(observation, str) or observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got "
                             f"{observation!r}")  # fmt: skip
        if action_mode not in ACTION_MODES:
            raise ValueError(
                f"action_mode must be one of {sorted(ACTION_MODES)}, got {action_mode!r}"
            )
        if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, got {size!r}")
        chosen, scenario, options = flight_triple(run)
        if options.integrator == "reference":
            raise ValueError("integrator 'reference' (DOP853) cannot be stepped")
        options = onboard_model(options, observation)
        mode = ACTION_MODES[action_mode]
        if mode.kind is None:
            if not registry.controller(options.controller).setpoint_steps:
                flying = [r.name for r in registry.records() if r.setpoint_steps]
                raise ValueError(
                    f"action_mode 'setpoints': controller {options.controller!r} does not fly "
                    f"setpoints (z, phi, theta, psi); give one that does: {', '.join(flying)}"
                )
            options = dataclasses.replace(options, open_loop=None, trajectory=None)
        else:
            options = dataclasses.replace(
                options, controller="none", open_loop=OpenLoop(kind=mode.kind), trajectory=None
            )
        arrays = flight_arrays(chosen, scenario, options)
        decimation = int(arrays.options[layout.OPT_CONTROL_DECIMATION])
        if observation != "truth":
            check_sensor_rates(arrays.sensor_block, decimation, arrays.h)
        rows = history_rows(arrays.sensor_block) if observation != "truth" else 0
        onboard = onboard_memory(rows) if observation != "truth" else 0
        # One flight's arrays are small; the N copies are what may not fit.
        check_fleet_memory(
            size, vehicle_memory(arrays, len(scenario.amplitudes)) + onboard + extra_memory
        )
        self.preset = chosen  #: the vehicle's parameters (quadsim.params.Preset)
        self.options = options  #: the model's options (quadsim.sim.options.ModelOptions)
        self.action_mode = action_mode
        self.observation = observation  #: what the vehicles observe (OBSERVATIONS)
        self._observing = onboard_tag(observation)
        #: The vehicles' onboard sensors and filters (quadsim.engine.env_onboard.Onboard;
        #: zero rows observing the truth).
        self.onboard = onboard_arrays(size if observation != "truth" else 0, max(rows, 1),
                                      arrays.estimator_block)  # fmt: skip
        self._batch = BatchInputs.repeated(arrays, scenario, int(size))
        self._inputs = inputs_of(self._batch, self._batch.steps)
        self._tables = arrays.tables
        self._law = arrays.law.address  # compiles the law on first use
        self.dt = arrays.h  #: the plant step (s)
        self.substeps = decimation  #: plant steps per period
        self.period = self.substeps * self.dt  #: seconds per step (s)
        # The turbulence steps once per period: its filter discretised at the period.
        turbulence = options.wind.turbulence
        self.turbulent = turbulence is not None  #: whether Dryden turbulence blows
        dryden = arrays.tables.dryden  # zeros of the right shapes when there is none
        if self.turbulent:
            filters = dryden_discretisation(turbulence, self.period)
            dryden = (filters.phi, filters.chol, filters.c, filters.p_inf_chol)
        #: (N, 6) each vehicle's turbulence filter state (Dryden u1, u2, v1, v2, w1, w2, m/s)
        self.gust = np.zeros((size, 6))
        self._gust_keys = np.zeros(size, dtype=np.uint64)
        self._turbulence = Turbulence(
            on=self.turbulent, dryden=dryden, gust=self.gust, keys=self._gust_keys
        )
        self.euler = arrays.kernel is fly_euler  #: the Euler-angle body (else quaternion)
        self._plant = (0.0,) * arrays.x0.size
        self._integrator = switch_tag(arrays.options[layout.OPT_INTEGRATOR])
        if threads is not None and (
            isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
        ):
            raise ValueError(f"threads must be a whole number >= 1, got {threads!r}")
        self.threads = threads  #: numba threads of a step (None: all)
        self.precision = precision  #: the plant's float type (a key of PRECISIONS)
        #: (N, 16 or 17) plant states, of the precision's float type
        self.x = np.repeat(arrays.x0[None].astype(PRECISIONS[precision]), size, axis=0)
        self.measured = np.repeat(arrays.initial_euler[None], size, axis=0)
        self.sample = np.zeros(size, dtype=np.int64)  #: each vehicle's sample since its reset
        self.status = np.zeros(size, dtype=np.int64)  #: layout.STATUS_* of each vehicle
        #: (N, layout.N_CONTROLLER_STATE) each vehicle's controller memory (mode setpoints)
        self.memory = np.zeros((size, layout.N_CONTROLLER_STATE))
        self._rows = np.zeros((size, 4))  # the open-loop rows the kernel reads
        self._none_held = np.zeros(size, dtype=bool)
        # The step's compiled call, which skips numba's typing for the same bundles, and
        # the bundles of the last periods (_period) by their held mask.
        self._step = ResolvedCall(step_envs)
        self._periods: dict[int, Period] = {}
        self.rotors_model = arrays.options[layout.OPT_ACTUATOR] == layout.ACTUATOR_ROTORS
        # Each vehicle's hover speed and action map, physical = offset + scale * action entry
        # by entry, from its own arrays.
        self._hover_speeds = np.empty(size)
        self._no_speeds = np.zeros(size)  # the rotor speeds of the ideal actuator's state
        self._offset, self._scale = np.empty((size, 4)), np.empty((size, 4))
        # Each vehicle's hover action (hover_actions), but in mode setpoints, whose holds
        # the altitude of the moment.
        self._hover_action = np.zeros((size, 4))
        #: The vehicles' parameters, constants and mixers in the kernel's lanes, and what
        #: their control sample reads (written here and by set_parameters; Vehicles.constants
        #: and Vehicles.control)
        self._constants, self._control = constants_tables(size, PRECISIONS[precision])
        write_constants(self._constants, self._control, self._inputs, np.arange(size))
        # The arrays above, bundled once: the fleet never replaces them.
        self._vehicles = Vehicles(
            x=self.x, measured=self.measured, sample=self.sample, status=self.status,
            memory=self.memory, constants=self._constants, control=self._control,
        )  # fmt: skip
        #: What the step observes, and where (quadsim.engine.env_observe.Seen): nothing,
        #: until an environment's episodes (quadsim.envs.episodes.Episodes) set their own
        self.seen: Seen = unobserved()
        self._vehicle_constants(np.arange(size))
        #: The scenario's vehicle's hover speed (rad/s); set_parameters gives a vehicle its own.
        self.hover_speed = float(self._hover_speeds[0])

    def _vehicle_constants(self, rows: np.ndarray) -> None:
        """The hover speeds and action maps of vehicles ``rows``, from their arrays."""
        batch = self._batch
        par, phys = batch.par[rows], batch.phys[rows]
        mixer = batch.mixer[rows]
        self._hover_speeds[rows] = hover_speeds(par, mixer)
        lift = mixer[:, 0].sum(axis=1)  # thrust per squared rotor speed, N s^2
        low, high = phys[:, layout.PHYS_MOTOR_MIN], phys[:, layout.PHYS_MOTOR_MAX]
        if self.action_mode == "rotor_speeds":
            half = 0.5 * (high - low)
            self._offset[rows] = (low + half)[:, None]
            self._scale[rows] = half[:, None]
        elif self.action_mode == "setpoints":
            self._offset[rows] = (0.5 * MAX_ALTITUDE, 0.0, 0.0, 0.0)
            self._scale[rows] = (0.5 * MAX_ALTITUDE, MAX_TILT, MAX_TILT, math.pi)
            return
        else:
            angles = (MAX_RATE,) * 3 if self.action_mode == "thrust_rates" else (
                MAX_TILT, MAX_TILT, math.pi)  # fmt: skip
            half_thrust = 0.5 * (lift * high**2)
            self._offset[rows] = 0.0
            self._offset[rows, 0] = half_thrust
            self._scale[rows, 0] = half_thrust
            self._scale[rows, 1:] = angles
        self._hover_action[rows] = self.normalised(self.hover_rows(rows), rows)

    @property
    def size(self) -> int:
        """Number of vehicles."""
        return self.x.shape[0]

    def place(self, rows: np.ndarray, states: np.ndarray, seeds: np.ndarray | None = None,
              sensor_seeds: np.ndarray | None = None) -> None:  # fmt: skip
        """Put vehicles ``rows`` at sample 0 in the 12-entry Euler-angle ``states``
        (layout.STATE_NAMES), rotors at their hover speed, status OK; with turbulence,
        its filter in a stationary draw of each row's new stream (``seeds``, one
        integer in [0, 2^63) per row; default the row's number). Observing the sensors,
        they restart on the streams of ``sensor_seeds`` (one integer in [0, 2^63) per row;
        default the row's number) and are sampled at sample 0 (the filter started there),
        the accelerometer reading the hover command (U1 = m g, the rotors at their hover
        speed) in the wind at t = 0."""
        rows = np.asarray(rows, dtype=np.int64)
        if self.turbulent:
            seeds = rows if seeds is None else np.asarray(seeds, dtype=np.int64)
            self._gust_keys[rows] = [stream_key(np.uint64(s), TURBULENCE_STREAM) for s in seeds]
            start_gusts(self._turbulence.dryden[3], self._gust_keys, rows, self.gust)
        states = np.ascontiguousarray(states, dtype=float).reshape(rows.size, layout.N_STATE)
        rotors = self._hover_speeds if self.rotors_model else self._no_speeds
        place_states(rows, states, rotors, self.x, self.measured, self.memory, self.sample,
                     self.status)  # fmt: skip
        if self.action_mode == "setpoints":  # its hover action holds the altitude placed at
            self._hover_action[rows] = self.normalised(self.hover_rows(rows), rows)
        if self.observation != "truth":
            self._start_onboard(rows, states, sensor_seeds)

    def _start_onboard(self, rows: np.ndarray, states: np.ndarray, seeds) -> None:
        """Restart the onboard sensors and filters of vehicles ``rows`` at sample 0."""
        onboard = self.onboard
        onboard.seeds[rows] = rows if seeds is None else np.asarray(seeds, dtype=np.int64)
        onboard.readings[rows] = np.nan
        onboard.history[rows] = 0.0
        onboard.score[rows] = 0.0  # the filter's score is the episode's
        onboard.position[rows] = states[:, :3]  # the start's position until the first fix
        par = self._batch.par[rows]
        commands = np.zeros((rows.size, 8))
        commands[:, 0] = par[:, layout.PAR_MASS] * par[:, layout.PAR_G]
        commands[:, 4:] = self._hover_speeds[rows, None]
        winds = np.zeros((rows.size, 3))
        if self._tables.wind_events.shape[0] > 0:
            winds[:] = deterministic_wind(self._tables.wind_events, 0.0)
        if self.turbulent:
            c = self._turbulence.dryden[2]
            winds += [dryden_output(tuple(self.gust[v]), c) for v in rows]
        start_onboard(self._observing, self._plant, self.dt, rows, self.x, self.measured,
                      commands, winds, self._inputs, onboard)  # fmt: skip

    def parameters(self, rows: np.ndarray) -> BatchInputs:
        """A copy of the per-vehicle arrays of vehicles ``rows`` (indices), to change and give
        back to :meth:`set_parameters`."""
        return self._batch.take(rows)

    def set_parameters(self, rows: np.ndarray, inputs: BatchInputs) -> None:
        """Give vehicles ``rows`` the arrays ``inputs`` (one row each, as :meth:`parameters`
        gives them): from their next step on they fly them."""
        for name in PER_FLIGHT:
            getattr(self._batch, name)[rows] = getattr(inputs, name)
        write_constants(self._constants, self._control, self._inputs,
                        np.asarray(rows, dtype=np.int64))  # fmt: skip
        self._vehicle_constants(rows)

    def measure_with_sensors(self) -> None:
        """Give every vehicle's measurement its own sensor noise and bias from its next step
        on, zero or not, as a model with sensors on has them: for an owner that draws them
        per vehicle (:meth:`set_parameters`), where a model whose sensors are off would
        ignore the values drawn. The compiled step reads the switch at run time (no
        other compiled model), and a zero noise and bias leave a measurement equal to the
        state (the noise draws are finite, |n| < 8.6)."""
        self._batch.options[:, layout.OPT_SENSORS] = 1

    def hover_rows(self, rows: np.ndarray) -> np.ndarray:
        """The open-loop rows (len(rows), 4) that hold vehicles ``rows`` level and still
        (mode setpoints: at their altitude now, within 0 .. MAX_ALTITUDE, and yaw 0)."""
        if self.action_mode == "rotor_speeds":
            return np.repeat(self._hover_speeds[rows, None], 4, axis=1)
        if self.action_mode == "setpoints":
            hold = np.zeros((len(rows), 4))
            hold[:, layout.SP_Z] = np.clip(self.x[rows, layout.Z], 0.0, MAX_ALTITUDE)
            return hold
        par = self._batch.par[rows]
        hover = np.zeros((len(rows), 4))
        hover[:, 0] = par[:, layout.PAR_MASS] * par[:, layout.PAR_G]
        return hover

    def hover_actions(self, rows: np.ndarray) -> np.ndarray:
        """The normalised actions (len(rows), 4) of :meth:`hover_rows`: kept for each vehicle
        from its parameters (:attr:`start_actions`), but in mode setpoints (its altitude now)."""
        if self.action_mode == "setpoints":
            return self.normalised(self.hover_rows(rows), rows)
        return self._hover_action[rows]

    @property
    def start_actions(self) -> np.ndarray:
        """(N, 4) each vehicle's normalised action at the start of an episode: its hover
        action (:meth:`hover_actions`), kept from its parameters, and in mode setpoints from
        the altitude it was last placed at (:meth:`place`). The fleet's own array."""
        return self._hover_action

    def physical(self, actions: np.ndarray) -> np.ndarray:
        """The open-loop rows (N, 4) of normalised ``actions`` (N, 4) in [-1, 1], each
        vehicle's by its own map (its rotor limits and thrust factor)."""
        return self._offset + self._scale * np.asarray(actions, dtype=float)

    def normalised(self, physical: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The inverse of :meth:`physical`: normalised actions of the open-loop rows
        ``physical`` of vehicles ``rows`` (default all)."""
        offset, scale = (self._offset, self._scale) if rows is None else (
            self._offset[rows], self._scale[rows])  # fmt: skip
        return (np.asarray(physical, dtype=float) - offset) / scale

    def take_actions(self, actions: np.ndarray, held: np.ndarray | None,
                     normalised: np.ndarray) -> bool:  # fmt: skip
        """Take normalised ``actions`` (N, 4, a C-ordered float array) if each entry is finite
        and within [-1, 1] up to ``ACTION_SLACK``: vehicles not ``held`` (N,; None holds
        none) take theirs clipped into ``normalised`` (N, 4), and every vehicle's open-loop
        row for the next :meth:`advance` is then :meth:`physical` of its entry of
        ``normalised``. In place, one compiled call
        (:func:`quadsim.engine.env_kernel.take_actions`).

        Returns whether it took them; when it did not, nothing has changed.
        """
        held = self._none_held if held is None else held
        return take_actions(actions, held, self._offset, self._scale, normalised, self._rows)

    def step(self, physical: np.ndarray, held: np.ndarray | None = None) -> None:
        """Advance every running vehicle by one period with open-loop rows ``physical`` (N, 4);
        vehicles where ``held`` (N,) is True stay as they are."""
        self._rows[:] = physical
        with numba_threads(self.threads):
            self.advance(held)

    def advance(self, held: np.ndarray | None = None) -> None:
        """:meth:`step` with the rows :meth:`take_actions` (or :meth:`step`) wrote last, in
        the numba thread count the caller set (:func:`quadsim.sim.batch.numba_threads`);
        then every vehicle is observed into :attr:`seen`'s arrays, when it is on."""
        self._step(
            self._plant, self._integrator, self._observing, self._inputs, self._tables, self._law,
            self._turbulence, self._period(self._none_held if held is None else held),
            self._vehicles,
            # None for the truth: a bundle passed is typed field by field at every call.
            self.onboard if self.observation != "truth" else None,
            self.seen,
        )  # fmt: skip

    def _period(self, held: np.ndarray) -> Period:
        """The :class:`Period` of a step now with ``held``: the same object as the last
        step's with these (so that :attr:`_step` knows it) unless one has changed."""
        chunks = numba.get_num_threads()
        period = self._periods.get(id(held))
        if period is None or (period.h, period.substeps, period.chunks) != (
            self.dt, self.substeps, chunks
        ):  # fmt: skip
            period = Period(h=self.dt, substeps=self.substeps, actions=self._rows, held=held,
                            chunks=chunks)  # fmt: skip
            if len(self._periods) >= KEPT:
                self._periods.clear()
            self._periods[id(held)] = period  # the period holds held: its id stays its own
        return period


def onboard_model(options, observation: str):
    """The model options of a fleet observing ``observation``: the truth and the IMU fly
    on the truth (an ``[estimator]`` refused), the estimate on the scenario's estimator
    (``"eskf"`` when it gives none, which needs ``[sensors.imu]`` and a position source,
    ``[sensors.gps]`` or ``[sensors.mocap]``; an attitude filter, ``"mahony"`` or
    ``"mekf"``, the IMU alone); ``"imu"`` needs ``[sensors.imu]``.

    Raises
    ------
    ValueError
        Naming the observation and the sensor or estimator missing or refused.
    """
    fitted = options.sensors.fitted
    if observation == "truth":
        options.require_truth("the environments' vehicles")
        return options
    if "imu" not in fitted:
        raise ValueError(
            f"observation = {observation!r}: the scenario fits no [sensors.imu] (give "
            'scenario={"sensors": {"imu": {"rate": <the control rate>}, ...}})'
        )
    if observation == "imu":
        try:
            options.require_truth("the environments' vehicles")
        except ValueError as error:
            raise ValueError(f"observation = 'imu': {error}; or observe the estimate "
                             "(observation = 'estimate')") from None  # fmt: skip
        return options
    if options.estimator.type == "truth":
        options = dataclasses.replace(
            options, estimator=dataclasses.replace(options.estimator, type="eskf")
        )
    # An attitude filter (mahony, mekf) needs the IMU alone: its observation's position and
    # velocity are the truth's.
    if options.estimator.type == "eskf" and "gps" not in fitted and "mocap" not in fitted:
        raise ValueError(
            "observation = 'estimate': the ESKF needs a position source, and the scenario "
            "fits neither [sensors.gps] nor [sensors.mocap]"
        )
    return options


def check_sensor_rates(block: np.ndarray, decimation: int, dt: float) -> None:
    """Refuse onboard sensors that the environments cannot sample: the IMU must sample at
    the control rate, the others at rates that divide it, their latencies whole periods
    (the environments sample sensors at control samples only).

    Parameters
    ----------
    block : numpy.ndarray
        The flight's sensor block (:func:`quadsim.physics.sensors.sensor_block`).
    decimation : int
        Plant steps per control period.
    dt : float
        The plant step (s).
    """
    period = decimation * dt
    for name, slot in SLOTS.items():
        if not block[slot + FITTED]:
            continue
        steps, delay = int(block[slot + DECIMATION]), int(block[slot + DELAY])
        if name == "imu" and steps != decimation:
            raise ValueError(
                f"sensors.imu.rate: {1.0 / (steps * dt):g} Hz; an environment samples its IMU "
                f"at the control rate, {1.0 / period:g} Hz"
            )
        if steps % decimation:
            raise ValueError(
                f"sensors.{name}.rate: {1.0 / (steps * dt):g} Hz must divide the control rate "
                f"{1.0 / period:g} Hz (an environment samples sensors at control samples)"
            )
        if delay % decimation:
            raise ValueError(
                f"sensors.{name}.latency: {delay * dt:g} s must be a whole number of control "
                f"periods of {period:g} s (an environment samples sensors at control samples)"
            )
