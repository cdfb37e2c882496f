"""Reference trajectories for tracking controllers, and how well a flight tracked them.

Every trajectory is given in the Earth frame (z up, SI units) and evaluated at
an array of times ``t`` (s) at once:

* :meth:`sample` returns a :class:`TrajectorySample` with the desired position
  (m), velocity (m/s), acceleration (m/s²), jerk (m/s³) and snap (m/s⁴), each
  (n, 3), and the yaw (rad) and yaw rate (rad/s), each (n,);
* :meth:`reference_table` returns the (n, 10) table a tracking controller
  reads, columns :data:`REFERENCE_COLUMNS`.

A trajectory is defined on [0, ``duration``]. Outside that interval it holds
still: before 0 at its start position, after ``duration`` at its end
position, with every derivative (and the yaw rate) zero.

The trajectories are :class:`Hover`, :class:`Waypoints` (a step sequence),
:class:`MinimumSnap` (Mellinger & Kumar's minimum-snap polynomials),
:class:`RestToRest` (stopping at every waypoint, made by
:func:`naive_polynomial`, for comparison), :class:`Circle` and
:class:`FigureEight`. :func:`tracking_errors` measures a flown position
against a reference and :func:`snap_cost` integrates the squared snap.

References
----------
D. Mellinger and V. Kumar, "Minimum snap trajectory generation and control
for quadrotors", IEEE International Conference on Robotics and Automation
(ICRA), 2011, pp. 2520-2525.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from math import factorial
from numbers import Real
from typing import NamedTuple

import numpy as np
from numpy.polynomial import polynomial as poly

from quadsim._util.validation import require_float, require_floats

__all__ = [
    "REFERENCE_COLUMNS",
    "Circle",
    "FigureEight",
    "Hover",
    "MinimumSnap",
    "RestToRest",
    "TrackingMetrics",
    "TrajectorySample",
    "Waypoints",
    "naive_polynomial",
    "snap_cost",
    "tracking_errors",
]

#: Columns of :meth:`reference_table`: position (m), velocity (m/s), acceleration (m/s²), yaw (rad).
REFERENCE_COLUMNS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw")

_AXES = ("x", "y", "z")
#: Polynomial order of a minimum-snap segment (8 coefficients): the Euler-Lagrange
#: equation of the integral of squared snap is p^(8) = 0.
_ORDER = 7
#: Derivatives made continuous at interior waypoints by constraint (velocity through
#: snap). Optimality makes the 5th and 6th continuous as well, so they are left free.
_CONTINUITY = 4
#: Derivatives held at zero at the first and last waypoint (velocity, acceleration, jerk).
_REST = 3
#: 7th-order rest-to-rest step 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7, coefficients by power.
_REST_TO_REST = (0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0)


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


@dataclass(frozen=True)
class TrackingMetrics:
    """How far a flown position stayed from its reference.

    Attributes
    ----------
    rms : float
        Root mean square over time of the Euclidean position error (m).
    max : float
        Largest Euclidean position error of any sample (m).
    rms_axis : tuple of float
        Root mean square over time of the x, y and z errors (m).
    final : float
        Euclidean position error at the last sample (m).
    """

    rms: float
    max: float
    rms_axis: tuple[float, float, float]
    final: float


# --- Input checks -------------------------------------------------------------------


def _sequence(name: str, values: object) -> tuple:
    if isinstance(values, str):
        raise ValueError(f"{name} must be a sequence, got {values!r}")
    try:
        return tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence, got {values!r}") from None


def _waypoints(times: object, points: object) -> tuple[tuple[float, ...], tuple]:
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
    points = tuple(require_floats(f"points[{i}]", p, _AXES) for i, p in enumerate(points))
    return times, points


def _duration(name: str, value: object) -> float:
    """A positive duration (s); unlike :func:`require_float`, +inf is allowed (no end)."""
    if isinstance(value, Real) and not isinstance(value, bool) and value == math.inf:
        return math.inf
    return require_float(name, value, positive=True)


def _times(t: object) -> np.ndarray:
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


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


# --- Common evaluation ------------------------------------------------------------------


class _Trajectory:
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
        t = _times(t)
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


# --- Hover and step sequence --------------------------------------------------------------


@dataclass(frozen=True)
class Hover(_Trajectory):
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
        object.__setattr__(self, "position", require_floats("position", self.position, _AXES))
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))

    @property
    def duration(self) -> float:
        """0 s: a hover has no motion to finish."""
        return 0.0

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros((5, t.size, 3))
        out[0] = self.position
        return out


@dataclass(frozen=True)
class Waypoints(_Trajectory):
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
        times, points = _waypoints(self.times, self.points)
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


# --- Piecewise polynomials --------------------------------------------------------------


def _derivative_factors(order: int) -> np.ndarray:
    """Row k: k!/(k-order)! — the factor of tau^(k-order) in d^order/dtau^order tau^k."""
    return np.array(
        [factorial(k) / factorial(k - order) if k >= order else 0.0 for k in range(_ORDER + 1)]
    )


def _basis_row(order: int, tau: float) -> np.ndarray:
    """d^order/dtau^order of (1, tau, ..., tau^7) at ``tau``."""
    factors = _derivative_factors(order)
    powers = np.array([tau ** (k - order) if k >= order else 0.0 for k in range(_ORDER + 1)])
    return factors * powers


def _snap_hessian() -> np.ndarray:
    """Q with ∫_0^1 (d^4 p/dtau^4)^2 dtau = c^T Q c for p(tau) = sum_k c_k tau^k.

    Q_kl = k!/(k-4)! l!/(l-4)! / (k + l - 7) for k, l >= 4, else 0.
    """
    factors = _derivative_factors(4)
    k = np.arange(_ORDER + 1)
    # Where k or l < 4 the factor is 0; the denominator is then replaced by 1
    # only to avoid dividing by zero or a negative exponent.
    exponent = np.add.outer(k, k) - 7
    return np.outer(factors, factors) / np.where(exponent > 0, exponent, 1)


class _PiecewisePolynomial(_Trajectory):
    """Mixin for 7th-order segments between waypoints, in normalised time per segment.

    Segment i covers [t_i, t_{i+1}] with duration T_i; its axis-a polynomial is
    ``sum_k c[i, k, a] tau^k`` with tau = (t - t_i) / T_i in [0, 1]. Working in
    tau keeps every coefficient in metres whatever T_i, which keeps the
    minimum-snap system well conditioned. A subclass sets ``_coefficients``
    (m, 8, 3) in ``__post_init__``.
    """

    times: tuple[float, ...]
    _coefficients: np.ndarray

    @property
    def duration(self) -> float:
        """Time of the last waypoint (s)."""
        return self.times[-1]

    @property
    def coefficients(self) -> np.ndarray:
        """Read-only (m, 8, 3): segment, power of tau = (t - t_i)/T_i (ascending), axis (m)."""
        return self._coefficients

    @property
    def segment_durations(self) -> np.ndarray:
        """(m,) segment durations T_i = t_{i+1} - t_i (s)."""
        return np.diff(np.asarray(self.times))

    @property
    def cost(self) -> float:
        """The integral of squared snap over the trajectory, exact (m²/s⁷).

        Per segment ∫ |p''''|² dt = T^-7 Σ_axes c^T Q c in normalised time.
        """
        q = _snap_hessian()
        per_segment = np.einsum("ika,kl,ila->i", self._coefficients, q, self._coefficients)
        return float(np.sum(per_segment * self.segment_durations**-7.0))

    def derivative(self, t: object, order: int) -> np.ndarray:
        """The ``order``-th time derivative of the position at the times ``t``.

        Parameters
        ----------
        t : array_like
            1-D array of n times (s).
        order : int
            0 (position, m) to 7 (m/s⁷).

        Returns
        -------
        numpy.ndarray
            (n, 3). At a waypoint the segment that starts there is used;
            outside [0, duration] the held end state (0 for ``order >= 1``).
        """
        if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= _ORDER:
            raise ValueError(f"order must be an integer from 0 to {_ORDER}, got {order!r}")
        t = _times(t)
        value = self._evaluate(np.clip(t, 0.0, self.duration), (order,))[0]
        if order:
            value[(t < 0.0) | (t > self.duration)] = 0.0
        return value

    def _evaluate(self, t: np.ndarray, orders: Sequence[int]) -> np.ndarray:
        times = np.asarray(self.times)
        durations = self.segment_durations
        segment = np.clip(np.searchsorted(times, t, side="right") - 1, 0, durations.size - 1)
        tau = (t - times[segment]) / durations[segment]
        powers = tau[:, None] ** np.arange(_ORDER + 1)
        coefficients = self._coefficients[segment]
        out = np.zeros((len(orders), t.size, 3))
        for row, order in enumerate(orders):
            basis = np.zeros_like(powers)
            basis[:, order:] = _derivative_factors(order)[order:] * powers[:, : _ORDER + 1 - order]
            # d/dt = (1/T) d/dtau
            scale = durations[segment] ** -float(order)
            out[row] = np.einsum("nk,nka->na", basis, coefficients) * scale[:, None]
        return out

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        return self._evaluate(t, range(5))


def _minimum_snap_coefficients(times: Sequence[float], points: np.ndarray) -> np.ndarray:
    """Solve the minimum-snap QP of all three axes by one KKT system; see :class:`MinimumSnap`."""
    durations = np.diff(np.asarray(times))
    m = durations.size
    n_coef = _ORDER + 1
    n_var = n_coef * m

    # Cost: sum_i T_i^-7 c_i^T Q c_i. The weights are divided by their largest so
    # that segments of very different duration do not push H to extreme magnitudes.
    weights = durations**-7.0
    weights = weights / weights.max()
    q = _snap_hessian()
    hessian = np.zeros((n_var, n_var))
    for i in range(m):
        block = slice(n_coef * i, n_coef * (i + 1))
        hessian[block, block] = weights[i] * q
    hessian /= q.max()

    rows: list[np.ndarray] = []
    rhs: list[np.ndarray] = []

    def constrain(entries: list[tuple[int, np.ndarray]], value: Sequence[float]) -> None:
        row = np.zeros(n_var)
        for segment, basis in entries:
            row[n_coef * segment : n_coef * (segment + 1)] += basis
        # Equilibrated: every row has largest entry 1.
        norm = np.abs(row).max()
        rows.append(row / norm)
        rhs.append(np.asarray(value, dtype=float) / norm)

    zero = (0.0, 0.0, 0.0)
    for i in range(m):
        constrain([(i, _basis_row(0, 0.0))], points[i])
        constrain([(i, _basis_row(0, 1.0))], points[i + 1])
    for order in range(1, _REST + 1):
        constrain([(0, _basis_row(order, 0.0))], zero)
        constrain([(m - 1, _basis_row(order, 1.0))], zero)
    for i in range(1, m):
        # d^r/dt^r = T^-r d^r/dtau^r on either side; both sides are multiplied by
        # min(T)^r so that the factors are at most 1.
        shortest = min(durations[i - 1], durations[i])
        for order in range(1, _CONTINUITY + 1):
            left = (shortest / durations[i - 1]) ** order * _basis_row(order, 1.0)
            right = (shortest / durations[i]) ** order * _basis_row(order, 0.0)
            constrain([(i - 1, left), (i, -right)], zero)

    a = np.array(rows)
    b = np.array(rhs)
    n_con = a.shape[0]
    kkt = np.zeros((n_var + n_con, n_var + n_con))
    kkt[:n_var, :n_var] = 2.0 * hessian
    kkt[:n_var, n_var:] = a.T
    kkt[n_var:, :n_var] = a
    right_side = np.zeros((n_var + n_con, 3))
    right_side[n_var:] = b
    solution = np.linalg.solve(kkt, right_side)
    return solution[:n_var].reshape(m, n_coef, 3)


@dataclass(frozen=True)
class MinimumSnap(_PiecewisePolynomial):
    """Minimum-snap trajectory through timed waypoints (Mellinger & Kumar, 2011).

    Each axis is a piecewise 7th-order polynomial, one segment between
    consecutive waypoints, that minimises the integral of squared snap
    ∫ |d⁴p/dt⁴|² dt subject to

    * position equal to ``points[i]`` at ``times[i]`` for every waypoint;
    * velocity, acceleration and jerk zero at the first and last waypoint;
    * velocity, acceleration, jerk and snap continuous at interior waypoints.

    The result is also continuous in the 5th and 6th derivative at interior
    waypoints: that is what optimality implies for 7th-order segments (the
    Euler-Lagrange conditions of the free interior derivatives), so those two
    are left to the optimiser rather than imposed, and the tests check that
    they come out continuous. The trajectory is then the degree-7 interpolating
    spline with simple knots at the waypoints and clamped ends.

    Method: the equality-constrained quadratic programme min c^T H c
    subject to A c = b is solved exactly through its KKT linear system
    [[2H, A^T], [A, 0]] [c; λ] = [0; b] (numpy, one solve for the three
    axes). Each segment is written in normalised time τ = (t - t_i)/T_i, its
    snap Hessian built analytically, Q_kl = k!/(k-4)! l!/(l-4)! / (k+l-7)
    for k, l ≥ 4, weighted by T_i⁻⁷; the weights are normalised and every
    constraint row scaled to largest entry 1, which keeps the system well
    conditioned for segments of different durations.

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

    References
    ----------
    D. Mellinger and V. Kumar, "Minimum snap trajectory generation and
    control for quadrotors", ICRA 2011, pp. 2520-2525.
    """

    times: tuple[float, ...]
    points: tuple[tuple[float, float, float], ...]
    yaw: float = 0.0
    _coefficients: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        times, points = _waypoints(self.times, self.points)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))
        coefficients = _minimum_snap_coefficients(times, np.asarray(points))
        object.__setattr__(self, "_coefficients", _frozen(coefficients))


@dataclass(frozen=True)
class RestToRest(_PiecewisePolynomial):
    """7th-order polynomials that stop at every waypoint: the naive alternative.

    Each segment is the rest-to-rest minimum-snap step
    p_i + (p_{i+1} - p_i) (35 τ⁴ - 84 τ⁵ + 70 τ⁶ - 20 τ⁷), τ = (t - t_i)/T_i:
    velocity, acceleration and jerk are zero at every waypoint, snap jumps
    there. Same API as :class:`MinimumSnap`, for comparing their
    :attr:`cost`.

    Parameters
    ----------
    times, points, yaw
        As for :class:`MinimumSnap`.
    """

    times: tuple[float, ...]
    points: tuple[tuple[float, float, float], ...]
    yaw: float = 0.0
    _coefficients: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        times, points = _waypoints(self.times, self.points)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))
        p = np.asarray(points)
        shape = np.asarray(_REST_TO_REST)
        coefficients = (p[1:] - p[:-1])[:, None, :] * shape[None, :, None]
        coefficients[:, 0, :] += p[:-1]
        object.__setattr__(self, "_coefficients", _frozen(coefficients))


def naive_polynomial(times: object, points: object, yaw: float = 0.0) -> RestToRest:
    """Piecewise 7th-order polynomials stopping at every waypoint; see :class:`RestToRest`.

    Parameters
    ----------
    times : sequence of float
        Waypoint times (s), strictly increasing, the first 0.
    points : sequence of (float, float, float)
        Waypoints (m); at least 2.
    yaw : float
        Constant yaw (rad).

    Returns
    -------
    RestToRest
        With the same ``sample``, ``reference_table``, ``cost`` as a
        :class:`MinimumSnap` through the same points.
    """
    return RestToRest(times, points, yaw)


def snap_cost(trajectory: _Trajectory, n: int = 20001, end: float | None = None) -> float:
    """The integral of squared snap ∫ |s(t)|² dt over [0, end], numerically (m²/s⁷).

    Trapezoid rule on n equally spaced samples of ``trajectory.sample``; the
    error falls as 1/n² for smooth snap (as 1/n where snap jumps, as at the
    waypoints of :class:`RestToRest`).

    Parameters
    ----------
    trajectory
        Any trajectory of this module.
    n : int
        Number of samples, at least 2.
    end : float, optional
        Upper limit (s); default the trajectory's ``duration``, which must
        then be finite.

    Raises
    ------
    ValueError
        For n < 2 or an end that is not finite and positive.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ValueError(f"n must be an integer of at least 2, got {n!r}")
    end = require_float("end", trajectory.duration if end is None else end, positive=True)
    t = np.linspace(0.0, end, n)
    integrand = np.sum(trajectory.sample(t).snap ** 2, axis=1)
    return float(_trapezoid(integrand, t))


def _trapezoid(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoid rule along the first axis (np.trapezoid needs numpy >= 2)."""
    dt = np.diff(t).reshape((-1,) + (1,) * (y.ndim - 1))
    return 0.5 * np.sum((y[1:] + y[:-1]) * dt, axis=0)


# --- Periodic shapes ------------------------------------------------------------------


def _phase(t: np.ndarray, rate: float, ramp_time: float) -> np.ndarray:
    """Phase θ(t) (rad) and its first four derivatives, shape (5, n), for t >= 0.

    Without a ramp θ = rate t. With one, the angular rate rises as
    rate S(t / ramp_time), S the 7th-order smoothstep 35u⁴ - 84u⁵ + 70u⁶ - 20u⁷,
    whose first three derivatives vanish at both ends: the reference starts
    at rest and its velocity through snap stay continuous.
    """
    if ramp_time == 0.0:
        zeros = np.zeros_like(t)
        return np.stack((rate * t, np.full_like(t, rate), zeros, zeros, zeros))
    u = np.clip(t / ramp_time, 0.0, 1.0)
    smooth = np.asarray(_REST_TO_REST)
    integral = poly.polyint(smooth)  # ∫_0^1 S = 1/2, the phase lost to the ramp
    # S(1) = 1 and S', S'', S''' vanish at u = 1, so clipping u gives the
    # constant-rate values after the ramp; only θ needs the linear part added.
    theta = rate * ramp_time * poly.polyval(u, integral) + rate * np.maximum(t - ramp_time, 0.0)
    out = [theta]
    for order in range(4):
        out.append(rate * ramp_time**-order * poly.polyval(u, poly.polyder(smooth, order)))
    return np.stack(out)


