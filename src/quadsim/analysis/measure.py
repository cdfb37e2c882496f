"""Measure flights: the seed's metric and the ``stepinfo`` metrics of each channel.

:func:`measure_channels` measures one closed-loop flight from its record;
:func:`fly` flies a :class:`~quadsim.sim.run_spec.RunSpec` and measures it,
from the loop's accumulators when the record was decimated. The reproduction
(:mod:`quadsim.report.reproduce`) and ``quadsim run`` both measure here, so the
seed's manoeuvre gives the same numbers either way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim._jit import layout
from quadsim.analysis.consistency import EstimationMetrics, estimation_metrics
from quadsim.analysis.metrics import SeedMetrics, StepMetrics, seed_metrics, step_metrics
from quadsim.analysis.tracking import TrackingMetrics, tracking_errors
from quadsim.engine.accumulators import metrics_of, seed_metrics_of, tracking_of
from quadsim.physics.params import Preset
from quadsim.sim.result import SimulationResult
from quadsim.sim.run_spec import RunSpec
from quadsim.sim.scenario import CHANNEL_STATE_INDEX, CHANNELS, StepScenario

#: Keys of each channel's entry in ``metrics.json``, in column order of ``metrics.csv``.
METRIC_KEYS = (
    "t98",
    "overshoot_pct",
    "rise_time",
    "settling_time",
    "peak",
    "peak_time",
    "steady_state",
)


@dataclass(frozen=True)
class ChannelOutcome:
    """Metrics of one channel of one reproduced flight."""

    channel: str
    seed: SeedMetrics
    step: StepMetrics

    def as_dict(self) -> dict[str, float]:
        """The :data:`METRIC_KEYS` of this channel."""
        values = {**self.seed.as_dict(), **self.step.as_dict()}
        return {key: values[key] for key in METRIC_KEYS}


@dataclass(frozen=True)
class PresetOutcome:
    """One closed-loop flight of a preset (the reproduction or a scenario file) and its metrics."""

    preset: Preset
    scenario: StepScenario
    result: SimulationResult
    channels: tuple[ChannelOutcome, ...]

    def channel(self, name: str) -> ChannelOutcome:
        """Return the outcome of channel ``name``."""
        return self.channels[CHANNELS.index(name)]


def seed_time_offset(scenario: StepScenario) -> float:
    """Time (s) the seed's ``t98`` is counted from: one sample after the step.

    The author's script steps at sample 1000 of its one-based loop, i.e. at
    t = 0.999 s, and subtracts 1 s = 1000 dt from the 98 % time. The same rule,
    (step index + 1) dt, gives exactly 1.0 for the seed's manoeuvre and keeps
    the metric meaningful for a step at any other time or step size.
    """
    return (scenario.step_index + 1) * scenario.dt


def _undefined_channel(channel: str) -> ChannelOutcome:
    """A channel without metrics: every value NaN (``null`` in ``metrics.json``)."""
    nan = math.nan
    return ChannelOutcome(
        channel=channel,
        seed=SeedMetrics(t98=nan, overshoot_pct=nan),
        step=StepMetrics(nan, nan, nan, nan, nan, nan, nan, nan, nan),
    )


def measure_channels(
    result: SimulationResult, scenario: StepScenario
) -> tuple[ChannelOutcome, ...]:
    """The seed's metric and the ``stepinfo`` metrics of each channel of a flight.

    The seed's metric (t98, overshoot) is taken against the channel's step
    amplitude, from :func:`seed_time_offset`; the ``stepinfo`` metrics are
    measured from ``scenario.step_time``.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop flight of ``scenario``.
    scenario : StepScenario
        What was flown: the step time and each channel's amplitude.

    Returns
    -------
    tuple of ChannelOutcome
        One per channel of :data:`quadsim.sim.scenario.CHANNELS`. A channel that was
        not stepped (amplitude 0), or any channel of a flight that did not run
        to its end or ends less than two samples after the step, has every
        metric NaN: a step response is not defined there.
    """
    measurable = result.success and result.t.size >= scenario.step_index + 2
    channels = []
    for channel, index, amplitude in zip(
        CHANNELS, CHANNEL_STATE_INDEX, scenario.amplitudes, strict=True
    ):
        if not measurable or amplitude == 0.0:
            channels.append(_undefined_channel(channel))
            continue
        y = result.states[:, index]
        channels.append(
            ChannelOutcome(
                channel=channel,
                seed=seed_metrics(
                    result.t, y, amplitude=amplitude, time_offset=seed_time_offset(scenario)
                ),
                step=step_metrics(result.t, y, step_time=scenario.step_time),
            )
        )
    return tuple(channels)


@dataclass(frozen=True, eq=False)
class RunOutcome:
    """A flown :class:`RunSpec`: its result and, in closed loop, each channel's metrics."""

    spec: RunSpec
    result: SimulationResult
    channels: tuple[ChannelOutcome, ...]
    tracking: object | None = None  #: trajectories.TrackingMetrics of a tracking run
    #: consistency.EstimationMetrics of a flight on an estimator
    estimation: EstimationMetrics | None = None

    @property
    def preset_outcome(self) -> PresetOutcome | None:
        """The closed-loop outcome in the reproduction's form; None in open loop."""
        if not self.spec.closed_loop:
            return None
        return PresetOutcome(self.spec.preset, self.spec.scenario, self.result, self.channels)


