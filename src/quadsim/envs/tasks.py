"""The tasks of the environments: where a vehicle starts and what it must do.

A task is one :class:`Task` record of :data:`TASKS`; the environments
(:mod:`quadsim.envs.environments`) are the same code for every task. Positions
are in metres in the Earth frame, z up, the ground at z = 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from quadsim.engine.env_kernel import start_states

#: Start distribution shared by the tasks: half-widths of a uniform draw around the task's
#: start point, level and at rest, in the 12-entry Euler-angle layout (layout.STATE_NAMES):
#: position 0.5 m, velocity 0.5 m/s, roll and pitch 0.3 rad, any yaw, body rates 0.5 rad/s.
START_SPREAD = np.array([0.5] * 3 + [0.5] * 3 + [0.3, 0.3, math.pi] + [0.5] * 3)


@dataclass(frozen=True)
class Task:
    """One task: its start distribution, its targets, its box and its length.

    Attributes
    ----------
    name : str
        The id's task part (``quadsim/<name>-v<version>``).
    doc : str
        One sentence: what the vehicle must do.
    start : tuple of float
        Centre of the start distribution (m).
    duration : float
        Episode length before truncation (s).
    box_low, box_high : tuple of float
        The box a vehicle must stay in (m); leaving it terminates.
    waypoints : tuple of tuple of float
        The points to visit in order (Waypoints), or the one point to hold (Hover).
    reach_radius : float
        Distance (m) at which a waypoint counts as reached and the next one is
        the target; reaching one adds :attr:`reach_bonus` to that step's reward.
    trajectory : dict or None
        A ``[trajectory]`` table of the scenario schema to follow (Track).
    version : int
        The id's version: raised whenever what an episode rewards changes, so that a
        result quoted with an id stays that task's.
    """

    name: str
    doc: str
    start: tuple = (0.0, 0.0, 1.0)
    duration: float = 5.0
    box_low: tuple = (-3.0, -3.0, 0.0)
    box_high: tuple = (3.0, 3.0, 4.0)
    waypoints: tuple = ((0.0, 0.0, 1.0),)
    reach_radius: float = 0.0
    reach_bonus: float = 0.0
    trajectory: dict | None = field(default=None)
    version: int = 0

    @property
    def id(self) -> str:
        """The Gymnasium id, ``quadsim/<name>-v<version>``."""
        return f"quadsim/{self.name}-v{self.version}"

    def route_to_go(self) -> np.ndarray:
        """(len(waypoints) + 1,) the route's length (m) left after each waypoint index: the
        legs from waypoint k to the last, 0 from the last on (the index past it included).

        The reward's distance is the distance to the waypoint of the moment plus this
        (:meth:`quadsim.envs.episodes.Episodes.step`): reaching a waypoint then does not
        raise the distance the reward sees, as the distance to the next waypoint alone
        would.
        """
        points = np.asarray(self.waypoints, dtype=float)
        legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
        # to_go[k] = legs[k] + ... + legs[-1]; 0 at the last waypoint and past it.
        return np.concatenate((np.cumsum(legs[::-1])[::-1], [0.0, 0.0]))

    def initial_states(self, units: np.ndarray) -> np.ndarray:
        """Starts in the 12-entry Euler-angle layout, one per row of ``units`` (C-ordered rows
        of 12 or more uniforms in [0, 1) from a vehicle's generator, whose first 12 are read):
        uniform within :data:`START_SPREAD` of the task's start point, level and at rest."""
        # -1 + 2 u: numpy's uniform(-1, 1) of the same draws, to the bit (compiled: one call).
        return start_states(self._centre, START_SPREAD, units)

    @functools.cached_property
    def _centre(self) -> np.ndarray:
        """The start point at rest and level, in the 12-entry layout (kept: an episode's
        start reads it)."""
        return np.concatenate((self.start, np.zeros(9)))


#: The tasks, by name.
TASKS = {
    "Hover": Task(
        name="Hover",
        doc="reach and hold the point (0, 0, 1) m from a random start around it",
    ),
    "Waypoints": Task(
        name="Waypoints",
        doc="visit (1, 0, 1), (1, 1, 1.5), (0, 1, 1) and (0, 0, 1) m in order, then hold the last",
        start=(0.0, 0.0, 1.0),
        duration=10.0,
        waypoints=((1.0, 0.0, 1.0), (1.0, 1.0, 1.5), (0.0, 1.0, 1.0), (0.0, 0.0, 1.0)),
        reach_radius=0.2,
        reach_bonus=10.0,
        # v0 rewarded the distance to the next waypoint alone, so reaching one made the
        # reward fall (the next is over 1 m away): learnt policies held 0.2 m short of the
        # first (docs/rl.md).
        version=1,
    ),
    "Track": Task(
        name="Track",
        doc="follow a 2 m figure-eight of period 8 s around (0, 0, 1) m",
        start=(0.0, 0.0, 1.0),
        duration=10.0,
        trajectory={
            "type": "figure-eight",
            "size": 2.0,
            "period": 8.0,
            "center": [0.0, 0.0, 1.0],
            "ramp_time": 2.0,
        },
    ),
}
