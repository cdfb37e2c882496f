"""The deliberate-fault list (faults/*.toml) cannot rot, and faults/run.py judges faults right.

The list is checked here on its own terms, without faults/run.py's validator: every entry
has its five keys, its ``find`` text occurs exactly once in its file (so an edit of the code
that a fault targets fails here, in ``make test``, not only in ``make faults``), the file
still compiles with the replacement (a fault is semantic, not a syntax error), its tests
name existing files and functions, and names are unique. The runner is then run on a
small repository made here: a fault its test catches, one it misses, one whose test fails
without it, one whose test does not exist and one whose text is not in the file.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FAULTS = ROOT / "faults"
RUNNER = FAULTS / "run.py"
KEYS = {"name", "file", "find", "replace", "tests"}
#: Issue 25: at least 25 faults over physics, control, environments, report, sweep, cache,
#: loaders and the CLI, all lists together.
FLOOR = 25


def entries() -> list[tuple[str, dict]]:
    found = []
    for path in sorted(FAULTS.glob("*.toml")):
        document = tomllib.loads(path.read_text(encoding="utf-8"))
        assert set(document) <= {"fault"}, f"{path.name}: only [[fault]] tables"
        found.extend((f"{path.name} #{i}", entry) for i, entry in enumerate(document["fault"], 1))
    return found


ENTRIES = entries()


def defined_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {
        node.name
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
    }


@pytest.mark.parametrize(("where", "entry"), ENTRIES, ids=[where for where, _ in ENTRIES])
def test_each_fault_is_well_formed_and_applies_once(where, entry):
    assert set(entry) == KEYS, where
    for key in ("name", "file", "find", "replace"):
        assert isinstance(entry[key], str) and entry[key], f"{where}: {key}"
    assert entry["find"] != entry["replace"], where
    file = ROOT / entry["file"]
    assert file.resolve().is_relative_to(ROOT) and file.is_file(), where
    text = file.read_text(encoding="utf-8")
    assert text.count(entry["find"]) == 1, f"{where}: find must occur exactly once"
    if file.suffix == ".py":
        compile(text.replace(entry["find"], entry["replace"]), str(file), "exec")
    tests = entry["tests"]
    assert isinstance(tests, list) and tests, where
    for test in tests:
        path, _, rest = test.partition("::")
        assert path.startswith("tests/") and (ROOT / path).is_file(), f"{where}: {test}"
        names = defined_names(ROOT / path)
        for part in filter(None, rest.split("::")):
            assert re.sub(r"\[.*\]$", "", part) in names, f"{where}: {test}"


def test_names_are_unique():
    names = [entry["name"] for _, entry in ENTRIES]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)


def test_the_core_list_has_its_faults():
    core = [where for where, _ in ENTRIES if where.startswith("core.toml ")]
    assert len(core) >= 12


def test_at_least_25_faults_in_all():
    # Each area keeps its own list; until the other areas' lists are in, the floor waits.
    if [path.name for path in FAULTS.glob("*.toml")] == ["core.toml"]:
        pytest.skip("only faults/core.toml so far: the floor counts every area's list")
    assert len(ENTRIES) >= FLOOR


# --- faults/run.py on a repository made here -----------------------------------------
MODULE = '''def area(width, height):
    """Area of a rectangle."""
    return width * height


def perimeter(width, height):
    return 2 * (width + height)
'''
TEST = """from shapes import area, perimeter


def test_area():
    assert area(2, 3) == 6


def test_perimeter_is_positive():
    assert perimeter(2, 3) > 0


def test_square_perimeter():
    assert perimeter(1, 1) == 5  # wrong: fails with or without a fault
"""
LIST = """[[fault]]
name = "area: a sum"
file = "src/shapes.py"
find = "return width * height"
replace = "return width + height"
tests = ["tests/test_shapes.py::test_area"]

[[fault]]
name = "perimeter: not doubled"
file = "src/shapes.py"
find = "return 2 * (width + height)"
replace = "return width + height"
tests = ["tests/test_shapes.py::test_perimeter_is_positive"]

[[fault]]
name = "a test that is not there"
file = "src/shapes.py"
find = "return width * height"
replace = "return width - height"
tests = ["tests/test_shapes.py::test_volume"]

[[fault]]
name = "a test that fails anyway"
file = "src/shapes.py"
find = "return 2 * (width + height)"
replace = "return 2 * (width - height)"
tests = ["tests/test_shapes.py::test_square_perimeter"]

[[fault]]
name = "text not in the file"
file = "src/shapes.py"
find = "return height * width"
replace = "return 0"
tests = ["tests/test_shapes.py"]
"""


@pytest.fixture
def small_repository(tmp_path) -> Path:
    root = tmp_path / "repo"
    for path, text in (("src/shapes.py", MODULE), ("tests/test_shapes.py", TEST),
                       ("faults/shapes.toml", LIST)):  # fmt: skip
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text(text, encoding="utf-8")
    return root


def run_faults(root: Path, *args: str) -> subprocess.CompletedProcess:
    # Without the suite's own pytest options (PYTEST_ADDOPTS=--compile-report=...): the small
    # repository's pytest does not know them.
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    return subprocess.run(
        [sys.executable, str(RUNNER), "--root", str(root), *args],
        capture_output=True, text=True, timeout=120, check=False, env=env,
    )  # fmt: skip


def result_of(output: str, name: str) -> str:
    row = next(line for line in output.splitlines() if line.startswith(name + "  "))
    return row.split()[-2]


def test_the_runner_tells_caught_from_survived_and_invalid(small_repository):
    completed = run_faults(small_repository)
    assert completed.returncode == 1, completed.stderr
    out = completed.stdout
    assert result_of(out, "area: a sum") == "caught"
    assert result_of(out, "perimeter: not doubled") == "survived"
    assert result_of(out, "a test that is not there") == "invalid"
    assert result_of(out, "text not in the file") == "invalid"
    # Its test fails on the unchanged copy too: not a catch.
    assert result_of(out, "a test that fails anyway") == "error"
    assert "its tests fail without the fault: tests/test_shapes.py::test_square_perimeter" in out
    assert "no test 'test_volume'" in out and "find occurs 0 times" in out
    assert out.rstrip().endswith("5 faults: 1 caught, 1 survived, 3 errors")
    # The repository itself is never changed; only its copies are.
    assert (small_repository / "src" / "shapes.py").read_text() == MODULE


def test_only_and_list(small_repository):
    caught = run_faults(small_repository, "--only", "area")
    assert caught.returncode == 0, caught.stdout + caught.stderr
    assert caught.stdout.rstrip().endswith("1 faults: 1 caught, 0 survived, 0 errors")
    listed = run_faults(small_repository, "--list")
    assert listed.returncode == 1
    assert listed.stdout.rstrip().endswith("5 faults: 3 well-formed, 2 invalid")
    assert "caught" not in listed.stdout  # --list runs nothing
