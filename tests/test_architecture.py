"""The import contracts of pyproject.toml hold, and fail on the imports they forbid.

`make lint` runs lint-imports on the tree; these tests check that the contracts
would catch a violation at all (mutation: a copy of the package with one
forbidden import added must break the named contract), and that
docs/architecture.md describes the layers the contracts enforce.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "quadsim"
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
CONTRACTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter not installed")


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root / "src")}
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"], cwd=root, env=env, capture_output=True, text=True
    )


def _copy(tmp_path: Path) -> Path:
    shutil.copytree(
        PACKAGE, tmp_path / "src" / "quadsim", ignore=shutil.ignore_patterns("__pycache__")
    )
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def test_the_tree_keeps_every_contract(tmp_path):
    result = _lint(_copy(tmp_path))
    assert result.returncode == 0, result.stdout
    assert f"Contracts: {len(CONTRACTS['contracts'])} kept, 0 broken." in result.stdout


MUTATIONS = [
    # (module to edit, line added, contract expected to break)
    ("physics/dynamics.py", "from quadsim.report import figures", "Layers"),
    ("engine/kernels.py", "from quadsim.sim import options", "Layers"),
    ("_jit/trig.py", "from quadsim._util import validation", "Layers"),
    # A function-level import is an import too.
    ("sim/batch.py", "def _late():\n    from quadsim.io import scenario_file", "Layers"),
    ("sim/result.py", "import matplotlib", "matplotlib only"),
    ("report/figures.py", "import pyarrow", "Dask and pyarrow"),
    ("report/run_outputs.py", "import plotly", "plotly (the view extra)"),
    ("cli/commands.py", "import plotly.graph_objects", "plotly (the view extra)"),
    ("sim/fleet.py", "import gymnasium", "Gymnasium (the rl extra)"),
    ("sim/options.py", "from quadsim.sim import batch", "No import cycles"),
]


@pytest.mark.parametrize(("module", "line", "contract"), MUTATIONS)
def test_a_forbidden_import_breaks_its_contract(tmp_path, module, line, contract):
    root = _copy(tmp_path)
    target = root / "src" / "quadsim" / module
    target.write_text(target.read_text() + f"\n\n{line}  # noqa\n")
    result = _lint(root)
    assert result.returncode != 0
    # "<name> BROKEN", or "<name> BROKEN (2 ignored imports)" for a contract with exceptions.
    broken = [row for row in result.stdout.splitlines() if re.search(r" BROKEN( \(.*\))?$", row)]
    assert len(broken) == 1 and broken[0].startswith(contract), result.stdout


def test_architecture_doc_draws_the_layers_in_the_contracts_order():
    layers = next(c for c in CONTRACTS["contracts"] if c["type"] == "layers")["layers"]
    doc = (ROOT / "docs" / "architecture.md").read_text()
    drawing = doc.split("```", 2)[1]
    positions = []
    for layer in layers:
        for name in layer.split("|"):
            label = name.strip() + (".py" if name.strip() == "warmup" else "/")
            assert label in drawing, f"docs/architecture.md does not draw {label}"
            positions.append(drawing.index(label))
    assert positions == sorted(positions)
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    named = {name.strip() for layer in layers for name in layer.split("|")}
    assert packages <= named, f"packages outside the layers contract: {packages - named}"


def test_no_tracked_file_holds_a_merge_conflict_marker():
    """A merge left README.md with its conflict markers once; nothing else checked it."""
    listed = subprocess.run(
        ["git", "ls-files", "*.md", "*.py", "*.toml", "*.txt", "*.cfg", "Makefile"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout.split()  # fmt: skip
    markers = ("<" * 7 + " ", "=" * 7 + "\n", ">" * 7 + " ")
    found = [
        f"{name}:{number}"
        for name in listed
        for number, line in enumerate((ROOT / name).read_text(encoding="utf-8").splitlines(True), 1)
        if line.startswith(markers)
    ]
    assert not found, f"merge conflict markers at {found}"
