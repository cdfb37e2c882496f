"""Gymnasium environments on the compiled core: :class:`QuadsimEnv` and :class:`QuadsimVectorEnv`.

Both are one :class:`Episodes` of N vehicles (N = 1 for the single
environment): the vehicles step in one compiled call
(:func:`quadsim.engine.env_kernel.step_envs`) and are observed and rewarded in
another (:func:`quadsim.envs.observe.observe_fleet`). Vehicle i of a vector
environment reset with ``seed=s`` draws its episodes from the generator of
seed ``s + i``, as Gymnasium's ``SyncVectorEnv`` seeds its copies, so its
episodes are those of a single environment reset with ``seed=s + i``.

Keywords of every task (``gymnasium.make(id, **keywords)``):

vehicle : str
    A preset or a vehicle of the library (``quadsim vehicles``); default
    ``"crazyflie2"``, with its rotors (limits and lag), drag and the ground.
action_mode : str
    A key of :data:`quadsim.sim.fleet.ACTION_MODES`; default ``"thrust_rates"``.
attitude : str
    The observation's attitude: ``"matrix"`` (default) or ``"quaternion"``.
observation : str
    What the vehicle observes: ``"truth"`` (default), ``"imu"`` (its onboard sensors'
    readings: the position fix's error, the accelerometer, the gyroscope) or
    ``"estimate"`` (the truth's layout from the ESKF's estimate on them, which the
    action modes' inner loops then fly on too), from the scenario's ``[sensors.*]``
    (the IMU at the control rate; docs/rl.md). Reward and termination stay the truth's.
control_rate : float
    Steps per second (Hz); default 100. The plant steps at ``dt``.
dt : float
    Plant step (s); default 0.001. ``1 / control_rate`` must be a whole number of them.
body : str
    ``"quaternion"`` (default) or ``"euler"`` (the seed's body, which stops at gimbal lock).
scenario : dict
    Further tables of the scenario schema (docs/scenarios.md) merged into the
    model: ``aerodynamics``, ``wind`` (its events and its turbulence), ``sensors``
    (noise on what the action modes' inner loops measure), ``actuator``, ``ground``...
randomize : dict
    Domain randomisation: parameter paths of the scenario schema to
    distributions, in the syntax of a sweep's ``[random]`` table
    (docs/sweeps.md), e.g. ``{"vehicle.mass": {"uniform": [-0.2, 0.2],
    "relative": True}}``. Each vehicle draws new values at the start of every
    episode, from its generator. Any path a sweep writes straight into the
    arrays, of the vehicle (``vehicle.*``), the inner loops' gains
    (``controller.gains.*``), the drag (``aerodynamics.*[i]``) and the sensors
    (``sensors.noise.*``, ``sensors.bias.*``). Normal draws are kept within
    4 standard deviations. Checked once, here, as a sweep spec is, and at the joint
    extremes of the parameters that the checks couple, so that no reset can fail on a
    value drawn (docs/rl.md). Drawn sensor noise and bias are measured whether or not
    the scenario's sensors are on.
max_episode_steps : int
    Steps before truncation; default the task's duration times the control rate.
threads : int
    numba threads a step runs on; default all. On a loaded machine fewer can be
    faster: each step's parallel loops wait for their slowest thread.
precision : str
    ``"float64"`` (default) or ``"float32"``: the float type of the vehicles' states and
    of the plant steps, where a step spends its arithmetic; the once-a-period control
    sample (the action modes' inner loops, the sensors, the estimator) computes in
    float64 either way, and the observations are float32 in both (docs/rl.md).

Each keyword is checked when the environment is made, by its own name: a value
of the wrong type or out of range is a one-line ``ValueError`` naming it, as is
``num_envs`` beyond the memory budget
(:func:`quadsim.sim.fleet.check_fleet_memory`, before anything is allocated).
An action that is not an array of real numbers of the action space's shape is
refused the same way, and so is a step before the first ``reset()``.
"""

from __future__ import annotations

import math
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim.engine.env_kernel import actions_within
from quadsim.engine.env_onboard import OBSERVATIONS
from quadsim.envs.observe import (
    empty_outputs,
    observation_bounds,
    observation_size,
    observe_fleet,
)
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


