"""Reference trajectories for tracking controllers, one module per family.

Every trajectory is given in the Earth frame (z up, SI units) and evaluated at
an array of times ``t`` (s) at once:

* :meth:`~base.Trajectory.sample` returns a :class:`TrajectorySample` with the
  desired position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³) and
  snap (m/s⁴), each (n, 3), and the yaw (rad) and yaw rate (rad/s), each (n,);
* :meth:`~base.Trajectory.reference_table` returns the (n, 10) table a tracking
  controller reads, columns :data:`REFERENCE_COLUMNS`.

A trajectory is defined on [0, ``duration``]. Outside that interval it holds
still: before 0 at its start position, after ``duration`` at its end
position, with every derivative (and the yaw rate) zero.

The families: :class:`Hover` (:mod:`.hover`), :class:`Waypoints` (a step
sequence, :mod:`.waypoints`), :class:`MinimumSnap` (Mellinger & Kumar's
minimum-snap polynomials) with :class:`RestToRest` (stopping at every waypoint,
made by :func:`naive_polynomial`, for comparison) and :func:`snap_cost`
(:mod:`.minimum_snap`), :class:`Circle` and :class:`FigureEight`
(:mod:`.periodic`) and :class:`Lissajous` (:mod:`.lissajous`). Each one a scenario
file can name is one record of :mod:`.registry`. How well a flight tracked a
reference is measured by :func:`quadsim.analysis.tracking.tracking_errors`.

References
----------
D. Mellinger and V. Kumar, "Minimum snap trajectory generation and control
for quadrotors", IEEE International Conference on Robotics and Automation
(ICRA), 2011, pp. 2520-2525.
"""

from quadsim.control.trajectories.base import REFERENCE_COLUMNS, TrajectorySample
from quadsim.control.trajectories.hover import Hover
from quadsim.control.trajectories.lissajous import Lissajous
from quadsim.control.trajectories.minimum_snap import (
    MinimumSnap,
    RestToRest,
    naive_polynomial,
    snap_cost,
)
from quadsim.control.trajectories.periodic import Circle, FigureEight
from quadsim.control.trajectories.waypoints import Waypoints

__all__ = [
    "REFERENCE_COLUMNS",
    "Circle",
    "FigureEight",
    "Hover",
    "Lissajous",
    "MinimumSnap",
    "RestToRest",
    "TrajectorySample",
    "Waypoints",
    "naive_polynomial",
    "snap_cost",
]
