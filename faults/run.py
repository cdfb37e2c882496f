"""The fault check: deliberate faults applied one at a time, each to a copy of the repository.

Every ``faults/*.toml`` lists faults as ``[[fault]]`` tables (docs/testing.md)::

    [[fault]]
    name = "physics: gravity's sign flipped"   # short, unique over every file
    file = "src/quadsim/physics/dynamics.py"   # relative to the repository's root
    find = "exact source text"                 # occurs exactly once in that file
    replace = "the faulty text"
    tests = ["tests/test_dynamics.py::test_free_fall"]  # must fail with the fault in

First every test the faults name runs once on an unchanged copy (a test failing there
would make its faults look caught: they are errors). Then, for each fault, this script
copies the repository (its working tree, without ``.git``, virtual environments, caches
and outputs) into a temporary folder, replaces the text, and runs
``python -m pytest -q -x -p no:cacheprovider <tests>`` there, with PYTHONPATH at the copy's
``src`` and ``QUADSIM_CACHE_DIR`` at an empty folder, so no compiled code of
the unchanged sources is reused. pytest's exit status says what happened: 1 (a test
failed) is *caught*, 0 is *survived*, anything else (a collection error, an interrupted
or timed-out run) is an *error* of the list, as is an entry that does not validate.

Usage (from the repository's root, with the venv's python, which runs the tests)::

    python faults/run.py              # every fault; exit 1 if any survived or errored
    python faults/run.py --list       # validate and list, run nothing
    python faults/run.py --only envs -j 2 --timeout 900

Only the standard library and pytest (the test extra) are needed.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

#: The repository this script belongs to (faults/..).
ROOT = Path(__file__).resolve().parent.parent
#: Keys of a ``[[fault]]`` table, all required.
KEYS = ("name", "file", "find", "replace", "tests")
#: What the copy leaves out: version control, environments, caches, outputs.
IGNORED = (
    ".git", ".venv", "venv", "out", "build", "dist", "__pycache__", ".pytest_cache",
    ".ruff_cache", "*.egg-info", "*.nbi", "*.nbc", "*.pyc",
)  # fmt: skip
#: Seconds a fault's tests may run (compiles included) before the run counts as an error.
DEFAULT_TIMEOUT = 1200.0
#: Lines of a run's output shown under the table for a fault that survived or errored.
TAIL_LINES = 15


@dataclass
class Fault:
    """One ``[[fault]]`` entry, where it was listed, and what is wrong with it."""

    name: str
    file: str
    find: str
    replace: str
    tests: list
    source: str  #: the list file and entry number, e.g. ``faults/core.toml #3``
    problems: list = field(default_factory=list)


@dataclass
class Outcome:
    """What running one fault gave."""

    fault: Fault
    result: str  #: "caught", "survived", "error" or "invalid"
    seconds: float = 0.0
    detail: str = ""


def _test_exists(root: Path, test: str) -> str | None:
    """None if ``test`` (a file, or a pytest node id ``file::name[param]``) names an
    existing test file and, for a node id, a function or class defined in it."""
    path, _, rest = test.partition("::")
    file = root / path
    if not path.endswith(".py") or not file.is_file():
        return f"test file {path!r} not found"
    if not rest:
        return None
    defined = set()
    try:
        tree = ast.parse(file.read_text(encoding="utf-8"))
    except SyntaxError as error:
        return f"{path}: {error}"
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            defined.add(node.name)
    for part in rest.split("::"):
        name = re.sub(r"\[.*\]$", "", part)
        if name not in defined:
            return f"{test!r}: no test {name!r} in {path}"
    return None


def problems_of(entry, root: Path) -> list[str]:
    """Everything wrong with one ``[[fault]]`` table (an empty list: it is well-formed)."""
    if not isinstance(entry, dict):
        return ["not a table"]
    found = []
    missing = [key for key in KEYS if key not in entry]
    unknown = sorted(set(entry) - set(KEYS))
    if missing:
        found.append(f"missing {', '.join(missing)}")
    if unknown:
        found.append(f"unknown key {', '.join(unknown)}")
    for key in ("name", "file", "find", "replace"):
        if key in entry and (not isinstance(entry[key], str) or not entry[key]):
            found.append(f"{key} must be a non-empty string")
    tests = entry.get("tests")
    if "tests" in entry and (
        not isinstance(tests, list) or not tests or not all(isinstance(t, str) for t in tests)
    ):
        found.append("tests must be a non-empty list of strings")
    elif isinstance(tests, list):
        found.extend(p for p in (_test_exists(root, t) for t in tests) if p)
    if found:
        return found
    if entry["find"] == entry["replace"]:
        return ["replace is the same as find"]
    file = (root / entry["file"]).resolve()
    if not file.is_relative_to(root.resolve()) or not file.is_file():
        return [f"file {entry['file']!r} not found in the repository"]
    text = file.read_text(encoding="utf-8")
    count = text.count(entry["find"])
    if count != 1:
        return [f"find occurs {count} times in {entry['file']}, not once"]
    if file.suffix == ".py":
        # A fault must be semantic: a syntax error would be "caught" by any test.
        try:
            compile(text.replace(entry["find"], entry["replace"]), str(file), "exec")
        except SyntaxError as error:
            return [f"the replaced file does not compile: {error.msg} (line {error.lineno})"]
    return []


def load_faults(folder: Path, root: Path) -> list[Fault]:
    """Every fault of ``folder/*.toml``, in file then entry order, each with its problems
    (names repeated across files are a problem of the later entries)."""
    faults: list[Fault] = []
    seen: dict[str, str] = {}
    for path in sorted(folder.glob("*.toml")):
        shown = path.relative_to(root) if path.is_relative_to(root) else path
        try:
            document = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
            faults.append(Fault(f"<{shown}>", str(shown), "", "", [], str(shown), [str(error)]))
            continue
        entries = document.get("fault", [])
        others = sorted(set(document) - {"fault"})
        if others or not isinstance(entries, list):
            problem = f"only [[fault]] tables belong here, found {', '.join(others) or 'fault'}"
            faults.append(Fault(f"<{shown}>", str(shown), "", "", [], str(shown), [problem]))
            continue
        for number, entry in enumerate(entries, start=1):
            source = f"{shown} #{number}"
            problems = problems_of(entry, root)
            get = entry.get if isinstance(entry, dict) else (lambda key, default: default)
            name = get("name", None)
            name = name if isinstance(name, str) and name else f"<{source}>"
            if name in seen:
                problems.append(f"name also used by {seen[name]}")
            seen.setdefault(name, source)
            tests = get("tests", [])
            faults.append(
                Fault(
                    name=name, file=str(get("file", "?")), find=str(get("find", "")),
                    replace=str(get("replace", "")),
                    tests=list(tests) if isinstance(tests, list) else [], source=source,
                    problems=problems,
                )
            )  # fmt: skip
    return faults


class Runner:
    """Runs faults in temporary copies under one parent folder, removed by :meth:`close`
    (also on Ctrl-C or SIGTERM), and stops the test processes still running then."""

    def __init__(self, root: Path, timeout: float):
        self.root = root
        self.timeout = timeout
        self.parent = Path(tempfile.mkdtemp(prefix="quadsim-faults-"))
        self._children: set[subprocess.Popen] = set()
        self._lock = threading.Lock()
        self._closing = False

    def _copy(self, folder: Path) -> Path:
        copy = folder / "repo"
        shutil.copytree(self.root, copy, symlinks=True, ignore=shutil.ignore_patterns(*IGNORED))
        return copy

    def _tests_in_copy(self, tests: list, fault: Fault | None, prefix: str, stop_early=True):
        """Run ``tests`` in a fresh copy, with ``fault`` applied (None: unchanged) and an
        empty compile cache; (pytest's exit status or None on timeout, its output)."""
        folder = Path(tempfile.mkdtemp(prefix=prefix, dir=self.parent))
        try:
            copy = self._copy(folder)
            if fault is not None:
                target = copy / fault.file
                text = target.read_text(encoding="utf-8")
                target.write_text(text.replace(fault.find, fault.replace, 1), encoding="utf-8")
            cache = folder / "cache"
            cache.mkdir()
            env = {
                **os.environ,
                "PYTHONPATH": str(copy / "src"),
                "QUADSIM_CACHE_DIR": str(cache),
                "PYTHONDONTWRITEBYTECODE": "1",
            }
            env.pop("NUMBA_CACHE_DIR", None)
            command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
            if stop_early:
                command.append("-x")
            return self._pytest(command + list(tests), copy, env)
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def baseline(self, tests: list) -> tuple[int | None, str]:
        """Run every test the faults name once, on the unchanged copy: a test that fails
        without a fault (it needs ``.git``, a file the copy lacks, ...) would make every
        fault it names look caught."""
        return self._tests_in_copy(tests, None, "baseline-", stop_early=False)

    def run(self, fault: Fault) -> Outcome:
        """Apply ``fault`` to a fresh copy, run its tests there, and say what they did."""
        if fault.problems:
            return Outcome(fault, "invalid", detail="; ".join(fault.problems))
        start = time.monotonic()
        code, output = self._tests_in_copy(fault.tests, fault, "fault-")
        seconds = time.monotonic() - start
        if code == 1:
            return Outcome(fault, "caught", seconds)
        if code == 0:
            return Outcome(fault, "survived", seconds, _tail(output))
        reason = "timed out" if code is None else f"pytest exit status {code}"
        return Outcome(fault, "error", seconds, f"{reason}\n{_tail(output)}")

    def _pytest(self, command: list, cwd: Path, env: dict) -> tuple[int | None, str]:
        """Run pytest in its own process group; (exit status or None on timeout, output)."""
        with self._lock:
            if self._closing:
                raise KeyboardInterrupt
            child = subprocess.Popen(
                command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                text=True, errors="replace", start_new_session=True,
            )  # fmt: skip
            self._children.add(child)
        try:
            output, _ = child.communicate(timeout=self.timeout)
            return child.returncode, output
        except subprocess.TimeoutExpired:
            _stop(child)
            output, _ = child.communicate()
            return None, output
        finally:
            with self._lock:
                self._children.discard(child)

    def close(self) -> None:
        """Stop the test processes still running and remove every temporary copy."""
        with self._lock:
            self._closing = True
            children = list(self._children)
        for child in children:
            _stop(child)
        shutil.rmtree(self.parent, ignore_errors=True)


def _stop(child: subprocess.Popen) -> None:
    """End ``child``'s process group (pytest and the quadsim commands its tests started)."""
    try:
        os.killpg(child.pid, signal.SIGTERM)
        child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _tail(output: str) -> str:
    lines = [line for line in output.splitlines() if line.strip()]
    return "\n".join(lines[-TAIL_LINES:])


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    )


def summary(outcomes: list[Outcome]) -> str:
    """``N faults: C caught, S survived, E errors`` (an invalid entry is an error)."""
    count = {result: 0 for result in ("caught", "survived", "error")}
    for outcome in outcomes:
        count["error" if outcome.result == "invalid" else outcome.result] += 1
    return (
        f"{len(outcomes)} faults: {count['caught']} caught, {count['survived']} survived, "
        f"{count['error']} errors"
    )


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, handled like Ctrl-C; the exit status is 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate(signum, frame):
    raise Terminated(signum)


def _check_baseline(runner: Runner, faults: list[Fault], outcomes: list[Outcome]) -> None:
    """Run every test the valid faults name once without a fault; each fault one of whose
    tests fails then is an error (added to ``outcomes``), not a catch."""
    tests = list(dict.fromkeys(t for f in faults if not f.problems for t in f.tests))
    if not tests:
        return
    start = time.monotonic()
    code, output = runner.baseline(["-rfE", *tests])
    seconds = time.monotonic() - start
    print(f"[baseline] pytest exit status {code} in {seconds:.1f} s", file=sys.stderr, flush=True)
    if code == 0:
        return
    # -rfE: one "FAILED <node id> - ..." or "ERROR <node id or file> ..." line per failure.
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", output, flags=re.MULTILINE)
    for fault in faults:
        if fault.problems:
            continue
        broken = [
            n for n in failed for t in fault.tests if n == t or n.startswith((t + "::", t + "["))
        ]
        broken += [t for n in failed for t in fault.tests if t.startswith(n + "::")]
        if broken or not failed:
            reason = ", ".join(sorted(set(broken))) or f"pytest exit status {code}"
            outcomes.append(
                Outcome(fault, "error", 0.0, f"its tests fail without the fault: {reason}\n"
                        f"{_tail(output) if not failed else ''}".rstrip())
            )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status (0: every fault caught)."""
    parser = argparse.ArgumentParser(
        prog="faults/run.py", description="Apply each deliberate fault to a copy; run its tests."
    )
    parser.add_argument("--only", metavar="SUBSTRING", help="only faults whose name holds it")
    parser.add_argument("--list", action="store_true", help="validate and list; run nothing")
    parser.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                        help="faults run in parallel (default 1)")  # fmt: skip
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="SECONDS",
                        help=f"per fault (default {DEFAULT_TIMEOUT:g})")  # fmt: skip
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip running the named tests once without any fault")  # fmt: skip
    parser.add_argument("--root", type=Path, default=ROOT, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.jobs < 1 or args.jobs > (os.cpu_count() or 1) * 4:
        parser.error(f"-j: between 1 and {(os.cpu_count() or 1) * 4}, got {args.jobs}")
    if not args.timeout > 0:
        parser.error(f"--timeout: must be > 0, got {args.timeout}")
    root = args.root.resolve()
    faults = load_faults(root / "faults", root)
    if args.only is not None:
        faults = [f for f in faults if args.only in f.name]
    if not faults:
        print("faults/run.py: no faults to run", file=sys.stderr)
        return 1

    if args.list:
        rows = [("name", "file", "tests", "problems")]
        rows += [(f.name, f.file, " ".join(f.tests), "; ".join(f.problems) or "-") for f in faults]
        print(_table(rows))
        bad = sum(1 for f in faults if f.problems)
        print(f"{len(faults)} faults: {len(faults) - bad} well-formed, {bad} invalid")
        return 1 if bad else 0

    for signum in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, _terminate)
    runner = Runner(root, args.timeout)
    outcomes: list[Outcome] = []
    try:
        if not args.no_baseline:
            _check_baseline(runner, faults, outcomes)
        pending = [f for f in faults if all(o.fault is not f for o in outcomes)]
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(runner.run, fault) for fault in pending]
            try:
                for future in concurrent.futures.as_completed(futures):
                    outcome = future.result()
                    outcomes.append(outcome)
                    print(
                        f"[{len(outcomes)}/{len(faults)}] {outcome.result:8} "
                        f"{outcome.seconds:6.1f} s  {outcome.fault.name}",
                        file=sys.stderr, flush=True,
                    )  # fmt: skip
            except BaseException:
                # Before the pool waits for its threads: stop their test processes.
                for future in futures:
                    future.cancel()
                runner.close()
                raise
    except KeyboardInterrupt as interrupt:
        runner.close()
        print("faults/run.py: interrupted; temporary copies removed", file=sys.stderr)
        return 128 + getattr(interrupt, "signum", signal.SIGINT)
    finally:
        runner.close()

    order = {id(f): i for i, f in enumerate(faults)}
    outcomes.sort(key=lambda o: order[id(o.fault)])
    rows = [("name", "file", "result", "seconds")]
    rows += [(o.fault.name, o.fault.file, o.result, f"{o.seconds:.1f}") for o in outcomes]
    print(_table(rows))
    for outcome in outcomes:
        if outcome.detail:
            print(f"\n--- {outcome.result}: {outcome.fault.name} ({outcome.fault.source})")
            print(outcome.detail)
    print(summary(outcomes))
    return 0 if all(o.result == "caught" for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
