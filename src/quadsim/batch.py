"""Many flights in one call: :func:`fly_batch` (interface; compiled kernel to come).

TEMPORARY STUB: flies each run with :func:`quadsim.simulate` and measures it in
Python. The compiled batched kernel replaces the body of :func:`fly_batch`
with the same inputs, columns and meanings.

Metrics are measured against the commanded value, so they can be accumulated
while the flight runs (no trajectory is kept): for each stepped channel of
:data:`quadsim.scenario.CHANNELS`, with y0 its value at the step sample and A
the setpoint after the step,

- ``<channel>_t98``: time after the step of the first sample with
  (y - y0) / (A - y0) >= 0.98 (s);
- ``<channel>_overshoot``: 100 max(0, max((y - y0) / (A - y0)) - 1) (%);
- ``<channel>_settling_time``: time after the step of the sample following the
  last one with |(y - y0) / (A - y0) - 1| >= 0.02 (s), NaN if the last is outside;
- ``<channel>_rise_time``: 10 % to 90 % of the way (s);
- ``<channel>_final_error``: y at the last valid sample minus A.

A channel that is not stepped (A == y0) has NaN metrics except its final
error. Tracking runs add ``position_error_rms``, ``position_error_max`` (m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .metrics import step_metrics
from .scenario import CHANNEL_STATE_INDEX, CHANNELS

#: Per-channel metric names, in column order.
CHANNEL_METRICS = ("t98", "overshoot", "settling_time", "rise_time", "final_error")
#: Metric columns of every flight, in order (besides ``status``).
METRIC_COLUMNS = (
    "t_end",
    *(f"{channel}_{metric}" for channel in CHANNELS for metric in CHANNEL_METRICS),
    "position_error_rms",
    "position_error_max",
)


@dataclass(frozen=True)
class BatchResult:
    """Per-flight outcomes of :func:`fly_batch`.

    Attributes
    ----------
    status : numpy.ndarray
        (N,) str: "success", "nonfinite" or "gimbal_lock".
    metrics : dict of str to numpy.ndarray
        :data:`METRIC_COLUMNS`, each (N,) float64.
    trajectories : numpy.ndarray or None
        (N, n_recorded, 12) Euler-angle states every ``record_every`` samples
        when asked for, else None.
    """

    status: np.ndarray
    metrics: dict
    trajectories: np.ndarray | None = None

    def table(self) -> dict:
        """Columns ``status`` then :data:`METRIC_COLUMNS`, one row per flight."""
        return {"status": self.status, **self.metrics}


def fly_batch(runs: Sequence, *, threads: int | None = None, record_every: int | None = None):
    """Fly every :class:`~quadsim.scenario_file.RunSpec` of ``runs``; see the module docstring."""
    n = len(runs)
    metrics = {name: np.full(n, math.nan) for name in METRIC_COLUMNS}
    status = np.empty(n, dtype=object)
    for i, run in enumerate(runs):
        result = run.simulate()
        status[i] = result.status
        metrics["t_end"][i] = result.t[-1]
        scenario = run.scenario
        k0 = scenario.step_index
        for channel, index, amplitude in zip(
            CHANNELS, CHANNEL_STATE_INDEX, scenario.amplitudes, strict=True
        ):
            y = result.states[:, index]
            metrics[f"{channel}_final_error"][i] = y[-1] - amplitude
            if y.size < k0 + 2 or y[k0] == amplitude:
                continue
            d = (y[k0:] - y[k0]) / (amplitude - y[k0])
            reached = np.flatnonzero(d >= 0.98)
            tt = result.t[k0:] - result.t[k0]
            metrics[f"{channel}_t98"][i] = tt[reached[0]] if reached.size else math.nan
            m = step_metrics(result.t, y, step_time=result.t[k0], initial=y[k0], final=amplitude)
            metrics[f"{channel}_overshoot"][i] = m.overshoot
            metrics[f"{channel}_settling_time"][i] = m.settling_time
            metrics[f"{channel}_rise_time"][i] = m.rise_time
        if run.tracking:
            from .trajectories import tracking_errors

            reference = run.options.trajectory.reference_table(result.t)
            errors = tracking_errors(result.t, result.states[:, :3], reference)
            metrics["position_error_rms"][i] = errors.rms
            metrics["position_error_max"][i] = errors.max
    return BatchResult(status.astype(str), metrics)
