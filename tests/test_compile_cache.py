"""The package's compiled-code cache: never stale, always somewhere, visible.

Each test runs quadsim from a temporary copy of the package in fresh
interpreters, so that its cache starts empty and an edit stays in the copy.
The compiled function used, ``kernels.quaternions_of_euler_angles``, inlines
``dynamics.quaternion_from_euler`` from another file: the case numba's own
cache misses (numba issue 1833). It compiles in about a second.
"""

from __future__ import annotations

import io
import math
import os
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
from numba.core.errors import NumbaIRAssumptionWarning

from quadsim._jit import cache as compile_cache
from quadsim._jit.notice import CompileNotice

PACKAGE = Path(compile_cache.__file__).resolve().parent.parent
ROLL = 0.3  # rad

QUATERNION_OF_ROLL = f"""
import numpy as np
import quadsim
from quadsim.engine.kernels import quaternions_of_euler_angles
states = np.zeros((1, 12))
states[0, 6] = {ROLL!r}
print(repr(float(quaternions_of_euler_angles(states)[0, 0])))
print(quadsim._jit.cache.LOCATION.path)
"""


@pytest.fixture
def package_copy(tmp_path) -> Path:
    """A copy of the package's sources (no caches) under tmp_path/site/quadsim."""
    site = tmp_path / "site"
    shutil.copytree(PACKAGE, site / "quadsim", ignore=shutil.ignore_patterns("__pycache__"))
    return site


def run_copy(site: Path, code: str, **env: str) -> subprocess.CompletedProcess:
    environment = {
        key: value
        for key, value in os.environ.items()
        if key not in ("QUADSIM_CACHE_DIR", "NUMBA_CACHE_DIR")
    }
    environment.update(PYTHONPATH=str(site), **env)
    completed = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=environment,
        cwd=site,
        timeout=300,
        check=False,
    )
    assert completed.returncode == 0, completed.stderr
    return completed


def printed(completed: subprocess.CompletedProcess) -> list[str]:
    """The script's own lines of output (numba's cache debugging lines left out)."""
    return [line for line in completed.stdout.splitlines() if not line.startswith("[cache]")]


def test_an_edit_of_an_inlined_equation_changes_the_result(package_copy):
    first = run_copy(package_copy, QUATERNION_OF_ROLL)
    qw, cache = printed(first)
    # qw of a roll alone is cos(roll / 2).
    assert float(qw) == pytest.approx(math.cos(ROLL / 2), abs=1e-15)
    assert Path(cache).parent == package_copy / "quadsim" / "__pycache__" / "numba"

    # The same sources load the machine code, so the cache is in use.
    again = run_copy(package_copy, QUATERNION_OF_ROLL, NUMBA_DEBUG_CACHE="1")
    assert "data loaded" in again.stdout + again.stderr
    assert printed(again)[0] == qw

    # Change the sign of qw in dynamics.py only; kernels.py, which inlines it, is untouched.
    dynamics = package_copy / "quadsim" / "physics" / "dynamics.py"
    source = dynamics.read_text()
    formula = "        cr * cp * cy + sr * sp * sy,\n"
    assert source.count(formula) == 1
    dynamics.write_text(source.replace(formula, "        -(cr * cp * cy + sr * sp * sy),\n"))
    edited = run_copy(package_copy, QUATERNION_OF_ROLL)
    assert float(printed(edited)[0]) == pytest.approx(-math.cos(ROLL / 2), abs=1e-15)
    assert printed(edited)[1] != cache


def test_without_a_writable_folder_it_compiles_with_one_line_of_warning(package_copy, tmp_path):
    # A regular file where a folder would have to be: no user, root included, can create
    # a folder below it, so the package folder and the user cache are both unusable.
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    (package_copy / "quadsim" / "__pycache__").write_text("")
    completed = run_copy(
        package_copy,
        QUATERNION_OF_ROLL,
        HOME=str(blocker / "home"),
        XDG_CACHE_HOME=str(blocker / "cache"),
        PYTHONDONTWRITEBYTECODE="1",
    )
    assert float(printed(completed)[0]) == pytest.approx(math.cos(ROLL / 2), abs=1e-15)
    # Besides the warning, only the notice of a compile that took over a second.
    lines = [
        line
        for line in completed.stderr.strip().splitlines()
        if not line.startswith("quadsim: compiling engine.kernels.quaternions_of_euler_angles (no ")
    ]
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith("quadsim: warning: no writable cache folder")
    assert "QUADSIM_CACHE_DIR" in lines[0]
    assert "Traceback" not in completed.stderr
    # The temporary folder is removed when the process ends.
    assert not Path(printed(completed)[1]).exists()