def fly(spec: RunSpec) -> RunOutcome:
    """Fly ``spec`` and, in closed loop, measure every channel (:func:`measure_channels`).

    A flight with decimated logging (``record_every > 1``) is measured from the
    accumulators the loop kept over every sample (:func:`_accumulated_channels`,
    :func:`_accumulated_tracking`), not from its logged samples.
    """
    result = spec.simulate()
    decimated = result.accumulated is not None
    channels = ()
    if spec.closed_loop:
        channels = (
            _accumulated_channels(result, spec.scenario)
            if decimated
            else measure_channels(result, spec.scenario)
        )
    tracking = None
    if spec.tracking and decimated:
        tracking = _accumulated_tracking(result, spec)
    elif spec.tracking and result.t.size:
        reference = spec.options.trajectory.reference_table(result.t)
        tracking = tracking_errors(result.t, result.states[:, :3], reference)
    estimation = None
    if result.estimate is not None and result.estimate["t"].size:
        estimation = estimation_metrics(result.estimate)
    return RunOutcome(spec, result, channels, tracking, estimation)


def _accumulated_channels(result: SimulationResult, scenario: StepScenario) -> tuple:
    """Each channel's metrics from a decimated flight's accumulators.

    The seed's t98 and overshoot are those of the whole record, exactly as
    :func:`measure_channels` gives them undecimated. Of ``stepinfo``'s, the
    rise time, settling time and overshoot are measured against the setpoint
    (``step_metrics(..., final=setpoint)``, as sweeps measure them) and
    ``steady_state`` is the setpoint; the others (settling_min, settling_max,
    undershoot, peak, peak_time) need the whole record and are NaN.
    """
    nan = math.nan
    n_valid = result.samples
    k0 = scenario.step_index
    acc = result.accumulated
    h = scenario.dt
    step = metrics_of(
        acc[: layout.N_ACCUMULATOR, None], np.array([n_valid]), k0,
        np.array([scenario.amplitudes]), h, False,
    )  # fmt: skip
    seeds = seed_metrics_of(acc, n_valid, scenario.amplitudes, h, seed_time_offset(scenario))
    measurable = result.success and n_valid >= k0 + 2
    channels = []
    for channel, amplitude, seed in zip(CHANNELS, scenario.amplitudes, seeds, strict=True):
        if not measurable or seed is None:
            channels.append(
                ChannelOutcome(channel, SeedMetrics(nan, nan), StepMetrics(*(nan,) * 9))
            )
            continue
        stepinfo = StepMetrics(
            rise_time=float(step[f"{channel}_rise_time"][0]),
            settling_time=float(step[f"{channel}_settling_time"][0]),
            settling_min=nan, settling_max=nan,
            overshoot=float(step[f"{channel}_overshoot"][0]),
            undershoot=nan, peak=nan, peak_time=nan, steady_state=float(amplitude),
        )  # fmt: skip
        channels.append(ChannelOutcome(channel, SeedMetrics(*seed), stepinfo))
    return tuple(channels)


def _accumulated_tracking(result: SimulationResult, spec: RunSpec):
    """A decimated tracking flight's errors over every sample, from its accumulators."""
    if result.samples < 2:
        return None
    first = result.states[0, :3] - spec.options.trajectory.reference_table(result.t[:1])[0, :3]
    rms, largest, rms_axis, final = tracking_of(result.accumulated, result.samples, first)
    return TrackingMetrics(rms=rms, max=largest, rms_axis=rms_axis, final=final)
