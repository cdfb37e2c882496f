"""Gymnasium environments on the compiled core: :class:`QuadsimEnv` and :class:`QuadsimVectorEnv`.

Both are one :class:`Episodes` of N vehicles (N = 1 for the single
environment): the vehicles step, and are observed, rewarded and their episodes' steps
counted, in one compiled call (:func:`quadsim.engine.env_kernel.step_envs`; after a reset,
:func:`quadsim.engine.env_observe.observe_fleet`). Vehicle i of a vector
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

from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadsim.envs.episodes import Episodes, checked_seed
from quadsim.envs.observe import (
    observation_bounds,
)
from quadsim.io.table_reader import describe
from quadsim.sim.fleet import Fleet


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
        super().reset(seed=checked_seed(seed))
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
            first = checked_seed(seed)
            seeds = [None] * n if first is None else [first + i for i in range(n)]
        elif isinstance(seed, list | tuple | np.ndarray):
            seeds = [checked_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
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
