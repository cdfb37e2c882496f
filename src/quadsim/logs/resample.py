"""Series on their own clocks onto one clock: interpolation that invents nothing.

A log's topics sample at their own, irregular times. :func:`resample` gives a series' value
at each time of a common clock by linear interpolation between its two neighbouring samples,
and NaN where that would invent data:

- before the series' first sample and after its last (no extrapolation);
- between two samples further apart than ``max_gap`` (a gap or a dropout stays a gap).

An attitude quaternion is interpolated component by component after each sample is given
the sign nearer the one before (q and -q are one attitude), then normalised: over samples
milliseconds apart that is the spherical interpolation to far below the logs' resolution.
"""

from __future__ import annotations

import numpy as np

#: A series' gap: more than this many of its median sample periods between two samples.
GAP_PERIODS = 3.0


def median_period(t: np.ndarray) -> float:
    """The median time between a series' samples (s); inf for fewer than two."""
    return float(np.median(np.diff(t))) if len(t) > 1 else float("inf")


def resample(t: np.ndarray, values: np.ndarray, clock: np.ndarray, max_gap: float) -> np.ndarray:
    """The series (t, values) at the times ``clock`` (module docstring).

    Parameters
    ----------
    t : ndarray, shape (n,)
        The series' sample times (s), non-decreasing.
    values : ndarray, shape (n,) or (n, k)
        Its values.
    clock : ndarray, shape (m,)
        The common clock's times (s).
    max_gap : float
        The longest time between two samples interpolated across (s).

    Returns
    -------
    ndarray, shape (m,) or (m, k)
        NaN where the series has no value by these rules.
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    flat = values.ndim == 1
    columns = values[:, None] if flat else values
    out = np.full((len(clock), columns.shape[1]), np.nan)
    if len(t) == 0:
        return out[:, 0] if flat else out
    # The sample at or before each time, and the one after it.
    right = np.searchsorted(t, clock, side="right")
    left = right - 1
    inside = (left >= 0) & (right < len(t))
    exact = (left >= 0) & (left < len(t)) & (t[np.clip(left, 0, len(t) - 1)] == clock)
    a, b = left[inside], right[inside]
    span = t[b] - t[a]
    kept = span <= max_gap
    weight = (clock[inside] - t[a]) / np.where(span > 0.0, span, 1.0)
    blended = columns[a] + (columns[b] - columns[a]) * weight[:, None]
    rows = np.flatnonzero(inside)
    out[rows[kept]] = blended[kept]
    # A time that is a sample's own (the last one among them) keeps that sample.
    out[exact] = columns[left[exact]]
    return out[:, 0] if flat else out


def resample_attitude(t: np.ndarray, q: np.ndarray, clock: np.ndarray, max_gap: float):
    """Quaternions (n, 4) at the times ``clock``, by :func:`resample` after sign continuity,
    normalised (module docstring)."""
    q = np.array(q, dtype=float)
    if len(q) > 1:
        # Sample i's sign s_i = s_(i-1) sign(q_i . q_(i-1)): a running product.
        turn = np.sign(np.einsum("ij,ij->i", q[1:], q[:-1]))
        turn[turn == 0.0] = 1.0
        q[1:] *= np.cumprod(turn)[:, None]
    out = resample(t, q, clock, max_gap)
    return out / np.linalg.norm(out, axis=1, keepdims=True)
