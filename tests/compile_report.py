"""pytest option ``--compile-report=DIR``: what the suite compiles, in which test, for how long.

Most of a cold ``make test`` is numba compiling loop variants. With the option, every test
process records each outermost compile numba does (not a load from the cache) from its
``numba:compile`` events: the test running, the compiled function, its argument types and
the seconds it took (nested compiles of the functions it calls included; a compile runs on one
core). Each process writes ``DIR/<run>-<worker>.json`` (``<run>``: the session's start time);
at the end the process that ran the session prints a summary: the compile seconds by function
(and how many variants), by test file, and the variants that more than one process compiled
(both at once: neither found the other's in the cache)::

    QUADSIM_CACHE_DIR=$(mktemp -d) .venv/bin/python -m pytest -n 2 --dist loadfile \\
        --no-loadscope-reorder --compile-report=out/compile-report

(an empty cache: a cold run; ``=``, as pytest reads a DIR after a space as a test path before
it knows the option). Without the option nothing is recorded.
"""

from __future__ import annotations

import collections
import json
import os
import time
from pathlib import Path

from numba.core import event


class _Recorder(event.Listener):
    """Each outermost compile: test, function, argument types, seconds."""

    def __init__(self):
        self.records: list[dict] = []
        self.test = "<collection>"
        self._depth = 0
        self._started = 0.0

    def on_start(self, ev) -> None:
        if self._depth == 0:
            self._started = time.perf_counter()
        self._depth += 1

    def on_end(self, ev) -> None:
        self._depth -= 1
        if self._depth:
            return
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        name = f"{getattr(function, '__module__', '?')}.{getattr(function, '__qualname__', '?')}"
        self.records.append({
            "test": self.test, "function": name, "args": str(ev.data.get("args")),
            "seconds": time.perf_counter() - self._started,
        })  # fmt: skip


_RECORDER = _Recorder()
_RUN = "QUADSIM_COMPILE_REPORT_RUN"


def pytest_addoption(parser) -> None:
    parser.addoption(
        "--compile-report", metavar="DIR", default=None,
        help="record numba's compiles per test into DIR and print a summary",
    )  # fmt: skip


def pytest_configure(config) -> None:
    if config.getoption("compile_report"):
        # Set before pytest-xdist starts its processes, which inherit it: this run's files.
        os.environ.setdefault(_RUN, time.strftime("%Y%m%d-%H%M%S"))
        event.register("numba:compile", _RECORDER)


def pytest_runtest_setup(item) -> None:
    _RECORDER.test = item.nodeid


def pytest_sessionfinish(session) -> None:
    folder = session.config.getoption("compile_report")
    if not folder:
        return
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    if _RECORDER.records or worker != "main":
        (folder / f"{os.environ[_RUN]}-{worker}.json").write_text(json.dumps(_RECORDER.records))


def pytest_terminal_summary(terminalreporter, config) -> None:
    folder = config.getoption("compile_report")
    if not folder or os.environ.get("PYTEST_XDIST_WORKER"):
        return
    run = os.environ[_RUN]
    records = {path.stem.removeprefix(f"{run}-"): json.loads(path.read_text())
               for path in sorted(Path(folder).glob(f"{run}-*.json"))}  # fmt: skip
    for line in summary(records):
        terminalreporter.write_line(line)


def summary(records: dict[str, list[dict]], top: int = 12) -> list[str]:
    """The report's lines from each process's records (``{worker: records}``)."""
    everything = [r for rows in records.values() for r in rows]
    total = sum(r["seconds"] for r in everything)
    lines = [f"compile report: {len(everything)} outermost compiles, {total:.1f} s of compiling "
             f"in {len(records)} process(es)"]  # fmt: skip
    by_function = collections.defaultdict(list)
    by_file = collections.Counter()
    for r in everything:
        by_function[r["function"]].append(r["seconds"])
        by_file[r["test"].split("::")[0]] += r["seconds"]
    lines.append("  by function (seconds, variants):")
    for name, seconds in sorted(by_function.items(), key=lambda kv: -sum(kv[1]))[:top]:
        lines.append(f"    {sum(seconds):7.1f}  {len(seconds):2d}  {name}")
    lines.append("  by test file (seconds):")
    for name, seconds in by_file.most_common(top):
        lines.append(f"    {seconds:7.1f}  {name}")
    where = collections.defaultdict(list)
    for worker, rows in records.items():
        for r in rows:
            where[r["function"], r["args"]].append((worker, r["seconds"]))
    twice = {key: hits for key, hits in where.items() if len({w for w, _ in hits}) > 1}
    wasted = sum(sum(s for _, s in hits) - max(s for _, s in hits) for hits in twice.values())
    lines.append(f"  compiled by more than one process: {len(twice)} variant(s), "
                 f"{wasted:.1f} s beyond the first")  # fmt: skip
    for (name, _), hits in sorted(twice.items(), key=lambda kv: -max(s for _, s in kv[1])):
        lines.append(f"    {name}: " + ", ".join(f"{w} {s:.1f} s" for w, s in hits))
    return lines