def test_the_user_cache_is_used_when_the_package_folder_is_not_writable(package_copy, tmp_path):
    (package_copy / "quadsim" / "__pycache__").write_text("")
    completed = run_copy(
        package_copy,
        QUATERNION_OF_ROLL,
        XDG_CACHE_HOME=str(tmp_path / "xdg"),
        PYTHONDONTWRITEBYTECODE="1",
    )
    assert "warning" not in completed.stderr
    assert Path(printed(completed)[1]).parent == tmp_path / "xdg" / "quadsim"


def test_cache_command_shows_and_clears_only_what_quadsim_wrote(package_copy, tmp_path):
    root = tmp_path / "cache"
    users = root / "my-notes"
    users.mkdir(parents=True)
    (users / "notes.txt").write_text("mine")
    run_copy(package_copy, QUATERNION_OF_ROLL, QUADSIM_CACHE_DIR=str(root))
    show = run_copy(
        package_copy,
        "from quadsim.cli import main; main(['cache'])",
        QUADSIM_CACHE_DIR=str(root),
    )
    assert f"{root}" in show.stdout and "(this version)" in show.stdout
    key_folders = [p for p in root.iterdir() if (p / compile_cache.MARKER).exists()]
    assert len(key_folders) == 1
    assert any(p.suffix == ".nbc" for p in key_folders[0].rglob("*"))

    cleared = run_copy(
        package_copy,
        "from quadsim.cli import main; main(['cache', '--clear'])",
        QUADSIM_CACHE_DIR=str(root),
    )
    assert cleared.stdout.startswith("removed ")
    assert (users / "notes.txt").read_text() == "mine"
    # Only the (new, empty) folder of the process that cleared is left.
    remaining = [p for p in root.iterdir() if p != users]
    assert all(not any(q.suffix == ".nbc" for q in p.rglob("*")) for p in remaining)


class _Dispatcher:
    """What the listener reads of a numba dispatcher."""

    def __init__(self, function):
        self.py_func = function


class _Event:
    def __init__(self, function):
        self.data = {"dispatcher": _Dispatcher(function)}


def test_a_long_compile_prints_one_line_and_hides_numbas_warnings(recwarn):
    from quadsim.engine.kernels import fly

    stream = io.StringIO()
    notice = CompileNotice(stream=stream, delay=0.0)
    outer, inner = _Event(fly.py_func), _Event(math.cos)
    notice.on_start(outer)
    notice.on_start(inner)  # a nested compile says nothing of its own
    warnings.warn(NumbaIRAssumptionWarning("numba's internal check"), stacklevel=1)
    deadline = time.monotonic() + 10.0
    while not stream.getvalue() and time.monotonic() < deadline:
        time.sleep(0.01)
    notice.on_end(inner)
    notice.on_end(outer)
    text = stream.getvalue()
    assert text.startswith("quadsim: compiling engine.kernels.fly (first use")
    assert text.endswith(" s\n") and " done in " in text
    assert text.count("\n") == 1
    assert not [w for w in recwarn if issubclass(w.category, NumbaIRAssumptionWarning)]


def test_a_short_compile_or_one_of_other_code_prints_nothing():
    from quadsim.engine.kernels import fly

    stream = io.StringIO()
    notice = CompileNotice(stream=stream, delay=60.0)
    notice.on_start(_Event(fly.py_func))
    notice.on_end(_Event(fly.py_func))
    quick = CompileNotice(stream=stream, delay=0.0)
    quick.on_start(_Event(math.cos))  # not quadsim's
    quick.on_end(_Event(math.cos))
    assert stream.getvalue() == ""
