"""`make api` (tools/api_docs.py) builds the API reference and finds nothing wrong.

The build fails on any pdoc warning, a public name without a docstring, a Sphinx role
left in a page or a broken internal link (docs/api.md); this runs it into a temporary
folder, as CI runs `make test`. It needs pdoc (the docs extra) and Gymnasium (the rl
extra, for the page of quadsim.envs): skipped without them, except in CI.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import quadsim

ROOT = Path(__file__).resolve().parents[1]


def _extras_or_skip():
    missing = [name for name in ("pdoc", "gymnasium") if importlib.util.find_spec(name) is None]
    if missing:
        reason = f"the API reference needs {' and '.join(missing)} (pip install -e '.[docs,rl]')"
        if os.environ.get("CI"):
            pytest.fail(f"{reason}; in CI it must build")
        pytest.skip(reason)


def _build(out: Path, src: Path = ROOT / "src") -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(src)}
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "api_docs.py"), "--out", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_the_reference_builds_with_every_public_name(tmp_path):
    _extras_or_skip()
    result = _build(tmp_path / "api")
    assert result.returncode == 0, result.stderr
    page = (tmp_path / "api" / "quadsim.html").read_text(encoding="utf-8")
    anchors = set(re.findall(r'id="([^"]+)"', page))
    assert set(quadsim.__all__) <= anchors, set(quadsim.__all__) - anchors
    envs = (tmp_path / "api" / "quadsim" / "envs.html").read_text(encoding="utf-8")
    assert 'id="QuadsimVectorEnv"' in envs
    assert (tmp_path / "api" / "index.html").exists()


def _tool():
    spec = importlib.util.spec_from_file_location("api_docs", ROOT / "tools" / "api_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_undocumented_name_is_found(tmp_path, monkeypatch):
    """The checks are only as good as the faults they catch: a class with only the
    docstring a dataclass generates, a bare function and a method without one are
    named; a documented class and a constant with its ``#:`` comment are not."""
    pytest.importorskip("pdoc")
    import pdoc.doc

    (tmp_path / "quadsim_fake.py").write_text(
        "import dataclasses\n"
        '__all__ = ["Good", "Bare", "bare", "LIMIT"]\n'
        "#: The largest value.\n"
        "LIMIT = 3\n"
        "class Good:\n"
        '    """Documented."""\n'
        "    def method(self):\n"
        "        return 1\n"
        "@dataclasses.dataclass\n"
        "class Bare:\n"
        "    x: int = 0\n"
        "def bare():\n"
        "    pass\n",
        encoding="utf-8",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    tool = _tool()
    # The constant's comment is looked for in quadsim's own modules, as a re-export's is.
    module = importlib.import_module("quadsim_fake")
    monkeypatch.setitem(sys.modules, "quadsim.fake", module)
    documented = {"quadsim_fake": pdoc.doc.Module(module)}
    assert tool.undocumented(documented) == [
        "quadsim_fake.Good.method", "quadsim_fake.Bare", "quadsim_fake.bare",
    ]  # fmt: skip
    assert documented["quadsim_fake"].members["LIMIT"].docstring == "The largest value."


def test_a_broken_internal_link_is_found(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.html").write_text(
        '<h1 id="top">A</h1><a href="#top">ok</a><a href="sub/b.html#x">ok</a>'
        '<a href="#gone">1</a><a href="sub/c.html">2</a><a href="sub/b.html#y">3</a>'
        '<a href="https://example.org/#z">external</a>',
        encoding="utf-8",
    )
    (tmp_path / "sub" / "b.html").write_text('<p id="x"></p><a href="../a.html">ok</a>', "utf-8")
    broken = _tool().broken_links(tmp_path)
    assert broken == [
        "a.html: #gone: no such anchor", "a.html: sub/c.html: no such page",
        "a.html: sub/b.html#y: no such anchor",
    ]  # fmt: skip


def test_sphinx_roles_become_references_and_literal_markers_colons():
    tool = _tool()
    text = "See :func:`quadsim.simulate`, :class:`~quadsim.sim.run_spec.RunSpec` and :data:`X`."
    expected = "See `quadsim.simulate`, `quadsim.sim.run_spec.RunSpec` and `X`."
    assert tool.without_roles(text) == expected
    assert tool.without_roles("For example::\n\n    x = 1\n") == "For example:\n\n    x = 1\n"
    assert tool.without_roles("Text.\n\n::\n\n    x = 1\n") == "Text.\n\n\n\n    x = 1\n"
