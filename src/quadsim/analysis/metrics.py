"""Step-response metrics for sampled responses.

Two families of metrics live here, deliberately kept apart:

* :func:`step_metrics` computes the MATLAB ``stepinfo`` characteristics with
  exactly the definitions that python-control's ``control.step_info``
  implements (version 0.10.2), generalised to a step that happens at
  ``step_time`` from a non-zero ``initial`` level.
* :func:`seed_metrics` reproduces the two numbers the seed report's script
  prints (a 98 % reach time and a percentage overshoot).  They are *not*
  ``stepinfo`` quantities and are named for what they are, so they are never
  mistaken for a settling time or a ``stepinfo`` overshoot.

Only numpy is used; ``control`` is a test-only reference.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from quadsim._util.validation import require_float

__all__ = ["SeedMetrics", "StepMetrics", "seed_metrics", "step_metrics"]


class _FloatRecord:
    """Mixin of the metric dataclasses: conversion to a plain dict."""

    def as_dict(self) -> dict[str, float]:
        """Return the metrics as a plain ``dict`` of Python floats.

        Returns
        -------
        dict of str to float
            Field name → value, in the units documented on the class.
        """
        return {key: float(value) for key, value in asdict(self).items()}


@dataclass(frozen=True)
class StepMetrics(_FloatRecord):
    """Step-response characteristics with ``stepinfo`` definitions.

    All times are measured from the step instant (``step_time`` of
    :func:`step_metrics`); levels are in the absolute units of the signal.

    Attributes
    ----------
    rise_time : float
        Time [s] from the first sample at or beyond the lower rise limit to the
        first sample at or beyond the upper rise limit (10 % → 90 % of the step
        by default).  NaN if either limit is never reached.
    settling_time : float
        Time [s] after the step of the first sample following the last sample
        outside the settling band.  NaN if the last sample is still outside.
    settling_min : float
        Minimum level [signal units] from the upper rise-limit sample on,
        including ``steady_state``.  NaN if the response never rises.
    settling_max : float
        Maximum level [signal units] from the upper rise-limit sample on,
        including ``steady_state``.  NaN if the response never rises.
    overshoot : float
        Overshoot [%] of the step size; 0 when there is none.
    undershoot : float
        Undershoot [%] of the step size (excursion to the opposite side of the
        initial level); 0 when there is none.
    peak : float
        Absolute level ``|y|`` [signal units] at the sample of largest
        deviation from the initial level, as MATLAB's ``stepinfo`` and
        python-control's ``step_info`` report ``Peak``: positive for a
        negative-going step too.
    peak_time : float
        Time [s] after the step of that sample (the first one on ties).
    steady_state : float
        Final level [signal units] the step is measured against.
    """

    rise_time: float
    settling_time: float
    settling_min: float
    settling_max: float
    overshoot: float
    undershoot: float
    peak: float
    peak_time: float
    steady_state: float


@dataclass(frozen=True)
class SeedMetrics(_FloatRecord):
    """The two step metrics printed by the seed report's script.

    Attributes
    ----------
    t98 : float
        Time [s] of the first sample at which the response reaches 98 % of the
        commanded amplitude, minus the script's fixed offset.  NaN if never
        reached.
    overshoot_pct : float
        ``(max(y) - amplitude) / amplitude * 100`` [%].  Not clipped at zero:
        a response that never reaches the amplitude gives a negative value,
        exactly as the script prints it.
    """

    t98: float
    overshoot_pct: float


def _validate_series(t: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    """Check and convert a sampled response at the API boundary.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    y : array_like
        Response samples [signal units].

    Returns
    -------
    t, y : numpy.ndarray
        1-D float arrays of equal length.

    Raises
    ------
    ValueError
        If either is not 1-D, lengths differ or are below 2, a value is not
        finite, or ``t`` is not strictly increasing.
    """
    t_arr = np.asarray(t, dtype=float)
    y_arr = np.asarray(y, dtype=float)
    if t_arr.ndim != 1:
        raise ValueError(f"t must be 1-D; got shape {t_arr.shape}")
    if y_arr.ndim != 1:
        raise ValueError(f"y must be 1-D; got shape {y_arr.shape}")
    if t_arr.size != y_arr.size:
        raise ValueError(
            f"t and y must have equal length; got len(t)={t_arr.size}, len(y)={y_arr.size}"
        )
    if t_arr.size < 2:
        raise ValueError(f"t and y need at least 2 samples; got {t_arr.size}")
    for name, arr in (("t", t_arr), ("y", y_arr)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{name} must be finite; got {name}[{k}]={arr[k]!r}")
    steps = np.diff(t_arr)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"t must be strictly increasing; got t[{k + 1}]={t_arr[k + 1]!r} <= t[{k}]={t_arr[k]!r}"
        )
    return t_arr, y_arr


def step_metrics(
    t: object,
    y: object,
    *,
    step_time: float = 0.0,
    initial: float | None = None,
    final: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepMetrics:
    """Compute ``stepinfo`` step-response characteristics of a sampled signal.

    The definitions are those of MATLAB's ``stepinfo`` as implemented by
    ``control.step_info`` (python-control 0.10.2), applied to the deviation
    ``y - initial`` of the samples taken at or after ``step_time``, with the
    step size ``final - initial``.  With ``initial=0`` and ``step_time=t[0]=0``
    every field equals ``control.step_info(y, t, yfinal=final)`` for a step
    whose largest-magnitude sample is non-negative (see Notes for ``peak``).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], finite and strictly increasing, ``n >= 2``.
    y : array_like, shape (n,)
        Response samples [signal units], finite.
    step_time : float, optional
        Instant [s] at which the step is applied; must lie in
        ``[t[0], t[-1])`` with at least two samples at or after it.  Samples
        before it are ignored (with a relative tolerance of 1e-9 so that a
        sample that is ``step_time`` up to rounding is kept).  All reported
        times are measured from it.  Default 0.
    initial : float, optional
        Level [signal units] before the step.  Default: ``y`` at the first
        sample used.
    final : float, optional
        Steady-state level [signal units] after the step.  Default: the last
        sample of ``y``.  A non-finite value gives NaN metrics, as in
        ``control.step_info``.
    settling_threshold : float, optional
        Half-width of the settling band as a fraction of the step size, in
        (0, 1).  Default 0.02 (2 %).
    rise_limits : tuple of float, optional
        ``(lower, upper)`` fractions of the step size delimiting the rise,
        ``0 <= lower < upper <= 1``.  Default ``(0.1, 0.9)``.

    Returns
    -------
    StepMetrics
        The characteristics; see :class:`StepMetrics` for units.  A step of
        zero size (``final == initial``) yields NaN everywhere except
        ``steady_state``.

    Raises
    ------
    ValueError
        On malformed ``t``/``y``, a non-finite ``initial`` or ``step_time``,
        ``settling_threshold`` outside (0, 1), bad ``rise_limits`` or a
        ``step_time`` outside the record; the message names the argument.

    Notes
    -----
    With ``d = y - initial``, ``D = final - initial`` and ``s = sign(D)``:

    * rise: first index with ``s*(d - lower*D) >= 0`` to first index with
      ``s*(d - upper*D) >= 0``; ``control.step_info`` raises ``IndexError``
      when a limit is never reached, here the rise fields become NaN;
    * settling: first sample after the last one with
      ``|d/D - 1| >= settling_threshold``;
    * ``settling_min/max``: ``min/max`` of ``y`` from the upper rise index on
      and of ``final``;
    * overshoot: ``|100*(|max(s*d)| - |D|)/D|`` if positive, else 0;
    * undershoot: ``-100*d_u/D`` where ``d_u`` is the sample minimising
      ``s*d``, if ``s*d_u < 0``, else 0;
    * peak: ``|initial + d|`` at the sample of largest ``|d|`` (first on
      ties); from an initial level of 0 that is ``control.step_info``'s
      ``Peak``, ``max |y|``, for steps of either sign.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> m = step_metrics(t, 1.0 - np.exp(-t), final=1.0)
    >>> round(m.rise_time, 2), m.overshoot
    (2.2, 0.0)
    """
    t_arr, y_arr = _validate_series(t, y)
    step_time = require_float("step_time", step_time)
    settling_threshold = require_float("settling_threshold", settling_threshold)
    if not 0.0 < settling_threshold < 1.0:
        raise ValueError(f"settling_threshold must be in (0, 1); got {settling_threshold!r}")
    try:
        lower, upper = (float(v) for v in rise_limits)
    except (TypeError, ValueError):
        raise ValueError(
            f"rise_limits must be a pair of numbers (lower, upper); got {rise_limits!r}"
        ) from None
    if not (math.isfinite(lower) and math.isfinite(upper) and 0.0 <= lower < upper <= 1.0):
        raise ValueError(f"rise_limits must satisfy 0 <= lower < upper <= 1; got {rise_limits!r}")

    # The tolerance keeps a sample whose time is step_time up to rounding
    # (t built as k*dt rarely hits e.g. 0.999 exactly); it is applied to the
    # range check too so that step_time == t[0] computed differently passes.
    tol = 1e-9 * max(1.0, abs(step_time))
    if not (t_arr[0] - tol <= step_time < t_arr[-1]):
        raise ValueError(
            f"step_time must lie in [t[0], t[-1]) = [{t_arr[0]!r}, {t_arr[-1]!r}); "
            f"got {step_time!r}"
        )
    used = t_arr >= step_time - tol
    if np.count_nonzero(used) < 2:
        raise ValueError(f"step_time={step_time!r} leaves fewer than 2 samples at or after it")
    # t is increasing, so the used samples are a contiguous tail.
    tt = t_arr[used]
    yy = y_arr[used]

    y0 = float(yy[0]) if initial is None else require_float("initial", initial)
    # final may be NaN/inf on purpose (an unstable system's dc gain), which
    # step_info maps to NaN metrics, so it is not rejected here.
    try:
        yf = float(yy[-1]) if final is None else float(final)
    except (TypeError, ValueError):
        raise ValueError(f"final must be a real number; got {final!r}") from None

    nan = math.nan
    if not math.isfinite(yf) or yf == y0:
        # Without a finite, non-zero step size every ratio below is undefined.
        return StepMetrics(nan, nan, nan, nan, nan, nan, nan, nan, yf)

    d = yy - y0
    D = yf - y0
    sgn = math.copysign(1.0, D)

    # Rise time: sign-aware so that a negative-going step is measured the
    # same way as a positive one.
    lower_hits = np.flatnonzero(sgn * (d - lower * D) >= 0)
    upper_hits = np.flatnonzero(sgn * (d - upper * D) >= 0)
    if lower_hits.size and upper_hits.size:
        i_lo = int(lower_hits[0])
        i_hi = int(upper_hits[0])
        rise_time = float(tt[i_hi] - tt[i_lo])
        # Levels after the rise, with the final value included as step_info
        # does, so a response that never crosses final still brackets it.
        settling_min = float(min(yy[i_hi:].min(), yf))
        settling_max = float(max(yy[i_hi:].max(), yf))
    else:
        rise_time = settling_min = settling_max = nan

    # Settling time: the sample right after the last excursion from the band.
    outside = np.flatnonzero(np.abs(d / D - 1.0) >= settling_threshold)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    settling_time = float(tt[settled] - step_time) if settled < tt.size else nan

    # Overshoot, reproducing step_info's |max(s*d)| - |D| literally.
    d_os = abs(float((sgn * d).max())) - abs(D)
    overshoot = abs(100.0 * d_os / D) if d_os > 0 else 0.0

    # Undershoot: only an excursion to the opposite side of the initial level.
    d_us = float(d[int((sgn * d).argmin())])
    undershoot = -100.0 * d_us / D if sgn * d_us < 0 else 0.0

    i_pk = int(np.abs(d).argmax())
    peak = abs(y0 + float(d[i_pk]))
    peak_time = float(tt[i_pk] - step_time)

    return StepMetrics(
        rise_time=rise_time,
        settling_time=settling_time,
        settling_min=settling_min,
        settling_max=settling_max,
        overshoot=float(overshoot),
        undershoot=float(undershoot),
        peak=peak,
        peak_time=peak_time,
        steady_state=yf,
    )


def seed_metrics(
    t: object,
    y: object,
    *,
    amplitude: float = 1.0,
    time_offset: float = 1.0,
) -> SeedMetrics:
    """Compute the seed report's 98 % time and overshoot, as its script does.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], finite and strictly increasing, ``n >= 2``.
    y : array_like, shape (n,)
        Response samples [signal units], finite.  The whole record is used.
    amplitude : float, optional
        Commanded step amplitude [signal units], finite and non-zero.
        Default 1.
    time_offset : float, optional
        Time [s] subtracted from the 98 % sample time.  Default 1.0, the
        value the seed script subtracts, although its step is applied at
        t = 0.999 s; the reported ``t98`` is therefore 1 ms shorter than the
        time actually elapsed since the step.  Kept to reproduce the report.

    Returns
    -------
    SeedMetrics
        ``t98`` [s] (NaN if 98 % is never reached) and ``overshoot_pct`` [%].

    Raises
    ------
    ValueError
        On malformed ``t``/``y`` or a zero or non-finite ``amplitude`` or
        non-finite ``time_offset``; the message names the argument.

    Notes
    -----
    For ``amplitude > 0`` the script's formulas are used verbatim:
    ``t98 = t[first y >= 0.98*amplitude] - time_offset`` and
    ``overshoot_pct = (max(y) - amplitude)/amplitude*100``.  For a negative
    amplitude the comparisons are mirrored (``y <= 0.98*amplitude`` and
    ``min(y)``), because the literal ones would be met by the pre-step level.
    """
    t_arr, y_arr = _validate_series(t, y)
    amplitude = require_float("amplitude", amplitude)
    if amplitude == 0.0:
        raise ValueError(f"amplitude must be non-zero; got {amplitude!r}")
    time_offset = require_float("time_offset", time_offset)

    if amplitude > 0.0:
        reached = np.flatnonzero(y_arr >= 0.98 * amplitude)
        extreme = float(y_arr.max())
    else:
        reached = np.flatnonzero(y_arr <= 0.98 * amplitude)
        extreme = float(y_arr.min())
    t98 = float(t_arr[reached[0]]) - time_offset if reached.size else math.nan
    overshoot_pct = (extreme - amplitude) / amplitude * 100.0
    return SeedMetrics(t98=t98, overshoot_pct=overshoot_pct)
