"""The order in which ``make test``'s two processes take the test files.

``make test`` runs pytest-xdist with ``--dist loadfile --no-loadscope-reorder``: each
file runs whole in one process, the files handed out in the order collected. The files
that take longest on a cold run (most of it numba compiling loop variants that only
tests fly, or a browser) go first, longest first, so that the last files handed out are
short ones and neither process waits for the other at the end; then the rest, in their
own order. Seconds measured on a cold run of ``make test``'s suite on the project's
2-core machine (2026-12-24: the 60 slowest ``--durations`` summed per file, so the smaller
files' figures are low bounds or left out); the order matters, not the numbers.
"""

from __future__ import annotations

#: ``--compile-report=DIR``: numba's compiles per test (tests/compile_report.py).
pytest_plugins = ["compile_report"]

#: Test files, longest on a cold run first.
SLOW_FIRST = (
    "test_env_observation.py",  # 138 s: the environments' sensor and estimate variants
    # Second, so that the other process starts on it: it compiles the default environment
    # (and the stepper's seed variant), which test_env_observation's estimate test (and
    # test_stepping) fly too, before they come to it, and they load it from the cache
    # instead of compiling it at the same time (19 s and 6 s more, in the compile report).
    "test_envs.py",  # 61 s: the environments' kernel, both bodies
    "test_sweep.py",  # 67 s: the example sweeps' batch loops (the ESKF's among them)
    "test_batch.py",  # 64 s: the batch loops beyond the seed's
    "test_precision.py",  # 148 s alone: the float32 variants, and IR compiled afresh
    "test_stepping.py",  # 59 s: the stepper's four loop variants
    "test_report_browser.py",  # 51 s: chromium
    "test_env_sb3.py",  # same-step episodes in the rotor_speeds action mode
    "test_log_identify.py",  # the replay's stepper (the x500's sensing flight is warmed)
    "test_compile_cache.py",  # 34 s
    "test_estimation_consistency.py",
    "test_sweep_cli.py",  # 24 s
    "test_report_html.py",  # 23 s
    "test_train_policy.py",  # three tasks' shortened training
    "test_tuning.py",
    "test_estimation_eskf.py",
    "test_outputs.py",  # 18 s
)
_RANK = {name: rank for rank, name in enumerate(SLOW_FIRST)}


def pytest_collection_modifyitems(items) -> None:
    """Put the items of :data:`SLOW_FIRST`'s files first, in its order (a stable sort)."""
    items.sort(key=lambda item: _RANK.get(item.path.name, len(SLOW_FIRST)))
