"""Timed waypoints held as a step sequence."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim._util.validation import require_float
from quadsim.control.trajectories.base import Trajectory, checked_waypoints


@dataclass(frozen=True)
class Waypoints(Trajectory):
    """Timed waypoints as a step sequence: "be at point i from time t_i on".

    The position is ``points[i]`` from ``times[i]`` until ``times[i + 1]``
    and the last point from the last time on; all derivatives are zero. This
    is the setpoint sequence a cascaded position controller can follow
    directly; the jumps make the controller, not the reference, shape the
    motion.

    Parameters
    ----------
    times : sequence of float
        Waypoint times (s), strictly increasing, the first 0.
    points : sequence of (float, float, float)
        Waypoints (m), one per time; at least 2.
    yaw : float
        Constant yaw (rad).

    Raises
    ------
    ValueError
        Naming the field: fewer than 2 points, lengths that differ, a
        non-finite value, times not strictly increasing or not starting at 0.
    """

    times: tuple[float, ...]
    points: tuple[tuple[float, float, float], ...]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        times, points = checked_waypoints(self.times, self.points)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))

    @property
    def duration(self) -> float:
        """Time of the last waypoint (s)."""
        return self.times[-1]

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        index = np.searchsorted(np.asarray(self.times), t, side="right") - 1
        out = np.zeros((5, t.size, 3))
        out[0] = np.asarray(self.points)[index]
        return out
