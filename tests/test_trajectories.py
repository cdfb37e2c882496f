"""Tests for quadsim.control.trajectories.

References are independent of the code under test: closed forms, scipy's
degree-7 interpolating spline, polynomials built and integrated here with
numpy.polynomial, and central differences of the sampled position.
"""

import dataclasses
import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as poly
from scipy.interpolate import make_interp_spline

from quadsim.control.trajectories import (
    REFERENCE_COLUMNS,
    Circle,
    FigureEight,
    Hover,
    MinimumSnap,
    RestToRest,
    TrajectorySample,
    Waypoints,
    naive_polynomial,
    snap_cost,
)

TIMES = (0.0, 1.0, 2.5, 3.0, 5.0)
POINTS = np.array(
    [
        [0.0, 0.0, 1.0],
        [1.0, 2.0, 1.2],
        [2.5, 0.5, 2.0],
        [3.0, 1.0, 1.5],
        [0.0, -1.0, 1.0],
    ]
)
#: Uneven segment durations (ratio ~ 17) to exercise the per-segment time scaling.
UNEVEN_TIMES = (0.0, 0.3, 4.0, 4.5, 9.5)
#: 7th-order rest-to-rest step 35 s^4 - 84 s^5 + 70 s^6 - 20 s^7, by power.
REST_STEP = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


def clamped_spline(times, points):
    """scipy's degree-7 spline through the points with v = a = j = 0 at both ends.

    With boundary derivatives given, make_interp_spline puts simple knots at the
    data sites, so this is the C^6 piecewise 7th-order interpolant: the unique
    minimiser of the integral of squared snap (the Euler-Lagrange conditions of
    the minimum-snap problem), built by a different algorithm (B-splines).
    """
    rest = [(1, np.zeros(3)), (2, np.zeros(3)), (3, np.zeros(3))]
    return make_interp_spline(times, points, k=7, bc_type=(rest, rest))


def segment_derivative(coefficients, durations, segment, order, tau):
    """d^order/dt^order of one segment at normalised time tau, from its coefficients."""
    c = coefficients[segment]
    return (
        np.array([poly.polyval(tau, poly.polyder(c[:, axis], order)) for axis in range(3)])
        / durations[segment] ** order
    )


def exact_cost(segments):
    """Sum over segments of ∫ |d^4 p/dt^4|^2 dt; each segment (coef (8, 3) in tau, T)."""
    total = 0.0
    for coefficients, duration in segments:
        for axis in range(3):
            snap = poly.polyder(coefficients[:, axis], 4)
            square = poly.polyint(poly.polymul(snap, snap))
            total += (poly.polyval(1.0, square) - poly.polyval(0.0, square)) / duration**7
    return total


def hermite_segment(p0, p1, d0, d1, duration):
    """7th-order coefficients (8, 3) in tau with given p, v, a, j at both ends.

    d0, d1: (3, 3) rows velocity, acceleration, jerk (time derivatives).
    """
    rows, rhs = [], []
    for tau, p, d in ((0.0, p0, d0), (1.0, p1, d1)):
        for order in range(4):
            row = np.zeros(8)
            for k in range(order, 8):
                row[k] = math.factorial(k) / math.factorial(k - order) * tau ** (k - order)
            rows.append(row)
            value = p if order == 0 else d[order - 1] * duration**order
            rhs.append(value)
    return np.linalg.solve(np.array(rows), np.array(rhs))


def central_difference(function, t, h):
    return (function(t + h) - function(t - h)) / (2.0 * h)


# --- Minimum snap -------------------------------------------------------------------


@pytest.mark.parametrize("times", [TIMES, UNEVEN_TIMES])
def test_minimum_snap_passes_through_each_waypoint_at_its_time(times):
    trajectory = MinimumSnap(times, POINTS)
    np.testing.assert_allclose(trajectory.sample(times).position, POINTS, rtol=0, atol=1e-9)
    # ... and the segment ending there reaches the same point from the left.
    c, T = trajectory.coefficients, trajectory.segment_durations
    for i in range(1, len(times)):
        left = segment_derivative(c, T, i - 1, 0, 1.0)
        np.testing.assert_allclose(left, POINTS[i], rtol=0, atol=1e-9)


