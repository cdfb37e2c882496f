"""The state both environments share: :class:`Episodes`, N vehicles flying episodes of one
task, with their keywords checked, their domain randomisation and their rewards.

The keywords are those of every task (:mod:`quadsim.envs.environments`, whose docstring
lists them); :class:`~quadsim.envs.environments.QuadsimEnv` is one :class:`Episodes` of one
vehicle, :class:`~quadsim.envs.environments.QuadsimVectorEnv` one of N.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium.utils import seeding

from quadsim._jit import layout
from quadsim._jit.bitgen import bitgen_addresses, draw_starts
from quadsim._jit.status import Status
from quadsim.engine.env_observe import Seen, observe_fleet, reference_targets, start_episodes
from quadsim.engine.env_onboard import OBSERVATIONS
from quadsim.envs.observe import empty_outputs, observation_size
from quadsim.envs.tasks import TASKS, Task
from quadsim.io.checks import MAX_SAMPLES
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.io.table_reader import ScenarioFileError, describe
from quadsim.sim.batch import flight_triple, numba_threads
from quadsim.sim.fleet import Fleet
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sweep.spec import flight_run_spec, parameter_values, randomisation, value_range
from quadsim.sweep.vary import varied_entry, write_values

#: Reward scales s_p (m), s_v (m/s), s_w (rad/s) (quadsim.envs.observe).
REWARD_SCALES = (1.0, 2.0, 5.0)
#: Bytes counted per vehicle for its random generator (a numpy Generator and its
#: PCG64 state: 0.9 kB measured with tracemalloc), in the memory check of ``num_envs``.
GENERATOR_MEMORY = 1024
#: The scenario keys the keywords set, by keyword: a loader error about one of them,
#: when the scenario does not set it itself, names the keyword.
KEYWORD_KEYS = {"controller.rate": "control_rate", "simulation.dt": "dt",
                "simulation.attitude": "body", "vehicle.preset": "vehicle",
                "simulation.duration": "max_episode_steps"}  # fmt: skip
#: The scenario tables the environment writes its keywords into.
_KEYWORD_TABLES = ("vehicle", "simulation", "controller", "setpoints", "initial")


#: The streams of a start that draws none (no turbulence, or the truth observed).
_NO_STREAMS = np.zeros(0, dtype=np.int64)


def _whole(name: str, value, minimum: int = 1) -> int:
    """Keyword ``name``: a whole number (int or numpy integer, not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be a whole number >= {minimum}, got {describe(value)}")
    return int(value)


def _positive(name: str, value, unit: str) -> float:
    """Keyword ``name``: a real number (not a bool), finite and > 0, in ``unit``."""
    number = math.nan
    if not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating):
        try:
            number = float(value)
        except OverflowError:  # an int beyond a float
            number = math.inf
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{name} must be a finite number > 0 ({unit}), got {describe(value)}")
    return number


def checked_seed(value, name: str = "seed") -> int | None:
    """A generator seed: None, or a whole number >= 0 (int or numpy integer, not a bool)."""
    if value is None:
        return None
    return _whole(name, value, minimum=0)


def _loaded(document: dict, scenario: dict, keywords: dict, name: str):
    """The RunSpec of ``document``; a loader error about a key a keyword set (and the
    user's ``scenario`` did not) names the keyword and its value."""
    try:
        return run_spec_from_dict(document, source="<environment>", name=name)
    except ScenarioFileError as error:
        keyword = KEYWORD_KEYS.get(error.key)
        table, _, key = (error.key or "").partition(".")
        given = isinstance(scenario.get(table), dict) and key in scenario[table]
        if keyword is None or given:
            raise
        raise ValueError(f"{keyword} = {describe(keywords[keyword])}: {error.reason}") from None