def _seed(value, name: str = "seed") -> int | None:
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
        See the module docstring.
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
        self._reference = None
        if self.task.trajectory is not None:
            # The model with the tracking controller that gives the reference (no setpoints).
            tracked = {key: value for key, value in document.items() if key != "setpoints"}
            tracked.update(controller={"type": "geometric", "rate": control_rate},
                           trajectory=self.task.trajectory)  # fmt: skip
            chosen, scenario_, options = flight_triple(_loaded(tracked, scenario, keywords, label))
            self._reference = flight_arrays(chosen, scenario_, options).reference
        self._box = (np.asarray(self.task.box_low, float), np.asarray(self.task.box_high, float))
        self._scales = np.asarray(REWARD_SCALES)
        self.rngs = [seeding.np_random(None)[0] for _ in range(n)]
        first = np.zeros(1, dtype=np.int64)
        #: The action that holds the scenario's vehicle level and still (before randomisation).
        self.hover_action = self.fleet.normalised(self.fleet.hover_rows(first), first)[0]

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
        units = np.empty((rows.size, 12 + 2 * len(self.randomized)))
        streams = np.zeros(rows.size, dtype=np.int64)
        sensing = self.observation != "truth"
        sensor_streams = np.zeros(rows.size, dtype=np.int64) if sensing else None
        for i, row in enumerate(rows):
            if seeds is not None and seeds[i] is not None:
                self.rngs[row] = seeding.np_random(seeds[i])[0]
            rng = self.rngs[row]
            units[i] = rng.random(units.shape[1])
            if self.fleet.turbulent:
                streams[i] = rng.integers(0, 2**63)
            if sensing:
                sensor_streams[i] = rng.integers(0, 2**63)
            for j, parameter in enumerate(self.randomized):
                # One vehicle at a time, as a single environment draws it: numpy's vector
                # loops of log and cos may round otherwise than its scalar ones.
                value = parameter_values(parameter, units[i, 12 + 2 * j], units[i, 13 + 2 * j])
                self.parameters[parameter.path][row] = np.clip(value, *value_range(parameter))
        if self.randomized:
            self._write_parameters(rows)
        self.fleet.place(rows, self.task.initial_states(units[:, :12]), streams, sensor_streams)
        self.steps[rows] = 0
        self.waypoint[rows] = 0
        self.action[rows] = self.fleet.normalised(self.fleet.hover_rows(rows), rows)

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
        if self._reference is not None:
            samples = np.minimum(self.fleet.sample, self._reference.shape[0] - 1)
            position = slice(layout.REF_POSITION, layout.REF_POSITION + 3)
            velocity = slice(layout.REF_VELOCITY, layout.REF_VELOCITY + 3)
            self.target[:] = self._reference[samples, position]
            self.target_velocity[:] = self._reference[samples, velocity]
        elif len(self._points) > 1:
            self.target[:] = self._points[np.minimum(self.waypoint, len(self._points) - 1)]

    def _observe(self) -> None:
        with numba_threads(self.fleet.threads):
            self._observe_now()

    def _observe_now(self) -> None:
        """:meth:`_observe` in the numba thread count the caller set."""
        fleet = self.fleet
        onboard = fleet.onboard
        observe_fleet(
            fleet.x, fleet.euler, self.attitude == "matrix", OBSERVATIONS[self.observation],
            onboard.readings, onboard.position, onboard.nominal, onboard.flown_on, self.target,
            self.target_velocity, self.action, fleet.status, self._box[0], self._box[1],
            self._scales, self.obs, self.reward, self.terminated,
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
        if not actions_within(actions):
            raise ValueError("action: every entry must be finite and within [-1, 1]")
        restarting = restart is not None and restart.size > 0
        held = self._held if restarting else None  # None: the fleet's mask of none
        if restarting:
            self._start(restart)
            held[:] = False
            held[restart] = True
        fleet = self.fleet
        fleet.take_actions(actions, held, self.action)
        with numba_threads(fleet.threads):
            fleet.advance(held)
            self.steps += 1
            self._targets()
            self._observe_now()
        if self._to_go is not None:
            # exp(-(d + L) / s_p) = exp(-d / s_p) exp(-L / s_p): the route left after the
            # target joins the observed distance d (0 stays 0 for a termination).
            self.reward *= np.exp(-self._to_go[self.waypoint] / self._scales[0])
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
        np.greater_equal(self.steps, self.max_episode_steps, out=self.truncated)
        self.truncated[self.terminated] = False
        if restarting:
            self.steps[held] = 0
            self.reward[held] = 0.0
            self.terminated[held] = False
            self.truncated[held] = False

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
        self._targets()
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


def _spaces(episodes: Episodes) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one vehicle."""
    high = observation_bounds(episodes.attitude, episodes.observation)
    observation = spaces.Box(-high, high, dtype=np.float32)
    action = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    return observation, action


def _checked_actions(actions, shape: tuple) -> np.ndarray:
    """Actions as a float array of ``shape`` (float32 and float64 as given, not copied; other
    real numbers as float64), refused with a ValueError when they are not real numbers
    (floats or integers: not complex, bool, object, str or a dict). Their values are checked
    by :meth:`Episodes.step` in the compiled pass that takes them."""
    try:
        values = np.asarray(actions)
    except (TypeError, ValueError):  # a ragged nesting of sequences
        values = None
    if values is None or values.dtype.kind not in "fiu":
        plain = values is None or (values.dtype.kind == "O" and not isinstance(actions, np.ndarray))
        what = type(actions).__name__ if plain else f"{values.dtype} values"
        raise ValueError(f"action: expected real numbers (an array of shape {shape}), got {what}")
    if values.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {values.shape}")
    if values.dtype not in _ACTION_DTYPES:
        values = values.astype(float)
    # One compiled variant per dtype: C order (a copy only of an array in any other).
    return np.ascontiguousarray(values)


#: The action dtypes the compiled pass takes as they are (one variant each).
_ACTION_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


class _OnEpisodes:
    """What both environments show of their :class:`Episodes` (``self._episodes``)."""

    _episodes: Episodes

    @property
    def fleet(self) -> Fleet:
        """The vehicles' :class:`~quadsim.sim.fleet.Fleet` (states, parameters, action map)."""
        return self._episodes.fleet

    @property
    def hover_action(self) -> np.ndarray:
        """The action that holds a level vehicle at rest (normalised), one vehicle's (4,)."""
        return self._episodes.hover_action.astype(np.float32)


class QuadsimEnv(_OnEpisodes, gymnasium.Env):
    """One vehicle flying a task.

    Made by ``gymnasium.make("quadsim/<Task>-v<version>", **keywords)`` (or as
    ``QuadsimEnv(task, **keywords)``); the keywords, observation, reward and
    terminations are in docs/rl.md and the docstring of
    ``quadsim.envs.environments``.
    """

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, task: str = "Hover", **keywords) -> None:
        self._episodes = Episodes(task, 1, **keywords)
        self.observation_space, self.action_space = _spaces(self._episodes)
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: a start drawn from the task's distribution.

        Parameters
        ----------
        seed : int, optional
            Seeds the environment's generator (a whole number >= 0); None keeps
            the generator (Gymnasium's rule: a fresh one on the first reset).
        options : dict, optional
            Not used.

        Returns
        -------
        observation : numpy.ndarray
            float32, in the order of docs/rl.md.
        info : dict
            ``t`` (s), ``status`` and ``waypoint``, and with ``randomize`` the
            episode's drawn ``parameters`` by path.
        """
        super().reset(seed=_seed(seed))
        episodes = self._episodes
        episodes.rngs[0] = self.np_random
        episodes.reset()
        self._started = True
        return episodes.obs[0].copy(), episodes.info(0)

    def step(self, action):
        """Fly one control period (1 / ``control_rate`` s) with ``action``.

        Parameters
        ----------
        action : array_like, shape (4,)
            Real numbers in [-1, 1], read by the ``action_mode``.

        Returns
        -------
        observation : numpy.ndarray
        reward : float
        terminated : bool
            The vehicle touched the ground, left the box or its state stopped
            being finite.
        truncated : bool
            ``max_episode_steps`` were flown.
        info : dict
            As :meth:`reset` gives it.

        Raises
        ------
        gymnasium.error.ResetNeeded
            Before the first ``reset()`` and after an episode ended.
        ValueError
            For an action that is not real numbers of shape (4,) within [-1, 1].
        """
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        episodes = self._episodes
        episodes.step(_checked_actions(action, (4,))[None])
        terminated, truncated = bool(episodes.terminated[0]), bool(episodes.truncated[0])
        if terminated or truncated:
            self._started = False
        return (episodes.obs[0].copy(), float(episodes.reward[0]), terminated, truncated,
                episodes.info(0))  # fmt: skip


#: The autoreset modes of :class:`QuadsimVectorEnv` (Gymnasium's DISABLED is not one: it
#: needs a reset of chosen vehicles, which the vector env's ``reset`` does not take).
AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(value) -> AutoresetMode:
    """Keyword ``autoreset_mode``: one of :data:`AUTORESET_MODES` or its string value."""
    for mode in AUTORESET_MODES:
        if value is mode or (isinstance(value, str) and value == mode.value):
            return mode
    choices = ", ".join(f"AutoresetMode.{mode.name} ({mode.value!r})" for mode in AUTORESET_MODES)
    raise ValueError(f"autoreset_mode must be {choices}, got {describe(value)}")


def _masked(infos: dict, mask: np.ndarray) -> dict:
    """``infos`` (each entry an array over the vehicles, or a dict of them) as Gymnasium's
    ``VectorEnv._add_info`` gathers the infos of the vehicles ``mask``: their values, zeros
    elsewhere, and beside each key ``_key`` the mask."""
    gathered = {}
    for key, value in infos.items():
        if isinstance(value, dict):
            gathered[key] = _masked(value, mask)
        else:
            gathered[key] = np.zeros_like(value)
            gathered[key][mask] = value[mask]
        gathered[f"_{key}"] = mask.copy()
    return gathered


class QuadsimVectorEnv(_OnEpisodes, VectorEnv):
    """``num_envs`` vehicles flying a task in one compiled call per step, with
    Gymnasium's next-step (default) or same-step autoreset.

    Made by ``gymnasium.make_vec(id, num_envs=N, **keywords)`` with
    ``vectorization_mode="vector_entry_point"`` and ``id`` ``"quadsim/<Task>-v<version>"``;
    the keywords are those of :class:`QuadsimEnv`, and ``autoreset_mode``: a
    ``gymnasium.vector.AutoresetMode`` of :data:`AUTORESET_MODES` or its string value
    (``"NextStep"``, ``"SameStep"``), which ``metadata["autoreset_mode"]`` gives; and
    ``copy``: with True (the default, as Gymnasium's ``SyncVectorEnv`` has it) ``reset`` and
    ``step`` return copies of the observations, rewards, flags and infos' arrays; with False
    the environment's own arrays, which the next ``step`` or ``reset`` overwrites in place
    (nothing is allocated per step but the infos' dict and, when episodes end in same-step
    mode, their final entries).
    """

    metadata: ClassVar[dict] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task: str = "Hover", num_envs: int = 1, *,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 copy: bool = True, **keywords) -> None:  # fmt: skip
        mode = _autoreset_mode(autoreset_mode)
        if not isinstance(copy, bool | np.bool_):
            raise ValueError(f"copy must be True or False, got {describe(copy)}")
        self._copy = bool(copy)
        # The instance's own dict: the class's is every instance's, whatever its mode.
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self._episodes = Episodes(task, num_envs, **keywords)
        self.num_envs = self._episodes.size
        self.single_observation_space, self.single_action_space = _spaces(self._episodes)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._ended = np.zeros(self.num_envs, dtype=bool)  # the step's scratch
        self._t = np.zeros(self.num_envs)  # the infos' times
        self._started = False  # as the single env: no step before the first reset()

    def reset(self, *, seed=None, options: dict | None = None):
        """Start an episode for every vehicle.

        Parameters
        ----------
        seed : int or sequence of int, optional
            One whole number s >= 0 seeds vehicle i with s + i (its episodes are
            those of a single environment reset with ``seed=s + i``); a sequence
            gives each vehicle its own; None keeps the generators.
        options : dict, optional
            Not used.

        Returns
        -------
        observations : numpy.ndarray
            (num_envs, n) float32.
        infos : dict
            ``t`` (s), ``status`` and ``waypoint`` of every vehicle, and with
            ``randomize`` the drawn ``parameters`` by path, each an array.
        """
        n = self.num_envs
        if seed is None or isinstance(seed, int | np.integer):
            first = _seed(seed)
            seeds = [None] * n if first is None else [first + i for i in range(n)]
        elif isinstance(seed, list | tuple | np.ndarray):
            seeds = [_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
            if len(seeds) != n:
                raise ValueError(f"seed: expected {n} seeds, got {len(seeds)}")
            first = None
        else:
            raise ValueError(f"seed must be a whole number >= 0, a list of {n} of them (or "
                             f"None) or None, got {describe(seed)}")  # fmt: skip
        # VectorEnv.reset seeds the vector env's own generator and takes one int only: a
        # list of seeds (one per vehicle, as SyncVectorEnv takes) leaves that one unseeded.
        super().reset(seed=first)
        self._episodes.reset(seeds)
        self._autoreset[:] = False
        self._started = True
        return self._out(self._episodes.obs), self._infos()

    def step(self, actions):
        """Fly one control period of every vehicle.

        Next-step autoreset (the default): a vehicle whose episode ended at the step
        before starts a new one instead, its action ignored, with reward 0 and neither
        flag. Same-step autoreset: a vehicle whose episode ends at this step starts the
        new one within it (the episode next-step autoreset would start for it at the
        following step); its observation and info are the new episode's start, its
        reward and flags the step's, and as Gymnasium's ``SyncVectorEnv`` gives them,
        ``infos["final_obs"]`` (an object array: the last observation of the vehicles
        that ended, None elsewhere) and ``infos["final_info"]`` (their infos, zero
        elsewhere, each key with its mask ``_key``), with the masks
        ``infos["_final_obs"]`` and ``infos["_final_info"]``. Neither entry is there
        when no episode ended.

        Parameters
        ----------
        actions : array_like, shape (num_envs, 4)
            Real numbers in [-1, 1], read by the ``action_mode``.

        Returns
        -------
        observations, rewards, terminations, truncations : numpy.ndarray
            One row or entry per vehicle, as :meth:`QuadsimEnv.step` gives them.
        infos : dict
            As :meth:`reset` gives them (and the final entries above).

        Raises
        ------
        gymnasium.error.ResetNeeded
            Before the first ``reset()``.
        ValueError
            For actions that are not real numbers of shape (num_envs, 4) within [-1, 1].
        """
        if not self._started:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        episodes = self._episodes
        actions = _checked_actions(actions, (self.num_envs, 4))
        # Next-step autoreset: the vehicles whose episode ended start again, actions ignored
        # (in same-step mode none is left to).
        episodes.step(actions, restart=np.flatnonzero(self._autoreset))
        ended = np.logical_or(episodes.terminated, episodes.truncated, out=self._ended)
        if self.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP:
            self._autoreset[:] = ended
            infos = self._infos()
        else:
            infos = self._restarted(np.flatnonzero(ended))
        out = self._out
        return (out(episodes.obs), out(episodes.reward), out(episodes.terminated),
                out(episodes.truncated), infos)  # fmt: skip

    def _out(self, array: np.ndarray) -> np.ndarray:
        """What ``reset`` and ``step`` return of one of the episodes' arrays (``copy``)."""
        return array.copy() if self._copy else array

    def _restarted(self, rows: np.ndarray) -> dict:
        """Same-step autoreset of vehicles ``rows``: their new episodes started, and the
        infos after it, with the final entries of the episodes that ended (see :meth:`step`)."""
        if rows.size == 0:
            return self._infos()
        episodes = self._episodes
        ended = np.zeros(self.num_envs, dtype=bool)
        ended[rows] = True
        final_obs = np.full(self.num_envs, None, dtype=object)
        for row in rows:
            final_obs[row] = episodes.obs[row].copy()
        final_info = _masked(self._infos(), ended)
        episodes.restart(rows)
        return {**self._infos(), "final_obs": final_obs, "_final_obs": ended,
                "final_info": final_info, "_final_info": ended.copy()}  # fmt: skip

    def _infos(self) -> dict:
        episodes = self._episodes
        fleet = episodes.fleet
        out = self._out
        t = self._t  # sample * dt, without numpy's cast buffer
        t[:] = fleet.sample
        t *= fleet.dt
        infos = {"t": out(t), "status": out(fleet.status),
                 "waypoint": out(episodes.waypoint)}  # fmt: skip
        if episodes.parameters:
            infos["parameters"] = {path: out(v) for path, v in episodes.parameters.items()}
        return infos


def make_env(task: str):
    """The entry point of task ``task`` for :func:`gymnasium.register`."""

    def entry(**keywords):
        return QuadsimEnv(task, **keywords)

    return entry


def make_vector_env(task: str):
    """The vector entry point of task ``task`` for :func:`gymnasium.register`."""

    def entry(num_envs: int = 1, **keywords):
        return QuadsimVectorEnv(task, num_envs, **keywords)

    return entry