def _compose(shape: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Time derivatives 0..4 of f(θ(t)) from f's θ-derivatives (Faà di Bruno).

    Parameters
    ----------
    shape : numpy.ndarray
        (5, n, 3): f, df/dθ, ..., d⁴f/dθ⁴ at θ(t).
    phase : numpy.ndarray
        (5, n): θ and its time derivatives.
    """
    f0, f1, f2, f3, f4 = shape
    _, w1, w2, w3, w4 = (d[:, None] for d in phase)
    return np.stack(
        (
            f0,
            f1 * w1,
            f2 * w1**2 + f1 * w2,
            f3 * w1**3 + 3.0 * f2 * w1 * w2 + f1 * w3,
            f4 * w1**4 + 6.0 * f3 * w1**2 * w2 + f2 * (3.0 * w2**2 + 4.0 * w1 * w3) + f1 * w4,
        )
    )


def _periodic_fields(obj: Circle | FigureEight, size_name: str) -> None:
    object.__setattr__(
        obj, size_name, require_float(size_name, getattr(obj, size_name), positive=True)
    )
    object.__setattr__(obj, "period", require_float("period", obj.period, positive=True))
    object.__setattr__(obj, "center", require_floats("center", obj.center, _AXES))
    object.__setattr__(obj, "yaw", require_float("yaw", obj.yaw))
    ramp = require_float("ramp_time", obj.ramp_time, nonnegative=True)
    object.__setattr__(obj, "ramp_time", ramp)
    object.__setattr__(obj, "duration", _duration("duration", obj.duration))


@dataclass(frozen=True)
class Circle(_Trajectory):
    """Constant-speed circle in the horizontal plane, counter-clockwise seen from above.

    p(t) = center + radius (cos θ, sin θ, 0), starting at center + (radius, 0, 0)
    with θ = 2π t / period. The reference moves from t = 0 on: a tracking
    controller starting at rest there sees a velocity step of 2π radius / period
    unless ``ramp_time`` > 0: over the ramp the angular rate rises from 0 as
    (2π / period) S(t / ramp_time), S(u) = 35u⁴ - 84u⁵ + 70u⁶ - 20u⁷ the
    7th-order smoothstep, whose first three derivatives vanish at both ends,
    so velocity through snap are continuous and zero at t = 0. The ramp covers
    half the phase the full rate would: θ = 2π (t - ramp_time/2) / period
    after it. Derivatives are analytic.

    Parameters
    ----------
    radius : float
        Radius (m), positive.
    period : float
        Time of one lap at full speed (s), positive.
    center : tuple of float
        Centre (m).
    yaw : float
        Constant yaw (rad).
    ramp_time : float
        Duration of the speed ramp (s), non-negative; 0 for none.
    duration : float
        End of the trajectory (s), positive; default +inf (circling forever).
        After it the end position is held with zero derivatives.
    """

    radius: float
    period: float
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0
    ramp_time: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        _periodic_fields(self, "radius")

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        phase = _phase(t, 2.0 * math.pi / self.period, self.ramp_time)
        # d^k/dθ^k (cos θ, sin θ) = (cos, sin)(θ + kπ/2)
        shifted = phase[0][None, :] + 0.5 * math.pi * np.arange(5)[:, None]
        shape = np.zeros((5, t.size, 3))
        shape[:, :, 0] = self.radius * np.cos(shifted)
        shape[:, :, 1] = self.radius * np.sin(shifted)
        out = _compose(shape, phase)
        out[0] += self.center
        return out


@dataclass(frozen=True)
class FigureEight(_Trajectory):
    """Lissajous figure-eight in the horizontal plane.

    p(t) = center + (A sin θ, (A/2) sin 2θ, 0) with θ = 2π t / period and
    A = ``size``: it starts at the centre and crosses it at every half period.
    ``ramp_time`` and ``duration`` act as for :class:`Circle`. Derivatives are
    analytic.

    Parameters
    ----------
    size : float
        Half-width A along x (m), positive; the half-height along y is A/2.
    period : float
        Time of one full figure at full speed (s), positive.
    center : tuple of float
        Centre, the crossing point (m).
    yaw : float
        Constant yaw (rad).
    ramp_time : float
        Duration of the speed ramp (s), non-negative; 0 for none.
    duration : float
        End of the trajectory (s), positive; default +inf.
    """

    size: float
    period: float
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0
    ramp_time: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        _periodic_fields(self, "size")

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        phase = _phase(t, 2.0 * math.pi / self.period, self.ramp_time)
        k = np.arange(5)[:, None]
        quarter = 0.5 * math.pi * k
        shape = np.zeros((5, t.size, 3))
        # d^k/dθ^k sin(nθ) = n^k sin(nθ + kπ/2)
        shape[:, :, 0] = self.size * np.sin(phase[0][None, :] + quarter)
        shape[:, :, 1] = 0.5 * self.size * 2.0**k * np.sin(2.0 * phase[0][None, :] + quarter)
        out = _compose(shape, phase)
        out[0] += self.center
        return out


# --- Tracking metrics -------------------------------------------------------------------


def tracking_errors(t: object, position: object, reference: object) -> TrackingMetrics:
    """Position tracking error of a flight against its reference.

    Parameters
    ----------
    t : array_like
        (n,) sample times (s), strictly increasing, n >= 2.
    position : array_like
        (n, 3) flown position (m).
    reference : TrajectorySample or array_like
        The reference at the same times: a :class:`TrajectorySample`, the
        (n, 10) :meth:`reference_table`, or an (n, 3) position.

    Returns
    -------
    TrackingMetrics
        RMS and maximum of the Euclidean error, per-axis RMS, final error (m).
        The RMS values are over time (trapezoid rule divided by the time
        span), so unevenly spaced samples are weighted by the time they cover.

    Raises
    ------
    ValueError
        For shapes that do not match, non-finite values, or times not strictly
        increasing.
    """
    t = _times(t)
    if t.size < 2:
        raise ValueError(f"t needs at least 2 samples, got {t.size}")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise ValueError(f"t must be strictly increasing, got t[{k + 1}] <= t[{k}]")
    flown = np.asarray(position, dtype=float)
    if flown.shape != (t.size, 3):
        raise ValueError(f"position must have shape ({t.size}, 3), got {flown.shape}")
    if isinstance(reference, TrajectorySample):
        wanted = np.asarray(reference.position, dtype=float)
    else:
        table = np.asarray(reference, dtype=float)
        if table.ndim != 2 or table.shape[1] not in (3, len(REFERENCE_COLUMNS)):
            raise ValueError(
                f"reference must be a TrajectorySample or an (n, 10) or (n, 3) table, "
                f"got shape {table.shape}"
            )
        wanted = table[:, :3]
    if wanted.shape != (t.size, 3):
        raise ValueError(f"reference must have {t.size} samples, got {wanted.shape[0]}")
    for name, array in (("position", flown), ("reference", wanted)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name} must be finite")
    error = flown - wanted
    distance = np.sqrt(np.sum(error**2, axis=1))
    span = t[-1] - t[0]
    rms = math.sqrt(float(_trapezoid(distance**2, t)) / span)
    rms_axis = np.sqrt(_trapezoid(error**2, t) / span)
    return TrackingMetrics(
        rms=rms,
        max=float(distance.max()),
        rms_axis=tuple(float(v) for v in rms_axis),
        final=float(distance[-1]),
    )