def _document(task: Task, vehicle, body, control_rate, dt, duration, scenario) -> dict:
    """The scenario document of an environment's model."""
    if not isinstance(scenario, dict):
        raise ValueError(f"scenario must be a dict of scenario tables, got {describe(scenario)}")
    for key, value in scenario.items():
        if not isinstance(key, str):
            raise ValueError(f"scenario: its keys must be table names (str), got {describe(key)}")
        if key in _KEYWORD_TABLES and not isinstance(value, dict):
            raise ValueError(f'scenario["{key}"] must be a dict (the [{key}] table), got '
                             f"{describe(value)}")  # fmt: skip
    document = {key: dict(value) if isinstance(value, dict) else value
                for key, value in scenario.items()}  # fmt: skip
    vehicle_table = document.setdefault("vehicle", {})
    vehicle_table.setdefault("preset", vehicle)
    simulation = document.setdefault("simulation", {})
    simulation.setdefault("dt", dt)
    simulation.setdefault("duration", duration)
    simulation.setdefault("attitude", body)
    document.setdefault("controller", {}).setdefault("rate", control_rate)
    # No setpoint step (the actions replace the controller): an episode may be shorter
    # than the seed's step time.
    document.setdefault("setpoints", {}).setdefault("step_time", 0.0)
    document.setdefault("initial", {}).setdefault("position", list(task.start))
    return document


