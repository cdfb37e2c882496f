"""The package's compiled-code cache: never stale, always somewhere, visible.

Each test runs quadsim from a temporary copy of the package in fresh
interpreters, so that its cache starts empty and an edit stays in the copy.
The compiled function used, ``kernels.quaternions_of_euler_angles``, inlines
``dynamics.quaternion_from_euler`` from another file: the case numba's own
cache misses (numba issue 1833). It compiles in about a second.
"""

from __future__ import annotations

import contextlib
import io
import json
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


CLI = "import sys; from quadsim.cli import main; sys.exit(main({argv!r}))"


def cli(site: Path, *argv: str, **env: str) -> subprocess.CompletedProcess:
    """``quadsim ARGV`` from the copy; the user cache is always a folder under tmp_path."""
    assert "XDG_CACHE_HOME" in env  # never the real user's cache
    return run_copy(site, CLI.format(argv=list(argv)), **env)


def tree(folder: Path) -> dict[str, str]:
    """Every file below ``folder`` (links as ``-> target``), by path relative to it."""
    found = {}
    for path in sorted(folder.rglob("*")):
        if path.is_symlink():
            found[path.relative_to(folder).as_posix()] = f"-> {os.readlink(path)}"
        elif path.is_file():
            found[path.relative_to(folder).as_posix()] = path.read_bytes().hex()
    return found


