"""Step-response metrics accumulated sample by sample, so that a flight keeps no trajectory.

The batched loops (:mod:`quadsim.engine.batch_kernel`) measure each flight while it
flies. For each stepped channel of :data:`quadsim._jit.layout.CHANNELS`, with y0
its value at the step sample, A the setpoint after the step and D = A - y0
(the definitions are those of :func:`quadsim.analysis.metrics.step_metrics` with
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

from quadsim._jit import layout
from quadsim._jit.fused import fma
from quadsim._jit.layout import CHANNELS
from quadsim._jit.precision import real
from quadsim._jit.tuples import column, store_column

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
#: First row of the seed-metric accumulators a single flight adds after the batch's
#: layout.N_ACCUMULATOR rows: one channel block per channel, started at sample 0 from 0.
ACC_SEED = layout.N_ACCUMULATOR
#: Then, for a tracking flight: 3 rows, the sums of the squared x, y, z position errors
#: over the samples (m^2), and 3 rows, those errors at the last valid sample (m).
ACC_AXIS_SQ = ACC_SEED + len(CHANNELS) * layout.ACC_CHANNEL_SIZE
ACC_LAST_ERROR = ACC_AXIS_SQ + 3
#: Rows of a single flight's accumulators: the batch's, the seed metric's, the tracking's.
N_ACCUMULATOR_SINGLE = ACC_LAST_ERROR + 3
#: What a loop measures while it flies: nothing, the batch's metrics, or those and the
#: seed's t98 and overshoot (a single flight with decimated logging).
MEASURE_NONE, MEASURE_STEP, MEASURE_SEED = 0, 1, 2
_ACC_CONSTANTS = (0.0,) * layout.ACC_CONSTANTS
_ACC_RUNNING = (0.0,) * layout.ACC_RUNNING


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
    sign = math.copysign(real(1.0, D), D)
    return (-sign * y0, sign, size, lower * size, upper * size, reached * size,
            band * size)  # fmt: skip


@njit(cache=True, inline="always")
def running_at_step(last):
    """The running accumulators (ACC_BEFORE .. ACC_LAST_VALUE) before the step sample.

    ``last`` is the value at the last valid sample so far (NaN: none).
    """
    zero = real(0.0, last)
    return (zero, zero, zero, real(-1.0, last), real(-math.inf, last), last)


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
    # The constants in the precision of the values (quadsim._jit.precision).
    one, zero = real(1.0, y), real(0.0, y)
    excursion = fma(sign, y if valid else real(math.nan, y), offset)
    # Selects, not max() or branches: numba's max() stops the loop around it vectorising.
    peak = excursion if excursion > peak else peak
    before_lower += one if peak < lower else zero
    before_upper += one if peak < upper else zero
    before_reached += one if peak < reached else zero
    # |fl(d - D)| = |fl(sign(D) d - |D|)| by the same symmetry, with d = fl(y - y0).
    last_outside = real(k, y) if abs(excursion - size) >= band else last_outside
    return (before_lower, before_upper, before_reached, last_outside, peak,
            y if valid else last)  # fmt: skip


def accumulate_samples(constants, running, k, values, valid):
    """:func:`accumulate_channel` over samples k, k + 1, ...: their values and whether
    each is valid (nonzero) are the tuples ``values`` and ``valid``."""
    for i in range(len(values)):
        running = accumulate_channel(constants, running, k + i, values[i],
                                     valid[i] != real(0.0, valid[i]))  # fmt: skip
    return running


@overload(accumulate_samples, inline="always")
def _accumulate_samples_compiled(constants, running, k, values, valid):
    # One call per sample, written out: a loop here would stop the batched loop over
    # vehicles that calls this from vectorising.
    lines = "".join(
        f"    running = accumulate_channel(constants, running, k + {i}, values[{i}], "
        f"valid[{i}] != real(0.0, valid[{i}]))\n"
        for i in range(len(values))
    )
    namespace: dict = {"accumulate_channel": accumulate_channel, "real": real}
    exec(f"def impl(constants, running, k, values, valid):\n{lines}    return running\n",
         namespace)  # fmt: skip
    return namespace["impl"]


@njit(cache=True, error_model="numpy")
def _accumulate_column(acc, start, v, k, y):
    """The running accumulators of the channel block at row ``start``, column v, after a
    valid sample k of value y."""
    constants = column(acc, start, v, _ACC_CONSTANTS)
    running = column(acc, start + layout.ACC_CONSTANTS, v, _ACC_RUNNING)
    store_column(acc, start + layout.ACC_CONSTANTS, v,
                 accumulate_channel(constants, running, k, y, True))  # fmt: skip


@njit(cache=True, error_model="numpy")
def _start_column(acc, start, v, y0, setpoint, thresholds):
    """The channel block at row ``start``, column v, at the step sample, value y0."""
    last = acc[start + layout.ACC_LAST_VALUE, v]
    store_column(acc, start, v, channel_at_step(y0, setpoint, thresholds, last))


@njit(cache=True, error_model="numpy")
def accumulate(acc, v, k, k0, observed, setpoints, thresholds, reference, tracking):
    """Vehicle v's accumulators (column v of ``acc``) after its valid Euler-angle state at k.

    ``setpoints`` are the four setpoints after the step (layout.STEP_AMPLITUDE).
    (Calls, not inlined: numba's inliner mixed up four inlined copies of one function.)
    """
    channels = (observed[layout.Z], observed[layout.PHI], observed[layout.THETA],
                observed[layout.PSI])  # fmt: skip
    if k == k0:
        for c in range(4):
            _start_column(acc, c * layout.ACC_CHANNEL_SIZE, v, channels[c], setpoints[c],
                          thresholds)  # fmt: skip
    for c in range(4):
        _accumulate_column(acc, c * layout.ACC_CHANNEL_SIZE, v, k, channels[c])
    if tracking:
        i = min(k, reference.shape[0] - 1)
        ex = observed[layout.X] - reference[i, layout.REF_POSITION]
        ey = observed[layout.Y] - reference[i, layout.REF_POSITION + 1]
        ez = observed[layout.Z] - reference[i, layout.REF_POSITION + 2]
        e2 = ex * ex + ey * ey + ez * ez
        acc[layout.ACC_POSITION_SQ, v] += e2
        acc[layout.ACC_POSITION_MAX, v] = max(acc[layout.ACC_POSITION_MAX, v], math.sqrt(e2))


@njit(cache=True, error_model="numpy")
def accumulate_seed(acc, v, k, observed, setpoints, thresholds):
    """The seed-metric accumulators (rows :data:`ACC_SEED` on) after a valid sample k.

    The seed's metric (:func:`quadsim.analysis.metrics.seed_metrics`) reads the whole
    record against the amplitude A: a channel block started at sample 0 with
    y0 = 0 and setpoint A. Its excursion is sign(A) y exactly (the offset is
    -0), so its first sample reaching the 98 % level is the first with
    sign(A) y >= fl(0.98 |A|), the script's test, and its peak is max(sign(A) y).
    """
    channels = (observed[layout.Z], observed[layout.PHI], observed[layout.THETA],
                observed[layout.PSI])  # fmt: skip
    for c in range(4):
        start = ACC_SEED + c * layout.ACC_CHANNEL_SIZE
        if k == 0:
            _start_column(acc, start, v, 0.0, setpoints[c], thresholds)
        _accumulate_column(acc, start, v, k, channels[c])


@njit(cache=True, error_model="numpy")
def accumulate_tracking(acc, v, k, observed, reference):
    """The per-axis tracking accumulators (:data:`ACC_AXIS_SQ`, :data:`ACC_LAST_ERROR`)
    after a valid sample k: what a time average of the errors needs besides sample 0."""
    i = min(k, reference.shape[0] - 1)
    for a in range(3):
        e = observed[layout.X + a] - reference[i, layout.REF_POSITION + a]
        acc[ACC_AXIS_SQ + a, v] += e * e
        acc[ACC_LAST_ERROR + a, v] = e


@njit(cache=True, error_model="numpy")
def start_accumulators(acc, v, thresholds):
    """Column v of ``acc`` before the first sample: nothing measured yet."""
    for c in range(4):
        store_column(acc, c * layout.ACC_CHANNEL_SIZE, v,
                     channel_at_step(0.0, 0.0, thresholds, math.nan))  # fmt: skip
    acc[layout.ACC_POSITION_SQ, v] = 0.0
    acc[layout.ACC_POSITION_MAX, v] = 0.0
    if acc.shape[0] >= N_ACCUMULATOR_SINGLE:
        for c in range(4):
            store_column(acc, ACC_SEED + c * layout.ACC_CHANNEL_SIZE, v,
                         channel_at_step(0.0, 0.0, thresholds, math.nan))  # fmt: skip
        for a in range(3):
            acc[ACC_AXIS_SQ + a, v] = 0.0
            acc[ACC_LAST_ERROR + a, v] = math.nan


def seed_metrics_of(acc: np.ndarray, n_valid: int, amplitudes, h: float, time_offset: float):
    """The seed's (t98, overshoot_pct) of each channel of one flight from its accumulators.

    Equal to :func:`quadsim.analysis.metrics.seed_metrics` of the flight's full record
    (``t = k h``) with ``time_offset``; a channel not stepped (amplitude 0) gives
    None.

    Parameters
    ----------
    acc : numpy.ndarray
        (:data:`N_ACCUMULATOR_SINGLE`,) accumulators of a flight measured with
        :data:`MEASURE_SEED`.
    n_valid : int
        Its valid samples.
    amplitudes : sequence of float
        The step amplitude of each channel (m or rad).
    h : float
        Sampling interval (s).
    time_offset : float
        Time subtracted from the 98 % sample time (s).

    Returns
    -------
    list of (float, float) or None
        t98 (s, NaN if never reached) and overshoot (%), per channel.
    """
    found = []
    for c, amplitude in enumerate(amplitudes):
        if amplitude == 0.0:
            found.append(None)
            continue
        start = ACC_SEED + c * layout.ACC_CHANNEL_SIZE
        reached = int(acc[start + layout.ACC_BEFORE + 2])
        t98 = reached * h - time_offset if reached < n_valid else math.nan
        # The peak is max(sign(A) y): max(y) for A > 0, -min(y) for A < 0, both exactly.
        peak = float(acc[start + layout.ACC_PEAK])
        extreme = peak if amplitude > 0.0 else -peak
        found.append((float(t98), (extreme - amplitude) / amplitude * 100.0))
    return found


def tracking_of(acc: np.ndarray, n_valid: int, first_error) -> tuple:
    """(rms, max, rms per axis, final) position errors (m) of one tracking flight from its
    accumulators, as :func:`quadsim.analysis.tracking.tracking_errors` defines them on all
    its samples (time averages by the trapezoid rule, equal here up to rounding).

    Parameters
    ----------
    acc : numpy.ndarray
        (:data:`N_ACCUMULATOR_SINGLE`,) accumulators of a flight measured with
        MEASURE_SEED.
    n_valid : int
        Its valid samples, at least 2.
    first_error : sequence of float
        The x, y, z position errors at sample 0 (m), which the log holds.
    """
    first = np.asarray(first_error, dtype=float)
    last = acc[ACC_LAST_ERROR : ACC_LAST_ERROR + 3]
    # Trapezoid rule on a uniform grid: the sum less half the end samples, over n - 1 steps.
    axis_sq = (acc[ACC_AXIS_SQ : ACC_AXIS_SQ + 3] - 0.5 * (first**2 + last**2)) / (n_valid - 1)
    total = (acc[layout.ACC_POSITION_SQ] - 0.5 * (np.sum(first**2) + np.sum(last**2))) / (
        n_valid - 1
    )
    return (
        math.sqrt(float(total)), float(acc[layout.ACC_POSITION_MAX]),
        tuple(float(v) for v in np.sqrt(axis_sq)), math.sqrt(float(np.sum(last**2))),
    )  # fmt: skip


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