class Episodes:
    """N vehicles flying episodes of one task: the state both environments share.

    Parameters
    ----------
    task : str
        A key of :data:`quadsim.envs.tasks.TASKS`.
    num_envs : int
        Number of vehicles (>= 1).
    vehicle, action_mode, attitude, observation, control_rate, dt, body, scenario,
    max_episode_steps, threads, precision
        See :mod:`quadsim.envs.environments`.
    """

    def __init__(self, task: str, num_envs: int = 1, *, vehicle: str = "crazyflie2",
                 action_mode: str = "thrust_rates", attitude: str = "matrix",
                 observation: str = "truth", control_rate: float = 100.0, dt: float = 0.001,
                 body: str = "quaternion",
                 scenario: dict | None = None, randomize: dict | None = None,
                 max_episode_steps: int | None = None,
                 threads: int | None = None, precision: str = "float64") -> None:  # fmt: skip
        # Every keyword checked here, by its name, before anything is built.
        if not isinstance(task, str) or task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {describe(task)}")
        if not isinstance(attitude, str) or attitude not in ("matrix", "quaternion"):
            raise ValueError(f"attitude must be 'matrix' or 'quaternion', got {describe(attitude)}")
        if not isinstance(observation, str) or observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {sorted(OBSERVATIONS)}, got "
                             f"{describe(observation)}")  # fmt: skip
        self.task = TASKS[task]
        keywords = {"control_rate": control_rate, "dt": dt, "body": body, "vehicle": vehicle}
        control_rate = _positive("control_rate", control_rate, "Hz")
        dt = _positive("dt", dt, "s")
        num_envs = _whole("num_envs", num_envs)
        if max_episode_steps is None:
            max_episode_steps = round(self.task.duration * control_rate)
            if max_episode_steps < 1:
                raise ValueError(f"control_rate = {describe(keywords['control_rate'])} Hz: not "
                                 f"one step in the task's {self.task.duration:g} s")  # fmt: skip
        self.max_episode_steps = _whole("max_episode_steps", max_episode_steps)
        keywords["max_episode_steps"] = self.max_episode_steps
        duration = (self.max_episode_steps + 1) / control_rate
        if duration / dt > MAX_SAMPLES:
            raise ValueError(f"max_episode_steps = {self.max_episode_steps}: {duration:g} s at "
                             f"dt = {dt:g} s is {duration / dt:.3g} plant steps, more than the "
                             f"{MAX_SAMPLES} a flight may have")  # fmt: skip
        scenario = {} if scenario is None else scenario
        document = _document(self.task, vehicle, body, control_rate, dt, duration, scenario)
        label = self.task.id.removeprefix("quadsim/")  # what the loader's errors name
        run = _loaded(document, scenario, keywords, label)
        n_random = 0 if not isinstance(randomize, dict) else len(randomize)
        self.fleet = Fleet(run, num_envs, action_mode, threads,
                           extra_memory=_vehicle_memory(attitude, observation, n_random),
                           observation=observation, precision=precision)  # fmt: skip
        #: The randomised parameters (quadsim.sweep.spec.RandomParameter), drawn per episode.
        self.randomized = () if randomize is None else _randomized(randomize, document, run,
                                                                   self.fleet)  # fmt: skip
        if any(varied_entry(p.path)[0] == "sensors" for p in self.randomized):
            # Drawn noise and bias are measured even when the scenario's sensors are off.
            self.fleet.measure_with_sensors()
        #: Each randomised parameter's value in each vehicle's episode, by path.
        self.parameters = {p.path: np.full(num_envs, np.nan) for p in self.randomized}
        self.attitude = attitude
        self.observation = observation  #: what the vehicles observe ("truth", "imu", "estimate")
        n = num_envs
        self.obs, self.reward, self.terminated = empty_outputs(n, attitude, observation)
        self.truncated = np.zeros(n, dtype=bool)
        self.steps = np.zeros(n, dtype=np.int64)  #: steps since each vehicle's reset
        self.action = np.zeros((n, 4))  #: the last action of each vehicle (normalised)
        self._held = np.zeros(n, dtype=bool)  # the vehicles the last step that restarted any did
        self.waypoint = np.zeros(n, dtype=np.int64)  #: index of each vehicle's target
        self._points = np.asarray(self.task.waypoints, dtype=float)
        self.target = np.repeat(self._points[:1], n, axis=0)
        #: The route left after each waypoint index (m), which the reward adds to the
        #: distance (Task.route_to_go); None for a task without waypoints to reach.
        self._to_go = self.task.route_to_go() if self.task.reach_radius > 0.0 else None
        self.target_velocity = np.zeros((n, 3))
        # The reference's rows, whose row at each vehicle's sample is its target; none
        # for a task without a trajectory.
        self._reference = np.zeros((0, layout.N_REFERENCE))
        if self.task.trajectory is not None:
            # The model with the tracking controller that gives the reference (no setpoints).
            tracked = {key: value for key, value in document.items() if key != "setpoints"}
            tracked.update(controller={"type": "geometric", "rate": control_rate},
                           trajectory=self.task.trajectory)  # fmt: skip
            chosen, scenario_, options = flight_triple(_loaded(tracked, scenario, keywords, label))
            reference = flight_arrays(chosen, scenario_, options).reference
            self._reference = np.ascontiguousarray(reference, dtype=float)
        onboard = self.fleet.onboard
        # Where the step observes the vehicles (and _observe_now after a reset or a restart).
        self.fleet.seen = Seen(
            on=True, euler=self.fleet.euler, matrix=attitude == "matrix",
            observing=OBSERVATIONS[observation], readings=onboard.readings,
            position=onboard.position, nominal=onboard.nominal, flown=onboard.flown_on,
            reference=self._reference, target=self.target, target_velocity=self.target_velocity,
            previous_action=self.action, box_low=np.asarray(self.task.box_low, float),
            box_high=np.asarray(self.task.box_high, float), scales=np.asarray(REWARD_SCALES),
            obs=self.obs, reward=self.reward, terminated=self.terminated,
            truncated=self.truncated, steps=self.steps, max_steps=self.max_episode_steps,
        )  # fmt: skip
        self.rngs = [seeding.np_random(None)[0] for _ in range(n)]
        # The Generators whose bitgen addresses are kept (_addresses_of), and the addresses.
        self._owners = list(self.rngs)
        self._addresses = bitgen_addresses(self._owners)
        first = np.zeros(1, dtype=np.int64)
        #: The action that holds the scenario's vehicle level and still (before randomisation).
        self.hover_action = self.fleet.hover_actions(first)[0]

    @property
    def size(self) -> int:
        """Number of vehicles."""
        return self.fleet.size

    def _start(self, rows: np.ndarray, seeds=None) -> None:
        """Put vehicles ``rows`` at the start of new episodes, drawn from their generators;
        ``seeds`` (one per row, or None) reseed them first."""
        # Each episode draws, from its vehicle's generator and in this order: 12 uniforms
        # for the start, two per randomised parameter, then the turbulence's stream, then
        # (observing the sensors) the sensors' stream.
        # The draws are compiled (quadsim._jit.bitgen): each is the Generator's own, a
        # call of its C function on its state, without a Python call per vehicle.
        units = np.empty((rows.size, 12 + 2 * len(self.randomized)))
        streams = np.empty(rows.size, np.int64) if self.fleet.turbulent else _NO_STREAMS
        sensing = self.observation != "truth"
        sensor_streams = np.empty(rows.size, np.int64) if sensing else _NO_STREAMS
        if seeds is not None:
            for row, seed in zip(rows, seeds, strict=True):
                if seed is not None:
                    self.rngs[row] = seeding.np_random(seed)[0]
        draw_starts(self._addresses_of(rows), units, streams, sensor_streams)
        for j, parameter in enumerate(self.randomized):
            for i, row in enumerate(rows):
                # One vehicle at a time, as a single environment draws it: numpy's vector
                # loops of log and cos may round otherwise than its scalar ones.
                value = parameter_values(parameter, units[i, 12 + 2 * j], units[i, 13 + 2 * j])
                self.parameters[parameter.path][row] = np.clip(value, *value_range(parameter))
        if self.randomized:
            self._write_parameters(rows)
        self.fleet.place(rows, self.task.initial_states(units), streams, sensor_streams)
        start_episodes(rows, self.fleet.start_actions, self.steps, self.waypoint, self.action)
        self._targets()  # the first waypoint's, or the reference's at sample 0

    def _addresses_of(self, rows: np.ndarray) -> np.ndarray:
        """The addresses of the ``bitgen_t`` of vehicles ``rows``' Generators (for
        :func:`~quadsim._jit.bitgen.draw_starts`), kept per vehicle: a Generator put in
        :attr:`rngs` since (a seed, ``QuadsimEnv.reset``) has its address read. The
        Generators are held by :attr:`rngs` and by the list the addresses were read from."""
        rngs, owners, addresses = self.rngs, self._owners, self._addresses
        for row in rows.tolist():
            if rngs[row] is not owners[row]:
                owners[row] = rngs[row]
                addresses[row] = bitgen_addresses((rngs[row],))[0]
        return addresses[rows]

    def _write_parameters(self, rows: np.ndarray) -> None:
        """Give vehicles ``rows`` the parameter values of their new episodes."""
        inputs = self.fleet.parameters(rows)
        columns = {path: values[rows] for path, values in self.parameters.items()}
        valid = _write_columns(inputs, self.fleet.options, columns)
        if valid is None or not valid.all():
            row = rows[0] if valid is None else rows[np.flatnonzero(~valid)[0]]
            drawn = ", ".join(f"{path} = {values[row]:.6g}" for path, values in
                              self.parameters.items())  # fmt: skip
            raise ValueError(f"randomize: vehicle {row} drew {drawn}, a model the environment "
                             "cannot fly (drag or sensor noise switched off, or a singular "
                             "mixer)")  # fmt: skip
        self.fleet.set_parameters(rows, inputs)

    def reset(self, seeds=None) -> None:
        """Start new episodes of every vehicle and observe them; ``seeds`` as for :meth:`step`."""
        self._start(np.arange(self.size), seeds)
        self._observe()
        self.reward[:] = 0.0
        self.truncated[:] = False

    def _targets(self) -> None:
        """The target point and velocity of every vehicle now."""
        if self._reference.shape[0] > 0:
            reference_targets(self.fleet.sample, self._reference, self.target,
                              self.target_velocity)  # fmt: skip
        elif len(self._points) > 1:
            self.target[:] = self._points[np.minimum(self.waypoint, len(self._points) - 1)]

    def _observe(self) -> None:
        with numba_threads(self.fleet.threads):
            self._observe_now()

    def _observe_now(self) -> None:
        """:meth:`_observe` in the numba thread count the caller set."""
        fleet = self.fleet
        seen = fleet.seen
        observe_fleet(
            fleet.x, seen.euler, seen.matrix, seen.observing, seen.readings, seen.position,
            seen.nominal, seen.flown, seen.target, seen.target_velocity, seen.previous_action,
            fleet.status, seen.box_low, seen.box_high, seen.scales, seen.obs, seen.reward,
            seen.terminated,
        )  # fmt: skip

    def step(self, actions: np.ndarray, restart: np.ndarray | None = None) -> None:
        """Apply normalised ``actions`` (N, 4, a float array) for one period; then observe
        every vehicle.

        Vehicles ``restart`` (indices) start new episodes instead, their actions ignored:
        they are observed at their start, with reward 0 and neither flag (Gymnasium's
        next-step autoreset), in the same compiled calls as the others.

        Raises
        ------
        ValueError
            Before anything changes, when an entry of ``actions`` is not finite or lies
            beyond [-1, 1] (by more than a rounding's worth, which is clipped).
        """
        restarting = restart is not None and restart.size > 0
        held = self._held if restarting else None  # None: the fleet's mask of none
        if restarting:
            held[:] = False
            held[restart] = True
        fleet = self.fleet
        # Checked before any is taken, in the same compiled call: a refused action changes
        # nothing, the restarts pending included.
        if not fleet.take_actions(actions, held, self.action):
            raise ValueError("action: every entry must be finite and within [-1, 1]")
        if restarting:
            # After the actions: a restarting vehicle kept its last one (held), and its new
            # episode's start gives it the hover action.
            self._start(restart)
        with numba_threads(fleet.threads):
            # Which observes every vehicle at its target now, and ends the step of its
            # episode (quadsim.engine.env_observe.end_step: a held one's reward 0, no flag).
            fleet.advance(held)
        if self._to_go is not None:
            # exp(-(d + L) / s_p) = exp(-d / s_p) exp(-L / s_p): the route left after the
            # target joins the observed distance d (0 stays 0 for a termination).
            self.reward *= np.exp(-self._to_go[self.waypoint] / REWARD_SCALES[0])
        if self.task.reach_radius > 0.0:
            distance = np.linalg.norm(self.fleet.x[:, :3] - self.target, axis=1)
            reached = (distance < self.task.reach_radius) & ~self.terminated & (
                self.waypoint < len(self._points)
            )  # fmt: skip
            if restarting:
                reached &= ~held
            self.reward[reached] += self.task.reach_bonus
            self.waypoint[reached] += 1
            self._targets()

    def restart(self, rows: np.ndarray) -> None:
        """Start vehicles ``rows`` (indices) on new episodes within the step that ended
        theirs (same-step autoreset) and observe them at their start.

        Each new episode is the one :meth:`step` would start with ``restart=rows`` at the
        next step: the same draws from the vehicle's generator, the same observation. The
        step's rewards and flags stay as they are, and so do the other vehicles'
        observations: observing all of them again would show a target that a waypoint
        reached at this step has moved since the step observed them.
        """
        obs, reward, terminated = self.obs.copy(), self.reward.copy(), self.terminated.copy()
        self._start(rows)
        self._observe()
        kept = np.ones(self.size, dtype=bool)
        kept[rows] = False
        self.obs[kept] = obs[kept]
        self.reward[:] = reward
        self.terminated[:] = terminated

    def info(self, row: int) -> dict:
        """What a vehicle's episode is at: its time (s), status and waypoint, and the
        values of its randomised parameters (``"parameters"``, by path) if any."""
        info = {
            "t": float(self.fleet.sample[row] * self.fleet.dt),
            "status": Status.label_of(self.fleet.status[row]),
            "waypoint": int(self.waypoint[row]),
        }
        if self.parameters:
            info["parameters"] = {path: float(v[row]) for path, v in self.parameters.items()}
        return info


