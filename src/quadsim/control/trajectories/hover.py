"""Hold one position: the simplest reference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim._util.validation import require_float, require_floats
from quadsim.control.trajectories.base import AXES, Trajectory


@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold one position and yaw.

    Parameters
    ----------
    position : tuple of float
        (x, y, z) to hold (m).
    yaw : float
        Yaw to hold (rad).

    Notes
    -----
    ``duration`` is 0: every time holds the same state.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", require_floats("position", self.position, AXES))
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))

    @property
    def duration(self) -> float:
        """0 s: a hover has no motion to finish."""
        return 0.0

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros((5, t.size, 3))
        out[0] = self.position
        return out
