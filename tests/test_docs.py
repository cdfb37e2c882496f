"""The examples users read run as written: docstring examples and the README's code."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

import pytest

import quadsim.analysis.metrics
import quadsim.sim.simulation

README = Path(__file__).resolve().parents[1] / "README.md"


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