@pytest.mark.parametrize("times", [TIMES, UNEVEN_TIMES])
def test_minimum_snap_derivatives_continuous_at_interior_waypoints(times):
    """0th..4th derivatives are constrained; 5th and 6th come out continuous by optimality."""
    trajectory = MinimumSnap(times, POINTS)
    c, T = trajectory.coefficients, trajectory.segment_durations
    for i in range(1, len(times) - 1):
        for order in range(7):
            left = segment_derivative(c, T, i - 1, order, 1.0)
            right = segment_derivative(c, T, i, order, 0.0)
            scale = max(np.abs(left).max(), 1.0)
            np.testing.assert_allclose(left, right, rtol=0, atol=1e-6 * scale, err_msg=f"{order}")
    # The 7th derivative does jump: the segments are distinct polynomials.
    jumps = [
        np.abs(segment_derivative(c, T, i - 1, 7, 1.0) - segment_derivative(c, T, i, 7, 0.0)).max()
        for i in range(1, len(times) - 1)
    ]
    assert min(jumps) > 1e-3


def test_minimum_snap_sampled_derivatives_around_waypoints():
    """Just before and after each interior waypoint, through the public sample()."""
    trajectory = MinimumSnap(TIMES, POINTS)
    epsilon = 1e-7
    for t_i in TIMES[1:-1]:
        before = trajectory.sample([t_i - epsilon])
        after = trajectory.sample([t_i + epsilon])
        for name in ("position", "velocity", "acceleration", "jerk", "snap"):
            b, a = getattr(before, name), getattr(after, name)
            scale = max(np.abs(b).max(), 1.0)
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-4 * scale, err_msg=name)


def test_minimum_snap_equals_the_clamped_degree_7_spline():
    for times in (TIMES, UNEVEN_TIMES):
        trajectory = MinimumSnap(times, POINTS)
        spline = clamped_spline(times, POINTS)
        t = np.linspace(0.0, times[-1], 777)
        s = trajectory.sample(t)
        for order, got in enumerate((s.position, s.velocity, s.acceleration, s.jerk, s.snap)):
            want = spline(t, order)
            np.testing.assert_allclose(
                got, want, rtol=0, atol=1e-8 * np.abs(want).max(), err_msg=f"{order}"
            )
        for order in (5, 6):
            want = spline(t, order)
            np.testing.assert_allclose(
                trajectory.derivative(t, order), want, rtol=0, atol=1e-8 * np.abs(want).max()
            )


def test_minimum_snap_velocity_and_acceleration_match_numerical_derivatives():
    trajectory = MinimumSnap(UNEVEN_TIMES, POINTS)
    # Away from the waypoints, where the central difference would straddle two segments.
    t = np.linspace(0.05, 9.45, 200)
    position = lambda x: trajectory.sample(x).position  # noqa: E731
    velocity = lambda x: trajectory.sample(x).velocity  # noqa: E731
    s = trajectory.sample(t)
    v_scale = np.abs(s.velocity).max()
    a_scale = np.abs(s.acceleration).max()
    np.testing.assert_allclose(
        central_difference(position, t, 1e-5), s.velocity, rtol=0, atol=1e-6 * v_scale
    )
    np.testing.assert_allclose(
        central_difference(velocity, t, 1e-5), s.acceleration, rtol=0, atol=1e-6 * a_scale
    )


