"""The order in which ``make test``'s two processes take the test files.

``make test`` runs pytest-xdist with ``--dist loadfile --no-loadscope-reorder``: each
file runs whole in one process, the files handed out in the order collected. The files
that take longest on a cold run (most of it numba compiling loop variants that only
tests fly, or a browser) go first, longest first, so that the last files handed out are
short ones and neither process waits for the other at the end; then the rest, in their
own order. Seconds measured by ``make test`` from a fresh clone on the project's
2-core machine (``--durations``, summed per file); the order matters, not the numbers.
"""

from __future__ import annotations

#: Test files, longest on a cold run first.
SLOW_FIRST = (
    # ~200 s: the x500's sensing flight and the replay's stepper (test_log_roundtrip.py, later
    # in the order, flies the same loop variant from the cache)
    "test_log_identify.py",
    "test_stepping.py",  # 80 s: the stepper's four loop variants
    "test_envs.py",  # 59 s: the environments' kernel, both bodies
    "test_estimation_consistency.py",  # 55 s: the ESKF's replay compiles, then 400 flights
    "test_report_browser.py",  # 43 s: chromium
    "test_batch.py",  # 37 s: the batch loops beyond the seed's
    "test_sweep.py",  # 38 s
    "test_tuning.py",  # 38 s
    "test_sweep_cli.py",  # 35 s
    "test_estimation_eskf.py",  # 28 s
    "test_compile_cache.py",  # 27 s
    "test_outputs.py",  # 25 s
    "test_report_html.py",  # 22 s
)
_RANK = {name: rank for rank, name in enumerate(SLOW_FIRST)}


def pytest_collection_modifyitems(items) -> None:
    """Put the items of :data:`SLOW_FIRST`'s files first, in its order (a stable sort)."""
    items.sort(key=lambda item: _RANK.get(item.path.name, len(SLOW_FIRST)))
