"""Piecewise 7th-order polynomials through timed waypoints: minimum snap and its comparison.

:class:`MinimumSnap` solves Mellinger & Kumar's minimum-snap problem exactly;
:class:`RestToRest` (made by :func:`naive_polynomial`) stops at every waypoint, the
naive alternative; :func:`snap_cost` integrates the squared snap of any trajectory
numerically, for comparing them.

References
----------
D. Mellinger and V. Kumar, "Minimum snap trajectory generation and control
for quadrotors", IEEE International Conference on Robotics and Automation
(ICRA), 2011, pp. 2520-2525.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from math import factorial

import numpy as np

from quadsim._util.validation import require_float
from quadsim.control.trajectories.base import (
    SMOOTHSTEP,
    Trajectory,
    checked_waypoints,
    frozen,
    sample_times,
    trapezoid,
)

#: Polynomial order of a minimum-snap segment (8 coefficients): the Euler-Lagrange
#: equation of the integral of squared snap is p^(8) = 0.
_ORDER = 7
#: Derivatives made continuous at interior waypoints by constraint (velocity through
#: snap). Optimality makes the 5th and 6th continuous as well, so they are left free.
_CONTINUITY = 4
#: Derivatives held at zero at the first and last waypoint (velocity, acceleration, jerk).
_REST = 3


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


class _PiecewisePolynomial(Trajectory):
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
        t = sample_times(t)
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
        times, points = checked_waypoints(self.times, self.points)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))
        coefficients = _minimum_snap_coefficients(times, np.asarray(points))
        object.__setattr__(self, "_coefficients", frozen(coefficients))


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
        times, points = checked_waypoints(self.times, self.points)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "yaw", require_float("yaw", self.yaw))
        p = np.asarray(points)
        shape = np.asarray(SMOOTHSTEP)
        coefficients = (p[1:] - p[:-1])[:, None, :] * shape[None, :, None]
        coefficients[:, 0, :] += p[:-1]
        object.__setattr__(self, "_coefficients", frozen(coefficients))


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


def snap_cost(trajectory: Trajectory, n: int = 20001, end: float | None = None) -> float:
    """The integral of squared snap ∫ |s(t)|² dt over [0, end], numerically (m²/s⁷).

    Trapezoid rule on n equally spaced samples of ``trajectory.sample``; the
    error falls as 1/n² for smooth snap (as 1/n where snap jumps, as at the
    waypoints of :class:`RestToRest`).

    Parameters
    ----------
    trajectory
        Any trajectory of :mod:`quadsim.control.trajectories`.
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
    return float(trapezoid(integrand, t))
