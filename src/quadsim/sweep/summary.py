"""A finished sweep's summary: the content of ``summary.json``."""

from __future__ import annotations

import numpy as np

from quadsim.sim.batch import ESTIMATION_COLUMNS
from quadsim.sweep.data import SweepSpec
from quadsim.sweep.draws import stepped_channels

#: Quantiles of ``summary.json``, with their names.
QUANTILES = (("p05", 0.05), ("p25", 0.25), ("median", 0.5), ("p75", 0.75), ("p95", 0.95))


def _quantiles(values: np.ndarray) -> dict:
    values = values[np.isfinite(values)]
    if not values.size:
        return {"count": 0}
    return {
        "count": int(values.size),
        "min": float(values.min()),
        **{name: float(np.quantile(values, q)) for name, q in QUANTILES},
        "max": float(values.max()),
        "mean": float(values.mean()),
    }


def summarise(spec: SweepSpec, table: dict) -> dict:
    """The content of ``summary.json`` (``docs/sweeps.md``).

    Counts by status; for each stepped channel the flights that step it, how
    many settled (a finite 2 % settling time) and the share, and quantiles of
    the settling time (s) and overshoot (%) over the flights that settled /
    were measured; quantiles of the tracking error (m) of tracking flights, and of the
    estimate's error RMS and mean NEES of flights on an estimator.
    """
    status = np.asarray(table["status"])
    names, counts = np.unique(status, return_counts=True)
    summary = {
        "name": spec.name,
        "description": spec.description,
        "flights": int(status.size),
        "succeeded": int((status == "success").sum()),
        "failed": int((status != "success").sum()),
        "status": {str(n): int(c) for n, c in zip(names, counts, strict=True)},
        "parameters": list(spec.parameters),
        "channels": {},
    }
    for channel, mask in stepped_channels(spec, table).items():
        settling = np.asarray(table[f"{channel}_settling_time"])[mask]
        settled = int(np.isfinite(settling).sum())
        summary["channels"][channel] = {
            "stepped": int(mask.sum()),
            "settled": settled,
            "share_settled": settled / int(mask.sum()),
            "settling_time": _quantiles(settling),
            "overshoot": _quantiles(np.asarray(table[f"{channel}_overshoot"])[mask]),
        }
    tracking = {
        name: _quantiles(np.asarray(table[name]))
        for name in ("position_error_rms", "position_error_max")
        if name in table and np.isfinite(table[name]).any()
    }
    if tracking:
        summary["tracking"] = tracking
    estimation = {
        name: _quantiles(np.asarray(table[name]))
        for name in ESTIMATION_COLUMNS
        if name in table and np.isfinite(table[name]).any()
    }
    if estimation:
        summary["estimation"] = estimation
    return summary
