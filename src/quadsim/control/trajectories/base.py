"""What every trajectory shares: the sample, the reference table, the input checks.

A trajectory is given in the Earth frame (z up, SI units), defined on [0,
``duration``] and held still outside it (before 0 at its start position, after
``duration`` at its end position, every derivative and the yaw rate zero).
:class:`Trajectory` gives a family its :meth:`~Trajectory.sample` and
:meth:`~Trajectory.reference_table` from the position derivatives it computes.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import NamedTuple

import numpy as np

from quadsim._util.validation import require_float, require_floats

#: Columns of :meth:`Trajectory.reference_table`: position (m), velocity (m/s),
#: acceleration (m/s²), yaw (rad).
REFERENCE_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw")
#: Labels of a position's entries, for messages.
AXES = ("x", "y", "z")
#: 7th-order rest-to-rest step 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7, coefficients by power:
#: the minimum-snap segment between two rests and the smooth ramp of the periodic shapes.
SMOOTHSTEP = (0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0)


class TrajectorySample(NamedTuple):
    """A trajectory evaluated at n times.

    Attributes
    ----------
    position, velocity, acceleration, jerk, snap : numpy.ndarray
        (n, 3) each, Earth frame: m, m/s, m/s², m/s³, m/s⁴.
    yaw : numpy.ndarray
        (n,) desired yaw (rad).
    yaw_rate : numpy.ndarray
        (n,) its rate (rad/s).
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray


# --- Input checks -------------------------------------------------------------------


def _sequence(name: str, values: object) -> tuple:
    if isinstance(values, str):
        raise ValueError(f"{name} must be a sequence, got {values!r}")
    try:
        return tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence, got {values!r}") from None


def checked_waypoints(times: object, points: object) -> tuple[tuple[float, ...], tuple]:
    """Checked ``times`` (strictly increasing from 0) and ``points`` (one (x, y, z) each)."""
    times = tuple(require_float(f"times[{i}]", v) for i, v in enumerate(_sequence("times", times)))
    points = _sequence("points", points)
    if len(points) < 2:
        raise ValueError(f"points must hold at least 2 waypoints, got {len(points)}")
    if len(times) != len(points):
        raise ValueError(
            f"times must have one entry per waypoint ({len(points)}), got {len(times)}"
        )
    if times[0] != 0.0:
        raise ValueError(f"times[0] must be 0 (trajectories start at t = 0), got {times[0]!r}")
    for i in range(1, len(times)):
        if times[i] <= times[i - 1]:
            raise ValueError(
                f"times must be strictly increasing, got times[{i}]={times[i]!r} "
                f"<= times[{i - 1}]={times[i - 1]!r}"
            )
    points = tuple(require_floats(f"points[{i}]", p, AXES) for i, p in enumerate(points))
    return times, points


def checked_duration(name: str, value: object) -> float:
    """A positive duration (s); unlike :func:`require_float`, +inf is allowed (no end)."""
    if isinstance(value, Real) and not isinstance(value, bool) and value == math.inf:
        return math.inf
    return require_float(name, value, positive=True)


def sample_times(t: object) -> np.ndarray:
    """``t`` as a 1-D array of finite floats (a scalar becomes one sample)."""
    array = np.asarray(t, dtype=float)
    if array.ndim == 0:
        array = array.reshape(1)
    if array.ndim != 1:
        raise ValueError(f"t must be 1-D, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"t must be finite, got t[{bad[0]}]={array[bad[0]]!r}")
    return array


def frozen(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only: a frozen trajectory's arrays cannot change under it."""
    array.flags.writeable = False
    return array


# --- Common evaluation ------------------------------------------------------------------


class Trajectory:
    """Mixin: :meth:`sample` and :meth:`reference_table` from ``_derivatives``.

    A subclass has a ``yaw`` attribute (rad), a ``duration`` (s) and
    ``_derivatives(t)`` returning position through snap, shape (5, n, 3), for
    times already within [0, duration].
    """

    yaw: float

    @property
    def duration(self) -> float:
        raise NotImplementedError

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def sample(self, t: object) -> TrajectorySample:
        """Evaluate the trajectory at the times ``t``.

        Parameters
        ----------
        t : array_like
            1-D array of n times (s), in any order; a scalar is one sample.

        Returns
        -------
        TrajectorySample
            Position through snap (n, 3) and yaw, yaw rate (n,). Outside
            [0, duration] the start or end position is held, all derivatives 0.

        Raises
        ------
        ValueError
            If ``t`` is not 1-D or not finite.
        """
        t = sample_times(t)
        inside = (t >= 0.0) & (t <= self.duration)
        derivatives = self._derivatives(np.clip(t, 0.0, self.duration))
        # Holding still: a stationary point has no velocity, acceleration, ...
        derivatives[1:, ~inside] = 0.0
        position, velocity, acceleration, jerk, snap = derivatives
        return TrajectorySample(
            position=position,
            velocity=velocity,
            acceleration=acceleration,
            jerk=jerk,
            snap=snap,
            yaw=np.full(t.shape, self.yaw),
            yaw_rate=np.zeros(t.shape),
        )

    def reference_table(self, t: object) -> np.ndarray:
        """The (n, 10) reference table of a tracking controller at the times ``t``.

        Parameters
        ----------
        t : array_like
            1-D array of n times (s).

        Returns
        -------
        numpy.ndarray
            Columns :data:`REFERENCE_COLUMNS`: position (m), velocity (m/s),
            acceleration (m/s²), yaw (rad).
        """
        s = self.sample(t)
        return np.column_stack((s.position, s.velocity, s.acceleration, s.yaw))


def trapezoid(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoid rule along the first axis (np.trapezoid needs numpy >= 2)."""
    dt = np.diff(t).reshape((-1,) + (1,) * (y.ndim - 1))
    return 0.5 * np.sum((y[1:] + y[:-1]) * dt, axis=0)