def compiled(folder: Path) -> list[str]:
    """numba's index and data files below ``folder``."""
    return sorted(p.name for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc"))


def warnings_of(completed: subprocess.CompletedProcess) -> list[str]:
    """stderr without the notice of a compile longer than a second."""
    return [
        line
        for line in completed.stderr.strip().splitlines()
        if not line.startswith("quadsim: compiling ")
    ]


def test_clear_keeps_folders_whose_marker_quadsim_did_not_write_for_them(package_copy, tmp_path):
    root = tmp_path / "cache"
    xdg = str(tmp_path / "xdg")
    first = run_copy(package_copy, QUATERNION_OF_ROLL, QUADSIM_CACHE_DIR=str(root))
    real = Path(printed(first)[1])
    assert compiled(real)
    record = json.loads((real / compile_cache.MARKER).read_text())
    # Folders that look like a cache to a careless test of the marker's name, each with
    # the user's data: a marker of any text; a real marker copied under another name
    # (its key is not the folder's); the same under a name of the key's form; a marker
    # naming its folder but without the fields quadsim writes; a link to a real marker.
    forged = {
        "notes": "anything at all",
        "backup": json.dumps(record),
        "0123456789abcdef": json.dumps(record),
        "fedcba9876543210": json.dumps({"key": "fedcba9876543210"}),
        "ffffffffffffffff": json.dumps({**record, "key": "ffffffffffffffff", "extra": "1"}),
    }
    for name, text in forged.items():
        (root / name).mkdir()
        (root / name / compile_cache.MARKER).write_text(text)
        (root / name / "data.txt").write_text(f"the user's data in {name}")
        (root / name / "kernels.fly-12.py311.nbi").write_text("numba's name, not its folder")
    (root / "linked").mkdir()
    (root / "linked" / compile_cache.MARKER).symlink_to(real / compile_cache.MARKER)
    (root / "linked" / "data.txt").write_text("the user's data in linked")
    before = tree(root)
    user_files = {path: text for path, text in before.items() if not path.startswith(real.name)}
    assert len(user_files) == 3 * len(forged) + 2

    cleared = cli(package_copy, "cache", "--clear", QUADSIM_CACHE_DIR=str(root), XDG_CACHE_HOME=xdg)
    after = tree(root)
    assert {path: after.get(path) for path in user_files} == user_files
    # The real folder lost its compiled code (it is made again, empty, for the process).
    assert not compiled(real)
    assert cleared.stdout.startswith("removed ")
    assert "kept" not in cleared.stdout  # nothing of the user's was inside a real folder


def test_clear_keeps_a_users_file_inside_a_cache_folder_and_says_so(package_copy, tmp_path):
    root = tmp_path / "cache"
    xdg = str(tmp_path / "xdg")
    real = Path(printed(run_copy(package_copy, QUATERNION_OF_ROLL, QUADSIM_CACHE_DIR=str(root)))[1])
    numba_files = compiled(real)
    assert any(name.endswith(".nbi") for name in numba_files)
    assert any(name.endswith(".nbc") for name in numba_files)
    written = set(tree(real)) - {compile_cache.MARKER}  # numba's files and the save locks
    assert {name for name in written if name.endswith(".nbi.lock")}
    engine = real / "engine"
    assert engine.is_dir()  # the per-subpackage folder of engine/kernels.py
    # numba's leftovers of an interrupted save and quadsim's lock: compiled-code files too.
    (engine / "kernels.fly-12.py311.nbi.tmp.0123456789abcdef").write_text("")
    (engine / "kernels.fly-12.py311.3.nbc.tmp.0123456789abcdef").write_text("")
    (engine / "kernels.fly-12.py311.nbi.lock").write_text("")
    # The user's: a note at the top, one in a subpackage folder, a file numba would not
    # name so, a link named like numba's index to a file outside, a folder of their own.
    outside = tmp_path / "precious.txt"
    outside.write_text("precious")
    (real / "notes.txt").write_text("mine")
    (engine / "todo.txt").write_text("also mine")
    (engine / "results.nbc").write_text("not numba's name")
    (engine / "kernels.fly-99.py311.nbi").symlink_to(outside)
    (real / "photos" / "2026").mkdir(parents=True)
    (real / "photos" / "2026" / "a.jpg").write_text("jpeg")
    mine = {
        "notes.txt",
        "engine/todo.txt",
        "engine/results.nbc",
        "engine/kernels.fly-99.py311.nbi",
        "photos/2026/a.jpg",
    }

    cleared = cli(package_copy, "cache", "--clear", QUADSIM_CACHE_DIR=str(root), XDG_CACHE_HOME=xdg)
    left = tree(real)
    assert set(left) == mine | {compile_cache.MARKER}
    assert outside.read_text() == "precious"
    assert (real / "notes.txt").read_text() == "mine"
    # One line says the folder was kept, and why.
    kept = [line for line in cleared.stdout.splitlines() if line.startswith("kept ")]
    # The folder's own entries by name, a subfolder's inner ones first (sorted), three shown.
    assert kept == [
        f"kept {real}: it holds what quadsim did not write (engine/kernels.fly-99.py311.nbi, "
        "engine/results.nbc, engine/todo.txt and 2 more)"
    ]
    removed = int(cleared.stdout.split()[1])
    assert removed == len(written) + 3  # what quadsim and numba wrote, and the three leftovers


def _marker_test_folders(site: Path, root: Path, count: int) -> list[Path]:
    """``count`` key folders under ``root`` that look as quadsim writes them, oldest first."""
    record = json.loads(
        printed(
            run_copy(
                site,
                "import quadsim, json; print(json.dumps({"
                "'key': quadsim._jit.cache.LOCATION.key, "
                "**quadsim._jit.cache._platform_record()}))",
            )
        )[0]
    )
    folders = []
    for number in range(count):
        key = f"{number:016x}"
        folder = root / key
        (folder / "engine").mkdir(parents=True)
        (folder / compile_cache.MARKER).write_text(json.dumps({**record, "key": key}))
        (folder / "engine" / "kernels.fly-12.py311.nbi").write_text("index")
        os.utime(folder / compile_cache.MARKER, (1e9 + number, 1e9 + number))
        folders.append(folder)
    return folders


def test_pruning_removes_only_the_oldest_folders_quadsim_wrote(package_copy, tmp_path):
    root = package_copy / "quadsim" / "__pycache__" / "numba"
    folders = _marker_test_folders(package_copy, root, compile_cache.KEEP_VERSIONS + 3)
    # The oldest one holds a user's file; a forged folder is older than all of them.
    (folders[0] / "mine.txt").write_text("mine")
    forged = root / "0000000000000fff"
    forged.mkdir()
    (forged / compile_cache.MARKER).write_text("{}")
    os.utime(forged / compile_cache.MARKER, (1.0, 1.0))
    run_copy(package_copy, "import quadsim", XDG_CACHE_HOME=str(tmp_path / "xdg"))
    # The current folder and the KEEP_VERSIONS - 1 newest beside it are kept.
    survivors = {p.name for p in root.iterdir()}
    newest = {f.name for f in folders[-(compile_cache.KEEP_VERSIONS - 1) :]}
    assert newest <= survivors
    removed = folders[1 : -(compile_cache.KEEP_VERSIONS - 1)]
    assert removed and not any(f.exists() for f in removed)
    assert tree(folders[0]) == {
        compile_cache.MARKER: (folders[0] / compile_cache.MARKER).read_bytes().hex(),
        "mine.txt": b"mine".hex(),
    }
    assert (forged / compile_cache.MARKER).read_text() == "{}"


@contextlib.contextmanager
def _read_only(folder: Path):
    """``folder`` made read-only for this user: chmod, or for root (whom modes do not stop)
    the immutable attribute; skips when neither can be had."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        try:
            yield
        finally:
            folder.chmod(0o755)
        return
    if shutil.which("chattr") is None:
        pytest.skip("root writes into a read-only folder, and chattr is missing")
    made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True, check=False)
    if made.returncode != 0:
        pytest.skip(f"root writes into a read-only folder, and chattr +i failed: {made.stderr!r}")
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", str(folder)], check=True)


def _assert_one_warning(completed, variable: str, path: Path, reason: str, site: Path):
    lines = warnings_of(completed)
    assert len(lines) == 1, completed.stderr
    package_root = site / "quadsim" / "__pycache__" / "numba"
    used = Path(printed(completed)[1])
    assert used.parent == package_root  # the next folder of the list
    assert lines[0] == (
        f"quadsim: warning: {variable}={path} {reason}; compiled code is kept in "
        f"{used} (package folder) instead"
    )
    assert "Traceback" not in completed.stderr


def test_a_cache_variable_naming_a_file_warns_in_one_line_and_falls_back(package_copy, tmp_path):
    xdg = str(tmp_path / "xdg")
    a_file = tmp_path / "a-file"
    a_file.write_text("the user's")
    completed = run_copy(
        package_copy, QUATERNION_OF_ROLL, QUADSIM_CACHE_DIR=str(a_file), XDG_CACHE_HOME=xdg
    )
    assert float(printed(completed)[0]) == pytest.approx(math.cos(ROLL / 2), abs=1e-15)
    _assert_one_warning(completed, "QUADSIM_CACHE_DIR", a_file, "is not a folder", package_copy)
    assert a_file.read_text() == "the user's"

    below = a_file / "cache"
    completed = run_copy(
        package_copy, QUATERNION_OF_ROLL, NUMBA_CACHE_DIR=str(below), XDG_CACHE_HOME=xdg
    )
    _assert_one_warning(
        completed, "NUMBA_CACHE_DIR", below, "cannot be made (Not a directory)", package_copy
    )
    # The command line says so too, and shows the variable's folder as not used.
    shown = cli(package_copy, "cache", QUADSIM_CACHE_DIR=str(a_file), XDG_CACHE_HOME=xdg)
    assert len(warnings_of(shown)) == 1
    assert f"  * $QUADSIM_CACHE_DIR {a_file}  (not used: is not a folder)\n" in shown.stdout


def test_a_cache_variable_naming_a_read_only_folder_warns_in_one_line(package_copy, tmp_path):
    folder = tmp_path / "read-only"
    folder.mkdir()
    with _read_only(folder):
        completed = run_copy(
            package_copy,
            QUATERNION_OF_ROLL,
            QUADSIM_CACHE_DIR=str(folder),
            XDG_CACHE_HOME=str(tmp_path / "xdg"),
        )
    reason = "Permission denied" if os.geteuid() != 0 else "Operation not permitted"
    _assert_one_warning(
        completed, "QUADSIM_CACHE_DIR", folder, f"is not writable ({reason})", package_copy
    )
    assert list(folder.iterdir()) == []


def test_clear_with_the_variable_set_clears_only_its_folder_and_all_clears_every_one(
    package_copy, tmp_path
):
    xdg = tmp_path / "xdg"
    root = tmp_path / "cache"
    package_root = package_copy / "quadsim" / "__pycache__" / "numba"
    in_package = Path(
        printed(run_copy(package_copy, QUATERNION_OF_ROLL, XDG_CACHE_HOME=str(xdg)))[1]
    )
    assert in_package.parent == package_root and compiled(in_package)
    in_root = Path(
        printed(run_copy(package_copy, QUATERNION_OF_ROLL, QUADSIM_CACHE_DIR=str(root)))[1]
    )
    assert in_root.parent == root and compiled(in_root)
    # An older version's folder in the user cache, and the in-tree files of older
    # versions: numba's name beside its module, and two that are not numba's.
    in_user = xdg / "quadsim" / in_package.name
    shutil.copytree(in_package, in_user)
    pycache = package_copy / "quadsim" / "engine" / "__pycache__"
    pycache.mkdir(exist_ok=True)
    legacy = pycache / "kernels.fly-12.py311.nbi"
    legacy.write_text("old index")
    not_numbas = [pycache / "notes.nbi", pycache / "nomodule.fly-12.py311.nbi"]
    for path in not_numbas:
        path.write_text("the user's")
    env = {"QUADSIM_CACHE_DIR": str(root), "XDG_CACHE_HOME": str(xdg)}

    shown = cli(package_copy, "cache", **env)
    assert f"  * $QUADSIM_CACHE_DIR {root}" in shown.stdout
    assert f"    package folder     {package_root}" in shown.stdout
    assert f"    user cache         {xdg / 'quadsim'}" in shown.stdout

    cli(package_copy, "cache", "--clear", **env)
    assert not compiled(in_root)
    # The package folder's and the user cache's code, and the in-tree files, are untouched.
    assert compiled(in_package) and compiled(in_user)
    assert legacy.exists()

    cli(package_copy, "cache", "--clear", "--all", **env)
    assert not in_package.exists() and not in_user.exists()
    assert not legacy.exists()
    assert all(path.read_text() == "the user's" for path in not_numbas)
    assert not compiled(root)


def test_cache_all_without_clear_is_one_line_exit_2(package_copy, tmp_path):
    completed = subprocess.run(
        [sys.executable, "-c", CLI.format(argv=["cache", "--all"])],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(package_copy), "XDG_CACHE_HOME": str(tmp_path)},
        timeout=300,
        check=False,
    )
    assert completed.returncode == 2
    assert completed.stderr.strip().splitlines() == [
        "quadsim: error: --all goes with --clear (quadsim cache --clear --all)"
    ]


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
