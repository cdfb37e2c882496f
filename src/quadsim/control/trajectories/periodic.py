"""Periodic shapes: the circle and the figure-eight, with an optional smooth start.

A shape f(θ) of a phase θ(t) is differentiated in closed form in θ and composed
with θ's own derivatives (:func:`compose`); :func:`ramped_phase` gives θ, constant-rate
or ramped smoothly from rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as poly

from quadsim._util.validation import require_float, require_floats
from quadsim.control.trajectories.base import AXES, SMOOTHSTEP, Trajectory, checked_duration


def ramped_phase(t: np.ndarray, rate: float, ramp_time: float) -> np.ndarray:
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
    smooth = np.asarray(SMOOTHSTEP)
    integral = poly.polyint(smooth)  # ∫_0^1 S = 1/2, the phase lost to the ramp
    # S(1) = 1 and S', S'', S''' vanish at u = 1, so clipping u gives the
    # constant-rate values after the ramp; only θ needs the linear part added.
    theta = rate * ramp_time * poly.polyval(u, integral) + rate * np.maximum(t - ramp_time, 0.0)
    out = [theta]
    for order in range(4):
        out.append(rate * ramp_time**-order * poly.polyval(u, poly.polyder(smooth, order)))
    return np.stack(out)


def compose(shape: np.ndarray, phase: np.ndarray) -> np.ndarray:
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


def _positive_size(obj: Circle | FigureEight, name: str) -> None:
    object.__setattr__(obj, name, require_float(name, getattr(obj, name), positive=True))


def periodic_timing(obj: Trajectory) -> None:
    """Check and store the fields a periodic shape shares: period, center, yaw, ramp, end."""
    object.__setattr__(obj, "period", require_float("period", obj.period, positive=True))
    object.__setattr__(obj, "center", require_floats("center", obj.center, AXES))
    object.__setattr__(obj, "yaw", require_float("yaw", obj.yaw))
    ramp = require_float("ramp_time", obj.ramp_time, nonnegative=True)
    object.__setattr__(obj, "ramp_time", ramp)
    object.__setattr__(obj, "duration", checked_duration("duration", obj.duration))


@dataclass(frozen=True)
class Circle(Trajectory):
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
        _positive_size(self, "radius")
        periodic_timing(self)

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        phase = ramped_phase(t, 2.0 * math.pi / self.period, self.ramp_time)
        # d^k/dθ^k (cos θ, sin θ) = (cos, sin)(θ + kπ/2)
        shifted = phase[0][None, :] + 0.5 * math.pi * np.arange(5)[:, None]
        shape = np.zeros((5, t.size, 3))
        shape[:, :, 0] = self.radius * np.cos(shifted)
        shape[:, :, 1] = self.radius * np.sin(shifted)
        out = compose(shape, phase)
        out[0] += self.center
        return out


@dataclass(frozen=True)
class FigureEight(Trajectory):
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
        _positive_size(self, "size")
        periodic_timing(self)

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        phase = ramped_phase(t, 2.0 * math.pi / self.period, self.ramp_time)
        k = np.arange(5)[:, None]
        quarter = 0.5 * math.pi * k
        shape = np.zeros((5, t.size, 3))
        # d^k/dθ^k sin(nθ) = n^k sin(nθ + kπ/2)
        shape[:, :, 0] = self.size * np.sin(phase[0][None, :] + quarter)
        shape[:, :, 1] = 0.5 * self.size * 2.0**k * np.sin(2.0 * phase[0][None, :] + quarter)
        out = compose(shape, phase)
        out[0] += self.center
        return out
