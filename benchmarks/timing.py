"""The benchmarks' timer: the median wall time of repeated calls (imported by the scripts
beside it, which Python runs with this folder on its path)."""

from __future__ import annotations

import statistics
import time


def median_seconds(action, repeats: int, warm_up: bool = False) -> float:
    """Median wall time (s) of ``action()`` over ``repeats`` calls; with ``warm_up``, after
    one untimed call (a compile or a cache load)."""
    if warm_up:
        action()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        action()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
