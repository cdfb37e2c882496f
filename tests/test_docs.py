"""The examples users read run as written: docstring examples and the README's code; they
import only the public API, and every public name is what its defining module defines."""

from __future__ import annotations

import doctest
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import quadsim.analysis.metrics
import quadsim.sim.simulation

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: What the README and docs may import: the package and its documented entry points (docs/api.md).
ENTRY_POINTS = ("quadsim", "quadsim.control", "quadsim.envs")
#: The optional extras' modules: no public name may need one to be imported.
EXTRA_MODULES = ("gymnasium", "dask", "distributed", "pyarrow", "plotly", "imageio_ffmpeg", "pdoc")
IMPORT = re.compile(r"(?<![\w.])(?:from\s+(quadsim[\w.]*)\s+import\b|import\s+(quadsim[\w.]*))")


@pytest.mark.parametrize("module", [quadsim.sim.simulation, quadsim.analysis.metrics])
def test_docstring_examples(module):
    outcome = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert outcome.attempted > 0
    assert outcome.failed == 0


def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.DOTALL)
    assert blocks, "the README shows no Python example"
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        exec(compile(block, str(README), "exec"), {})
    assert (tmp_path / "flight.csv").exists()
    assert "success" in capsys.readouterr().out


def test_readme_names_the_two_commands():
    text = README.read_text()
    assert "make reproduce" in text and "make test" in text


def test_readme_lists_every_command_with_an_example_that_parses():
    import shlex

    from quadsim.cli import build_parser

    text = README.read_text()
    section = text[text.index("## Command line") :]
    block = re.search(r"```\n(.*?)```", section, flags=re.DOTALL).group(1)
    examples = [shlex.split(line.split("#")[0]) for line in block.splitlines() if line.strip()]
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    assert sorted(example[1] for example in examples) == sorted(commands)
    for example in examples:
        assert example[0] == "quadsim"
        parser.parse_args(example[1:])  # raises on an option the command does not take


@pytest.mark.parametrize(
    "path", [README, *sorted((ROOT / "docs").glob("*.md"))], ids=lambda path: path.name
)
def test_docs_import_only_the_public_api(path):
    found = [m.group(1) or m.group(2) for m in IMPORT.finditer(path.read_text(encoding="utf-8"))]
    deep = sorted({module for module in found if module not in ENTRY_POINTS})
    assert not deep, f"{path.name} imports {deep}: use a name of quadsim.__all__ (docs/api.md)"


# Run in a fresh interpreter with the extras made unimportable: what `import quadsim`
# imports, and each public name looked up, as a user without the extras would.
_RESOLVE = """
import importlib, inspect, json, sys
for name in sys.argv[1].split(","):
    sys.modules[name] = None  # import raises ImportError, as if not installed
import quadsim
eager = sorted(m for m in sys.modules if m.startswith("quadsim") and sys.modules[m] is not None)
rows = []
for name in quadsim.__all__:
    value = getattr(quadsim, name)
    module = quadsim._PUBLIC[name]
    defined = getattr(value, "__module__", module) if callable(value) else module
    rows.append((name, module, getattr(importlib.import_module(module), name) is value, defined))
from quadsim import *
hidden = sorted(set(quadsim.__all__) - set(dir(quadsim)))
print(json.dumps({"eager": eager, "names": rows, "dir": hidden}))
"""


def test_every_public_name_resolves_to_its_definition_without_the_extras():
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    result = subprocess.run(
        [sys.executable, "-c", _RESOLVE, ",".join(EXTRA_MODULES)],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.splitlines()[-1])
    # import quadsim alone imports only what picks the compiled-code cache: the rest on use.
    assert all(module.startswith("quadsim._jit") for module in report["eager"][1:]), report
    assert report["dir"] == []
    for name, module, same, defined in report["names"]:
        assert same, f"quadsim.{name} is not {module}.{name}"
        # A name moved to another module: point its line of quadsim._PUBLIC at the new one.
        assert defined == module, f"quadsim.{name} is defined in {defined}, not {module}"
    assert [name for name, *_ in report["names"]] == quadsim.__all__
    assert len(set(quadsim.__all__)) == len(quadsim.__all__)


def test_the_public_names_are_the_objects_themselves():
    assert quadsim.simulate is quadsim.sim.simulation.simulate
    assert quadsim.seed_metrics is quadsim.analysis.metrics.seed_metrics
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        quadsim.no_such_name  # noqa: B018


def test_the_api_doc_tables_every_public_name():
    """docs/api.md's table of the public API lists each name of quadsim.__all__, and no other."""
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    section = text[
        text.index("| for | names |") : text.index("\n\n", text.index("| for | names |"))
    ]
    rows = [line.split("|")[2] for line in section.splitlines()[2:]]
    tabled = [name.strip("()") for row in rows for name in re.findall(r"`([^`]+)`", row)]
    assert sorted(tabled) == sorted(quadsim.__all__)