#: The arrays an environment's randomised parameters may be written into
#: (quadsim.sweep.vary.varied_entry): the vehicle, the gains, the drag, the sensors.
RANDOMIZED_ARRAYS = ("par", "gains", "phys", "sensors")


def _vehicle_memory(attitude: str, observation: str, n_random: int) -> int:
    """Bytes :class:`Episodes` holds per vehicle besides its fleet (for the memory check):
    the observation, reward, flags, step count, action, waypoint, targets, the drawn
    parameters and a reset's uniforms and streams (8-byte numbers, the flags 1 byte), its
    generator."""
    entries = 4 * observation_size(attitude, observation)
    numbers = 1 + 1 + 4 + 1 + 3 + 3 + n_random + (12 + 2 * n_random) + 1
    numbers += observation != "truth"  # the sensors' stream
    return entries + 8 * numbers + 3 + GENERATOR_MEMORY


def _write_columns(inputs, options, columns: dict) -> np.ndarray | None:
    """:func:`quadsim.sweep.vary.write_values` of ``columns`` into ``inputs``, but for the
    sensors' noise and bias, written as they are: the fleet measures with them whether the
    scenario's sensors are on or off (:meth:`~quadsim.sim.fleet.Fleet.measure_with_sensors`),
    so a draw that switches them on or off flies the same compiled model."""
    sensors = {path: values for path, values in columns.items()
               if varied_entry(path)[0] == "sensors"}  # fmt: skip
    for path, values in sensors.items():
        inputs.sensors.reshape(inputs.size, -1)[:, varied_entry(path)[1]] = values
    return write_values(inputs, options, {p: v for p, v in columns.items() if p not in sensors})


