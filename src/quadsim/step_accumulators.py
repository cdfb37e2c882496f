"""Step-response metrics accumulated sample by sample, so that a flight keeps no trajectory.

The batched loops (:mod:`quadsim.batch_kernel`) measure each flight while it
flies. For each stepped channel of :data:`quadsim.scenario.CHANNELS`, with y0
its value at the step sample, A the setpoint after the step and D = A - y0
(the definitions are those of :func:`quadsim.metrics.step_metrics` with
``initial=y0, final=A``):

- ``<channel>_t98``: time after the step of the first sample with
  sign(D) (y - y0 - 0.98 D) >= 0 (s);
- ``<channel>_overshoot``: ``stepinfo`` overshoot (%);
- ``<channel>_settling_time``: time after the step of the sample following the
  last one with |(y - y0) - D| >= 0.02 |D| (s); NaN if the last valid sample
  is outside the band;
- ``<channel>_rise_time``: 10 % to 90 % of the way (s);
- ``<channel>_final_error``: y at the last valid sample minus A (m or rad).

A channel that is not stepped (D == 0), or a flight with fewer than two valid
samples from the step on, has NaN metrics except its final error.

How: at the step sample :func:`start_channel` fixes sign(D), |D|, -sign(D) y0
and the levels to reach; then :func:`accumulate_channel` takes every sample. The first
sample that reaches a level is the first whose running peak reaches it, and
the peak never decreases, so that sample is k0 + the number of samples whose
peak was still below the level: one comparison and one addition per level,
the same for every vehicle, with no "found yet" test. That is what lets the
loop over vehicles vectorise. The test is exact, not approximate:
sign(D) (d - c D) >= 0 if and only if sign(D) d >= c |D| in floating point,
since fl(c D) = sign(D) fl(c |D|) and a rounded difference keeps its sign.
:func:`metrics_of` turns the accumulators into the metrics with numpy.

Accumulator layout: ``layout.ACC_*``, one column per flight.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import overload

from . import layout
from .fused import fma
from .scenario import CHANNELS

#: Per-channel metric names, in column order.
CHANNEL_METRICS = ("t98", "overshoot", "settling_time", "rise_time", "final_error")
#: Metric columns of every flight, in order (besides ``status``).
METRIC_COLUMNS = (
    "t_end",
    *(f"{channel}_{metric}" for channel in CHANNELS for metric in CHANNEL_METRICS),
    "position_error_rms",
    "position_error_max",
)
#: The fractions of the step: stepinfo's rise limits and settling band, the seed's 98 %.
RISE_LIMITS = (0.1, 0.9)
REACHED_FRACTION = 0.98
SETTLING_BAND = 0.02
#: What the loops take: (lower rise limit, upper rise limit, reached fraction, band).
THRESHOLDS = (*RISE_LIMITS, REACHED_FRACTION, SETTLING_BAND)


@njit(cache=True, inline="always")
def start_channel(y0, setpoint, thresholds):
    """The constant accumulators (ACC_OFFSET .. ACC_BAND) of a channel at the step sample.

    Parameters
    ----------
    y0 : float
        The channel's value at the step sample (m or rad).
    setpoint : float
        Its setpoint after the step (m or rad).
    thresholds : tuple of float
        :data:`THRESHOLDS`.
    """
    lower, upper, reached, band = thresholds
    D = setpoint - y0
    size = abs(D)
    sign = math.copysign(1.0, D)
    return (-sign * y0, sign, size, lower * size, upper * size, reached * size,
            band * size)  # fmt: skip


@njit(cache=True, inline="always")
def running_at_step(last):
    """The running accumulators (ACC_BEFORE .. ACC_LAST_VALUE) before the step sample.

    ``last`` is the value at the last valid sample so far (NaN: none).
    """
    return (0.0, 0.0, 0.0, -1.0, -math.inf, last)


@njit(cache=True, inline="always")
def channel_at_step(y0, setpoint, thresholds, last):
    """All of a channel's accumulators at the step sample: :func:`start_channel`'s
    constants, then :func:`running_at_step`. (With y0 = setpoint = 0 and ``last`` NaN:
    the accumulators before the first sample, read only from the step on.)"""
    return start_channel(y0, setpoint, thresholds) + running_at_step(last)


@njit(cache=True, inline="always")
def accumulate_channel(constants, running, k, y, valid):
    """A channel's running accumulators after sample k, whose value is y.

    An invalid sample (``valid`` false: the flight has stopped) counts as NaN,
    for which every comparison below is false, so it changes nothing but the
    counts: those go on growing past the last valid sample, and
    :func:`metrics_of` reads that as "not reached".
    """
    offset, sign, size, lower, upper, reached, band = constants
    before_lower, before_upper, before_reached, last_outside, peak, last = running
    # sign(D) (y - y0) as fl(sign y + offset): rounding to nearest commutes with a change
    # of sign, so this is sign(D) fl(y - y0) exactly, in one instruction.
    excursion = fma(sign, y if valid else math.nan, offset)
    # Selects, not max() or branches: numba's max() stops the loop around it vectorising.
    peak = excursion if excursion > peak else peak
    before_lower += 1.0 if peak < lower else 0.0
    before_upper += 1.0 if peak < upper else 0.0
    before_reached += 1.0 if peak < reached else 0.0
    # |fl(d - D)| = |fl(sign(D) d - |D|)| by the same symmetry, with d = fl(y - y0).
    last_outside = float(k) if abs(excursion - size) >= band else last_outside
    return (before_lower, before_upper, before_reached, last_outside, peak,
            y if valid else last)  # fmt: skip


def accumulate_samples(constants, running, k, values, valid):
    """:func:`accumulate_channel` over samples k, k + 1, ...: their values and whether
    each is valid (nonzero) are the tuples ``values`` and ``valid``."""
    for i in range(len(values)):
        running = accumulate_channel(constants, running, k + i, values[i], valid[i] != 0.0)
    return running


@overload(accumulate_samples, inline="always")
def _accumulate_samples_compiled(constants, running, k, values, valid):
    # One call per sample, written out: a loop here would stop the batched loop over
    # vehicles that calls this from vectorising.
    lines = "".join(
        f"    running = accumulate_channel(constants, running, k + {i}, values[{i}], "
        f"valid[{i}] != 0.0)\n"
        for i in range(len(values))
    )
    namespace: dict = {"accumulate_channel": accumulate_channel}
    exec(f"def impl(constants, running, k, values, valid):\n{lines}    return running\n",
         namespace)  # fmt: skip
    return namespace["impl"]


def metrics_of(
    acc: np.ndarray, n_valid: np.ndarray, k0: int, setpoints: np.ndarray, h: float,
    tracking: bool,
) -> dict:  # fmt: skip
    """The :data:`METRIC_COLUMNS` of a group of flights from their accumulators.

    Parameters
    ----------
    acc : numpy.ndarray
        (layout.N_ACCUMULATOR, N) accumulators after the flights.
    n_valid : numpy.ndarray
        (N,) valid samples of each flight.
    k0 : int
        The step's sample.
    setpoints : numpy.ndarray
        (N, 4) setpoints after the step (layout.STEP_AMPLITUDE).
    h : float
        Sampling interval (s).
    tracking : bool
        Whether the position-error accumulators were kept.

    Returns
    -------
    dict of str to numpy.ndarray
        One (N,) float64 array per column.
    """
    size = acc.shape[1]
    metrics = {"t_end": (n_valid - 1) * h}
    measurable = n_valid >= k0 + 2

    def first_sample(before):
        """The first sample past a level (from its count), and whether it is a valid one."""
        sample = k0 + before.astype(np.int64)
        return sample, measurable & (sample < n_valid)

    nan = np.full(size, math.nan)
    for c, channel in enumerate(CHANNELS):
        block = acc[c * layout.ACC_CHANNEL_SIZE : (c + 1) * layout.ACC_CHANNEL_SIZE]
        setpoint = setpoints[:, layout.STEP_AMPLITUDE + c]
        size = block[layout.ACC_SIZE]
        defined = measurable & (size != 0.0)
        reached, found = first_sample(block[layout.ACC_BEFORE + 2])
        metrics[f"{channel}_t98"] = np.where(defined & found, reached * h - k0 * h, nan)
        d_os = np.abs(block[layout.ACC_PEAK]) - size
        with np.errstate(divide="ignore", invalid="ignore"):
            overshoot = np.where(d_os > 0, np.abs(100.0 * d_os / size), 0.0)
        metrics[f"{channel}_overshoot"] = np.where(defined, overshoot, nan)
        last_outside = block[layout.ACC_LAST_OUTSIDE]
        settled = np.where(last_outside < 0.0, k0, last_outside + 1).astype(np.int64)
        settling = np.where(settled < n_valid, settled * h - k0 * h, math.nan)
        metrics[f"{channel}_settling_time"] = np.where(defined, settling, nan)
        lower, lower_found = first_sample(block[layout.ACC_BEFORE])
        upper, upper_found = first_sample(block[layout.ACC_BEFORE + 1])
        rise = np.where(lower_found & upper_found, upper * h - lower * h, nan)
        metrics[f"{channel}_rise_time"] = np.where(defined, rise, nan)
        metrics[f"{channel}_final_error"] = block[layout.ACC_LAST_VALUE] - setpoint
    if tracking:
        metrics["position_error_rms"] = np.sqrt(acc[layout.ACC_POSITION_SQ] / n_valid)
        metrics["position_error_max"] = acc[layout.ACC_POSITION_MAX].copy()
    else:
        metrics["position_error_rms"] = nan
        metrics["position_error_max"] = nan.copy()
    return metrics
