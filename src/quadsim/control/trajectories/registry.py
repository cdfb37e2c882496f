"""The trajectories a scenario file can name, one record each.

A record names a trajectory (``trajectory.type``), says what it is in one line, and
declares the keys of ``[trajectory]`` it reads (:class:`~quadsim._util.declare.Key`:
kind, unit, range, default, doc) with the function that builds it from their values.
The scenario loader's choice of ``trajectory.type`` and its "did you mean", the
keys it reads for each type and refuses for the others, the ``[trajectory]`` table of
:mod:`quadsim.io.schema` (hence the JSON Schema and the table of
``docs/scenarios.md``) are all read from :data:`TRAJECTORIES`.

A key read by several types is one declaration, shared by their records. A key
without a default is required by every type that reads it. The keys of
``[trajectory]`` (:data:`KEYS`) are those of all records, each record's keys in its
own order.

Adding a trajectory: its module in this package (a frozen dataclass deriving from
:class:`~quadsim.control.trajectories.base.Trajectory` that computes the position and
its first four derivatives, with its checks), its record below (new keys declared
here), its export in ``__init__.py``, then its tests, a section of ``docs/control.md``
and an example in ``scenarios/``; ``make schema`` regenerates the docs' table and
the JSON Schema.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from quadsim._util.declare import Key
from quadsim.control.trajectories.base import AXES, Trajectory
from quadsim.control.trajectories.hover import Hover
from quadsim.control.trajectories.lissajous import Lissajous
from quadsim.control.trajectories.minimum_snap import MinimumSnap
from quadsim.control.trajectories.periodic import Circle, FigureEight
from quadsim.control.trajectories.waypoints import Waypoints

#: Most waypoints of a ``waypoints`` trajectory.
MAX_WAYPOINTS = 10_000
#: Most waypoints of a ``minimum-snap`` trajectory: its dense linear system of
#: 16 (n - 1) unknowns takes about a second to solve at 200.
MAX_MINIMUM_SNAP_POINTS = 200


@dataclass(frozen=True)
class TrajectoryRecord:
    """One trajectory as the scenario file and the rest of quadsim see it.

    Attributes
    ----------
    name : str
        ``trajectory.type`` in a scenario file.
    summary : str
        One line for the docs.
    keys : tuple of Key
        The keys of ``[trajectory]`` it reads, ``yaw`` included; one without a
        default is required. Their names are the keyword arguments of ``build``.
    build : callable
        ``build(**values) -> Trajectory`` from the keys' checked values (s, m, rad).
    max_points : int or None
        Most entries of its array keys (``times``, ``points``); None when it has none.
    """

    name: str
    summary: str
    keys: tuple[Key, ...]
    build: Callable[..., Trajectory]
    max_points: int | None = None

    @property
    def key_names(self) -> tuple[str, ...]:
        """The names of :attr:`keys`, in order."""
        return tuple(key.name for key in self.keys)


def _positive(name: str, description: str, unit: str) -> Key:
    return Key(name, "number", description, unit, low=0.0, low_open=True)


def _vector(name: str, description: str, unit: str, default=None) -> Key:
    return Key(name, "vector", description, unit, default, labels=AXES)


# --- The keys, each declared once ----------------------------------------------------
YAW = Key("yaw", "number", "reference heading (all types)", "rad", 0.0)
POSITION = _vector("position", "the point held (hover)", "m", (0.0, 0.0, 1.0))
TIMES = Key(
    "times",
    "numbers",
    "when each point is reached (waypoints, minimum-snap)",
    "s",
    max_items=MAX_WAYPOINTS,
    type_doc="floats from 0, increasing",
)
POINTS = Key(
    "points",
    "vectors",
    "the waypoints (waypoints, minimum-snap); `waypoints` holds each from its time on, "
    "`minimum-snap` flies piecewise 7th-order polynomials through them minimising "
    "∫ snap² (Mellinger and Kumar 2011), at rest at both ends",
    "m",
    labels=AXES,
    max_items=MAX_WAYPOINTS,
    type_doc="arrays of 3 floats",
)
RADIUS = _positive("radius", "radius of the circle (circle)", "m")
SIZE = _positive("size", "x = size sin(ωt), y = size/2 sin(2ωt) (figure-eight)", "m")
SEMI_AXES = _vector(
    "semi_axes",
    "A in p = center + A sin(n θ + φ) per axis, θ = 2π t / period (lissajous)",
    "m",
)
HARMONICS = Key(
    "harmonics",
    "vector",
    "n: oscillations of each axis per period (lissajous)",
    labels=AXES,
    low=0.0,
)
PHASE = _vector("phase", "φ of each axis (lissajous)", "rad", (0.0, 0.0, 0.0))
PERIOD = _positive("period", "one lap (circle, figure-eight, lissajous)", "s")
CENTER = _vector(
    "center", "centre of the lap (circle, figure-eight, lissajous)", "m", (0.0, 0.0, 1.0)
)
RAMP_TIME = Key(
    "ramp_time",
    "number",
    "the angular rate ramps smoothly from 0 over this time (circle, figure-eight, lissajous)",
    "s",
    0.0,
    low=0.0,
)

#: Every trajectory, in the order of the docs.
TRAJECTORIES = (
    TrajectoryRecord(
        name="hover",
        summary="hold one position",
        keys=(YAW, POSITION),
        build=Hover,
    ),
    TrajectoryRecord(
        name="waypoints",
        summary="timed waypoints, each held from its time on",
        keys=(YAW, TIMES, POINTS),
        build=Waypoints,
        max_points=MAX_WAYPOINTS,
    ),
    TrajectoryRecord(
        name="minimum-snap",
        summary="piecewise 7th-order polynomials through timed waypoints minimising ∫ snap²",
        keys=(YAW, TIMES, POINTS),
        build=MinimumSnap,
        max_points=MAX_MINIMUM_SNAP_POINTS,
    ),
    TrajectoryRecord(
        name="circle",
        summary="constant-speed horizontal circle, with an optional smooth start",
        keys=(YAW, RADIUS, PERIOD, CENTER, RAMP_TIME),
        build=Circle,
    ),
    TrajectoryRecord(
        name="figure-eight",
        summary="horizontal figure-eight, with an optional smooth start",
        keys=(YAW, SIZE, PERIOD, CENTER, RAMP_TIME),
        build=FigureEight,
    ),
    TrajectoryRecord(
        name="lissajous",
        summary="a sine of one common phase per axis, with an optional smooth start",
        keys=(YAW, SEMI_AXES, HARMONICS, PHASE, PERIOD, CENTER, RAMP_TIME),
        build=Lissajous,
    ),
)

_BY_NAME = {record.name: record for record in TRAJECTORIES}
#: The names, in registry order: the choices of ``trajectory.type``.
TRAJECTORY_NAMES = tuple(record.name for record in TRAJECTORIES)


def _merged_keys(records: tuple[TrajectoryRecord, ...]) -> tuple[Key, ...]:
    """The keys of all ``records``, once each, every record's keys in its own order.

    A key new to the list goes just before the first of its record's later keys
    already there (or at the end): a type's own keys stay next to the ones it
    shares. Two declarations of one name are refused at import.
    """
    merged: list[Key] = []
    for record in records:
        for index, key in enumerate(record.keys):
            known = next((k for k in merged if k.name == key.name), None)
            if known is not None:
                if known is not key:
                    raise ValueError(f"trajectory key {key.name!r} is declared twice")
                continue
            later = [merged.index(k) for k in record.keys[index + 1 :] if k in merged]
            merged.insert(min(later, default=len(merged)), key)
    return tuple(merged)


#: The keys of ``[trajectory]`` besides ``type``, in the order of the docs.
KEYS = _merged_keys(TRAJECTORIES)


def trajectory(name: str) -> TrajectoryRecord:
    """The record of trajectory ``name``.

    Raises
    ------
    ValueError
        If no trajectory has that name; the message lists them.
    """
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"trajectory must be one of {', '.join(map(repr, TRAJECTORY_NAMES))}; got {name!r}"
        ) from None