def _corners(random: tuple) -> list[dict]:
    """The draws at the joint extremes of the parameters that the checks couple: every
    corner of the vehicle's randomised fields (its mixer, hover speed and inertia checks
    read several at once), the others at their lowest; then every parameter at its
    lowest, and every one at its highest (the drag must stay on, and with wind some of
    it must act on the vehicle)."""
    ends = {p.path: value_range(p) for p in random}
    vehicle = [path for path in ends if varied_entry(path)[0] == "par"]
    lowest = {path: low for path, (low, _) in ends.items()}
    corners = []
    for number in range(2 ** len(vehicle)) if len(vehicle) > 1 else ():
        corner = dict(lowest)
        for bit, path in enumerate(vehicle):
            corner[path] = ends[path][(number >> bit) & 1]
        corners.append(corner)
    return [*corners, lowest, {path: high for path, (_, high) in ends.items()}]


def _randomized(randomize, document: dict, run, fleet: Fleet) -> tuple:
    """The checked random parameters of keyword ``randomize`` (see the module docstring).

    Beyond the sweep's checks (each parameter's extremes alone, with the scenario loader),
    the draws at the corners of :func:`_corners` are checked jointly, by the loader and by
    what a reset does with them (:func:`_write_columns`), so that no draw within the
    ranges makes a model that a reset cannot fly.
    """
    spec = randomisation(randomize, document, "<environment>", "randomize")
    for parameter in spec.random:
        entry = varied_entry(parameter.path)
        if entry is None or entry[0] not in RANDOMIZED_ARRAYS:
            raise ValueError(
                f'<environment>: randomize."{parameter.path}": not drawn per episode; an '
                "environment draws vehicle.*, controller.gains.*, aerodynamics.*[i] and "
                "sensors.noise.* / sensors.bias.*"
            )
    corners = _corners(spec.random)
    inputs = fleet.parameters(np.zeros(len(corners), dtype=np.int64))
    columns = {p.path: np.array([corner[p.path] for corner in corners]) for p in spec.random}
    valid = _write_columns(inputs, fleet.options, columns)
    for i, corner in enumerate(corners):
        values = ", ".join(f"{path} = {value:.6g}" for path, value in corner.items())
        try:
            flight_run_spec(spec, corner, 0)
        except ScenarioFileError as error:
            raise ValueError(f"<environment>: randomize: the corner of the draws {values}: "
                             f"{error.key}: {error.reason}") from None  # fmt: skip
        if valid is None:
            raise ValueError(
                f"<environment>: randomize: the corner of the draws {values} switches the "
                "drag on or off against the scenario's: give every vehicle some drag "
                "(scenario aerodynamics) or none"
            )
        if not valid[i]:
            raise ValueError(f"<environment>: randomize: the corner of the draws {values}: "
                             "a model the environment cannot fly (a singular mixer, or wind "
                             "with no drag to act through)")  # fmt: skip
    return spec.random
