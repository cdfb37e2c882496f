"""How well a flight tracked its reference: position errors over time.

:func:`tracking_errors` measures a flown position against a reference of
:mod:`quadsim.control.trajectories`; :mod:`quadsim.analysis.measure` reports it for
every tracking run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.control.trajectories.base import (
    REFERENCE_COLUMNS,
    TrajectorySample,
    sample_times,
    trapezoid,
)

__all__ = ["TrackingMetrics", "tracking_errors"]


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
    t = sample_times(t)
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
    rms = math.sqrt(float(trapezoid(distance**2, t)) / span)
    rms_axis = np.sqrt(trapezoid(error**2, t) / span)
    return TrackingMetrics(
        rms=rms,
        max=float(distance.max()),
        rms_axis=tuple(float(v) for v in rms_axis),
        final=float(distance[-1]),
    )