def test_minimum_snap_endpoints_at_rest_and_held_outside():
    trajectory = MinimumSnap(TIMES, POINTS)
    s = trajectory.sample([-1.0, 0.0, 5.0, 7.0])
    np.testing.assert_allclose(s.position, POINTS[[0, 0, -1, -1]], rtol=0, atol=1e-12)
    for name in ("velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(getattr(s, name), 0.0, rtol=0, atol=1e-9, err_msg=name)
    # Snap is free at the ends; outside the trajectory everything is held at 0.
    assert np.abs(s.snap[1]).max() > 1e-3
    assert np.all(s.snap[[0, 3]] == 0.0)
    assert trajectory.duration == 5.0


@pytest.mark.parametrize("duration", [1.0, 2.5])
def test_two_waypoints_give_the_closed_form_rest_to_rest_polynomial(duration):
    p0, p1 = np.array([1.0, -2.0, 0.5]), np.array([3.0, 1.0, 2.5])
    trajectory = MinimumSnap((0.0, duration), (p0, p1))
    t = np.linspace(0.0, duration, 101)
    s = t / duration
    got = trajectory.sample(t)
    for order, value in enumerate(
        (got.position, got.velocity, got.acceleration, got.jerk, got.snap)
    ):
        shape = poly.polyval(s, poly.polyder(REST_STEP, order)) / duration**order
        want = (p0 if order == 0 else 0.0) + np.outer(shape, p1 - p0)
        np.testing.assert_allclose(value, want, rtol=0, atol=1e-9 * np.abs(want).max() + 1e-12)
    # The naive alternative is the same polynomial for a single segment.
    naive = naive_polynomial((0.0, duration), (p0, p1)).sample(t)
    np.testing.assert_allclose(naive.position, got.position, rtol=0, atol=1e-9)


def test_costs_of_the_two_point_case_equal_the_closed_form():
    duration, p0, p1 = 2.0, np.zeros(3), np.array([1.0, 2.0, -2.0])
    snap = poly.polyder(REST_STEP, 4)
    integral = poly.polyint(poly.polymul(snap, snap))
    closed_form = np.sum((p1 - p0) ** 2) * poly.polyval(1.0, integral) / duration**7
    trajectory = MinimumSnap((0.0, duration), (p0, p1))
    assert trajectory.cost == pytest.approx(closed_form, rel=1e-9)
    assert snap_cost(trajectory, n=20001) == pytest.approx(closed_form, rel=1e-6)


def test_minimum_snap_costs_less_than_stopping_at_every_waypoint():
    for times in (TIMES, UNEVEN_TIMES):
        best = MinimumSnap(times, POINTS)
        naive = naive_polynomial(times, POINTS)
        assert isinstance(naive, RestToRest)
        # The naive trajectory does stop at every waypoint.
        s = naive.sample(times)
        np.testing.assert_allclose(s.velocity, 0.0, atol=1e-12)
        np.testing.assert_allclose(s.acceleration, 0.0, atol=1e-12)
        np.testing.assert_allclose(s.position, POINTS, atol=1e-12)
        naive_cost = exact_cost(zip(naive.coefficients, naive.segment_durations, strict=True))
        best_cost = exact_cost(zip(best.coefficients, best.segment_durations, strict=True))
        assert best.cost == pytest.approx(best_cost, rel=1e-9)
        assert naive.cost == pytest.approx(naive_cost, rel=1e-9)
        assert best_cost < 0.5 * naive_cost
        assert snap_cost(best) < snap_cost(naive)


def test_minimum_snap_beats_random_interior_derivatives():
    """Every C^3 alternative through the points (any v, a, j at interior waypoints,
    rest at the ends) costs more; with the optimum's own derivatives it costs the same."""
    best = MinimumSnap(TIMES, POINTS)
    durations = np.diff(TIMES)
    optimum = np.stack([best.derivative(TIMES, order) for order in (1, 2, 3)], axis=1)
    optimum[0] = optimum[-1] = 0.0

    def hermite_cost(derivatives):
        segments = [
            (
                hermite_segment(
                    POINTS[i], POINTS[i + 1], derivatives[i], derivatives[i + 1], durations[i]
                ),
                durations[i],
            )
            for i in range(len(durations))
        ]
        return exact_cost(segments)

    assert hermite_cost(optimum) == pytest.approx(best.cost, rel=1e-8)
    rng = np.random.default_rng(20110509)
    for _ in range(5):
        perturbed = optimum.copy()
        perturbed[1:-1] += rng.normal(scale=0.3, size=perturbed[1:-1].shape)
        assert hermite_cost(perturbed) > best.cost * (1.0 + 1e-6)


def test_snap_cost_converges_to_the_exact_cost():
    trajectory = MinimumSnap(TIMES, POINTS)
    assert snap_cost(trajectory, n=40001) == pytest.approx(trajectory.cost, rel=1e-6)
    with pytest.raises(ValueError, match="n must"):
        snap_cost(trajectory, n=1)
    with pytest.raises(ValueError, match="end"):
        snap_cost(Circle(1.0, 2.0))  # no finite duration


def test_coefficients_are_read_only_and_the_trajectory_frozen():
    trajectory = MinimumSnap(TIMES, POINTS)
    with pytest.raises(ValueError):
        trajectory.coefficients[0, 0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        trajectory.yaw = 1.0
    assert trajectory == MinimumSnap(list(TIMES), POINTS.tolist())


# --- Circle and figure-eight -------------------------------------------------------------


def assert_derivatives_match_differences(trajectory, t, h=1e-5, atol=1e-6):
    """v, a from central differences of the position; j, s from those of a and j."""
    s = trajectory.sample(t)
    pos = lambda x: trajectory.sample(x).position  # noqa: E731
    vel = lambda x: trajectory.sample(x).velocity  # noqa: E731
    acc = lambda x: trajectory.sample(x).acceleration  # noqa: E731
    jerk = lambda x: trajectory.sample(x).jerk  # noqa: E731
    np.testing.assert_allclose(central_difference(pos, t, h), s.velocity, rtol=0, atol=atol)
    second = (pos(t + 1e-4) - 2.0 * pos(t) + pos(t - 1e-4)) / 1e-8
    np.testing.assert_allclose(second, s.acceleration, rtol=0, atol=1e-6)
    np.testing.assert_allclose(central_difference(vel, t, h), s.acceleration, rtol=0, atol=atol)
    np.testing.assert_allclose(central_difference(acc, t, h), s.jerk, rtol=0, atol=atol)
    np.testing.assert_allclose(central_difference(jerk, t, h), s.snap, rtol=0, atol=atol)


@pytest.mark.parametrize("ramp_time", [0.0, 1.5])
def test_circle_derivatives_match_numerical_derivatives(ramp_time):
    circle = Circle(radius=1.5, period=4.0, center=(1.0, -1.0, 2.0), ramp_time=ramp_time)
    t = np.linspace(0.01, 9.0, 301)
    assert_derivatives_match_differences(circle, t)


@pytest.mark.parametrize("ramp_time", [0.0, 1.5])
def test_figure_eight_derivatives_match_numerical_derivatives(ramp_time):
    eight = FigureEight(size=2.0, period=6.0, center=(0.0, 1.0, 1.5), ramp_time=ramp_time)
    t = np.linspace(0.01, 13.0, 301)
    assert_derivatives_match_differences(eight, t)


def test_circle_radius_speed_and_start():
    radius, period, center = 2.0, 5.0, np.array([1.0, 2.0, 3.0])
    speed = 2.0 * math.pi * radius / period
    t = np.linspace(0.0, 12.0, 1201)
    for ramp_time in (0.0, 2.0):
        s = Circle(radius, period, center=tuple(center), ramp_time=ramp_time).sample(t)
        offset = s.position - center
        np.testing.assert_allclose(np.hypot(offset[:, 0], offset[:, 1]), radius, rtol=1e-12)
        np.testing.assert_allclose(offset[:, 2], 0.0, atol=1e-15)
        np.testing.assert_allclose(s.position[0], center + np.array([radius, 0.0, 0.0]), atol=1e-12)
        after = t >= ramp_time
        np.testing.assert_allclose(np.linalg.norm(s.velocity[after], axis=1), speed, rtol=1e-12)
        # At full speed the acceleration is centripetal, v^2 / r, pointing inward.
        centripetal = -offset[after] * speed**2 / radius**2
        np.testing.assert_allclose(s.acceleration[after], centripetal, rtol=0, atol=1e-12)
    # Without a ramp the reference starts at full speed (the documented velocity step),
    # counter-clockwise: +y at the start point.
    s0 = Circle(radius, period).sample([0.0])
    np.testing.assert_allclose(s0.velocity[0], (0.0, speed, 0.0), atol=1e-12)


def test_circle_ramp_starts_at_rest_and_stays_continuous():
    radius, period, ramp_time = 1.0, 4.0, 2.0
    circle = Circle(radius, period, ramp_time=ramp_time)
    s = circle.sample([-0.5, 0.0])
    for name in ("velocity", "acceleration", "jerk", "snap"):
        np.testing.assert_allclose(getattr(s, name), 0.0, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(s.position, [[1.0, 0.0, 1.0]] * 2, atol=1e-12)
    for t_edge in (0.0, ramp_time):
        before, after = circle.sample([t_edge - 1e-9]), circle.sample([t_edge + 1e-9])
        for name in ("position", "velocity", "acceleration", "jerk", "snap"):
            np.testing.assert_allclose(
                getattr(before, name), getattr(after, name), atol=1e-6, err_msg=name
            )
    # The ramp loses half its duration of phase (∫_0^1 smoothstep = 1/2): the start
    # point comes round again at ramp_time / 2 + period.
    np.testing.assert_allclose(
        circle.sample([ramp_time / 2.0 + period]).position[0], (1.0, 0.0, 1.0), atol=1e-12
    )


def test_figure_eight_passes_through_its_centre_twice_per_period():
    size, period, center = 2.0, 6.0, np.array([0.5, -0.5, 1.0])
    eight = FigureEight(size, period, center=tuple(center))
    for k in range(5):
        np.testing.assert_allclose(eight.sample([k * period / 2.0]).position[0], center, atol=1e-12)
    # Over one period (start included, end excluded) the distance to the centre
    # has exactly two zeros: at 0 and period / 2.
    t = np.linspace(0.0, period, 60001)[:-1]
    distance = np.linalg.norm(eight.sample(t).position - center, axis=1)
    at_centre = np.flatnonzero(distance < 1e-9)
    np.testing.assert_array_equal(t[at_centre], [0.0, period / 2.0])
    offset = eight.sample(t).position - center
    assert offset[:, 0].max() == pytest.approx(size, rel=1e-6)
    assert offset[:, 1].max() == pytest.approx(size / 2.0, rel=1e-6)
    np.testing.assert_allclose(offset[:, 2], 0.0, atol=1e-15)


def test_periodic_shapes_hold_after_a_finite_duration():
    circle = Circle(1.0, 4.0, duration=3.0)
    s = circle.sample([3.0, 10.0])
    np.testing.assert_allclose(s.position[1], s.position[0], atol=1e-15)
    np.testing.assert_allclose(s.position[1], (0.0, -1.0, 1.0), atol=1e-12)
    assert np.all(s.velocity[1] == 0.0)
    assert np.abs(s.velocity[0]).max() > 1.0
    assert Circle(1.0, 4.0).duration == math.inf


# --- Hover, waypoints, tables ------------------------------------------------------------


def test_waypoints_hold_and_step_at_the_given_times():
    times = (0.0, 2.0, 5.0)
    points = ((0.0, 0.0, 1.0), (1.0, 0.0, 2.0), (1.0, 3.0, 2.0))
    steps = Waypoints(times, points, yaw=0.3)
    t = np.array([-1.0, 0.0, 1.999999, 2.0, 4.999, 5.0, 9.0])
    s = steps.sample(t)
    want = np.array(points)[[0, 0, 0, 1, 1, 2, 2]]
    np.testing.assert_array_equal(s.position, want)
    for name in ("velocity", "acceleration", "jerk", "snap", "yaw_rate"):
        assert np.all(getattr(s, name) == 0.0), name
    np.testing.assert_array_equal(s.yaw, 0.3)
    assert steps.duration == 5.0


def test_hover_holds_everywhere():
    hover = Hover(position=(1.0, 2.0, 3.0), yaw=0.5)
    table = hover.reference_table([-1.0, 0.0, 4.0])
    np.testing.assert_array_equal(table, [[1.0, 2.0, 3.0, 0, 0, 0, 0, 0, 0, 0.5]] * 3)
    assert hover.duration == 0.0
    np.testing.assert_array_equal(Hover().sample(0.0).position, [[0.0, 0.0, 1.0]])


def test_reference_table_columns():
    assert REFERENCE_COLUMNS == ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw")
    trajectory = FigureEight(1.0, 3.0, yaw=-0.2, ramp_time=1.0)
    t = np.linspace(0.0, 5.0, 11)
    table = trajectory.reference_table(t)
    s = trajectory.sample(t)
    assert isinstance(s, TrajectorySample)
    assert table.shape == (11, 10)
    np.testing.assert_array_equal(table[:, 0:3], s.position)
    np.testing.assert_array_equal(table[:, 3:6], s.velocity)
    np.testing.assert_array_equal(table[:, 6:9], s.acceleration)
    np.testing.assert_array_equal(table[:, 9], -0.2)
    for name in ("position", "velocity", "acceleration", "jerk", "snap"):
        assert getattr(s, name).shape == (11, 3)
    assert s.yaw.shape == s.yaw_rate.shape == (11,)


# --- Validation ----------------------------------------------------------------------


@pytest.mark.parametrize("cls", [MinimumSnap, Waypoints, RestToRest])
@pytest.mark.parametrize(
    ("times", "points", "field"),
    [
        ((0.0, 1.0, 1.0), POINTS[:3], r"times must be strictly increasing.*times\[2\]"),
        ((0.0, 2.0, 1.0), POINTS[:3], r"times must be strictly increasing"),
        ((0.5, 1.0), POINTS[:2], r"times\[0\]"),
        ((0.0, math.nan), POINTS[:2], r"times\[1\] must be finite"),
        ((0.0,), POINTS[:1], r"points must hold at least 2"),
        ((0.0, 1.0, 2.0), POINTS[:2], r"times must have one entry per waypoint"),
        ((0.0, 1.0), [(0, 0, 0), (1, math.inf, 0)], r"points\[1\]\.y must be finite"),
        ((0.0, 1.0), [(0, 0, 0), (1, 0)], r"points\[1\] must have 3 entries"),
    ],
)
def test_waypoint_trajectories_refuse_bad_waypoints(cls, times, points, field):
    with pytest.raises(ValueError, match=field):
        cls(times, points)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: Circle(-1.0, 4.0), "radius must be positive"),
        (lambda: Circle(0.0, 4.0), "radius must be positive"),
        (lambda: Circle(1.0, -4.0), "period must be positive"),
        (lambda: Circle(1.0, math.nan), "period must be finite"),
        (lambda: Circle(1.0, 4.0, ramp_time=-1.0), "ramp_time must be non-negative"),
        (lambda: Circle(1.0, 4.0, duration=0.0), "duration must be positive"),
        (lambda: Circle(1.0, 4.0, center=(0.0, math.inf, 1.0)), r"center\.y must be finite"),
        (lambda: FigureEight(-2.0, 4.0), "size must be positive"),
        (lambda: FigureEight(2.0, 0.0), "period must be positive"),
        (lambda: FigureEight(2.0, 4.0, yaw=math.nan), "yaw must be finite"),
        (lambda: Hover(position=(0.0, 0.0, math.nan)), r"position\.z must be finite"),
        (lambda: MinimumSnap((0.0, 1.0), POINTS[:2], yaw=math.inf), "yaw must be finite"),
        (lambda: Hover().sample([[0.0, 1.0]]), "t must be 1-D"),
        (lambda: Hover().sample([0.0, math.nan]), "t must be finite"),
        (lambda: MinimumSnap(TIMES, POINTS).derivative([0.0], 8), "order"),
    ],
)
def test_invalid_parameters_raise_value_error_naming_the_field(build, field):
    with pytest.raises(ValueError, match=field):
        build()
