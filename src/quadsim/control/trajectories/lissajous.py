"""A Lissajous curve in space: each axis its own sine of one common phase."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim._util.validation import require_floats
from quadsim.control.trajectories.base import AXES, Trajectory
from quadsim.control.trajectories.periodic import compose, periodic_timing, ramped_phase


@dataclass(frozen=True)
class Lissajous(Trajectory):
    """Three sines of one phase: p_a(t) = center_a + A_a sin(n_a θ + φ_a), a = x, y, z.

    θ = 2π t / period is the common phase (ramped from rest over ``ramp_time``
    exactly as for :class:`~quadsim.control.trajectories.periodic.Circle`), A the
    ``semi_axes`` (the curve's half-extent along each axis), n the ``harmonics``
    (how many times each axis oscillates per period) and φ the ``phase``. With
    n = (1, 2, 0), A = (a, a/2, 0) and φ = 0 it is
    :class:`~quadsim.control.trajectories.periodic.FigureEight`; with n = (3, 2, 1)
    it is the classic 3:2 knot with an altitude wave. The curve closes after one
    period when every n is a whole number. The yaw is held
    constant: a heading along the path would need the velocity's direction,
    which is undefined wherever the horizontal velocity vanishes.

    Without a ramp, the velocity at θ is dp_a/dt = A_a n_a ω cos(n_a θ + φ_a),
    ω = 2π / period, and the acceleration -A_a (n_a ω)² sin(n_a θ + φ_a).
    Derivatives are analytic: d^k/dθ^k sin(nθ + φ) = n^k sin(nθ + φ + kπ/2),
    composed with θ(t) by Faà di Bruno's formula.

    Parameters
    ----------
    semi_axes : tuple of float
        (A_x, A_y, A_z) (m); a negative one mirrors its axis, 0 keeps it still.
    harmonics : tuple of float
        (n_x, n_y, n_z): oscillations of each axis per period, non-negative.
    period : float
        Duration of θ's lap 2π at full speed (s), positive.
    phase : tuple of float
        (φ_x, φ_y, φ_z) (rad); the reference starts at center + A sin φ.
    center : tuple of float
        Centre of the curve (m).
    yaw : float
        Constant yaw (rad).
    ramp_time : float
        Duration of the speed ramp (s), non-negative; 0 for none.
    duration : float
        End of the trajectory (s), positive; default +inf.

    Raises
    ------
    ValueError
        Naming the field: a value that is not finite, a negative harmonic, a
        period that is not positive or a negative ramp.
    """

    semi_axes: tuple[float, float, float]
    harmonics: tuple[float, float, float]
    period: float
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    yaw: float = 0.0
    ramp_time: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "semi_axes", require_floats("semi_axes", self.semi_axes, AXES))
        harmonics = require_floats("harmonics", self.harmonics, AXES)
        for label, value in zip(AXES, harmonics, strict=True):
            if value < 0.0:
                raise ValueError(f"harmonics.{label} must be non-negative, got {value!r}")
        object.__setattr__(self, "harmonics", harmonics)
        object.__setattr__(self, "phase", require_floats("phase", self.phase, AXES))
        periodic_timing(self)

    def _derivatives(self, t: np.ndarray) -> np.ndarray:
        theta = ramped_phase(t, 2.0 * math.pi / self.period, self.ramp_time)
        k = np.arange(5)[:, None, None]
        n = np.asarray(self.harmonics)
        # d^k/dθ^k A sin(nθ + φ) = A n^k sin(nθ + φ + kπ/2), axes last: (5, samples, 3)
        angle = n * theta[0][None, :, None] + np.asarray(self.phase) + 0.5 * math.pi * k
        shape = np.asarray(self.semi_axes) * n**k * np.sin(angle)
        out = compose(shape, theta)
        out[0] += self.center
        return out
