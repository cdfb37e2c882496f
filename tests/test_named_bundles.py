"""The compiled loops' bundles are declared once: no module lists a bundle's fields again.

:class:`quadsim.engine.kernels.FlightSetup` has 22 fields. A module that built one
by naming them all would have to follow every field added to it by hand; the
environments' loop derives its vehicles' setups from the model's instead
(:func:`quadsim.engine.kernels.replaced`).
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import NamedTuple

from numba import njit

from quadsim.engine.kernels import FlightSetup, replaced
from quadsim.engine.plant import PlantStep

SRC = Path(__file__).resolve().parents[1] / "src" / "quadsim"
DECLARED_IN = SRC / "engine" / "kernels.py"


def _name(call: ast.Call) -> str | None:
    """The name a call calls (``f`` of ``f(...)`` and of ``module.f(...)``)."""
    if isinstance(call.func, ast.Name):
        return call.func.id
    if isinstance(call.func, ast.Attribute):
        return call.func.attr
    return None


def relisted(tree: ast.AST, cls=FlightSetup) -> list[int]:
    """Lines of the calls in ``tree`` that build ``cls`` or name all its fields as keywords."""
    fields = set(cls._fields)
    lines = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        keywords = {keyword.arg for keyword in node.keywords if keyword.arg is not None}
        if _name(node) == cls.__name__ or fields <= keywords:
            lines.append(node.lineno)
    return lines


def test_no_module_but_its_own_lists_the_fields_of_flight_setup():
    found = {
        str(path.relative_to(SRC)): relisted(ast.parse(path.read_text(encoding="utf-8")))
        for path in sorted(SRC.rglob("*.py"))
        if path != DECLARED_IN
    }
    assert {path: lines for path, lines in found.items() if lines} == {}
    # The scan sees the declaring module's own construction (kernels.prepare).
    assert relisted(ast.parse(DECLARED_IN.read_text(encoding="utf-8")))


def test_the_scan_catches_a_call_that_lists_every_field():
    listed = ", ".join(f"{name}={name}" for name in FlightSetup._fields)
    assert relisted(ast.parse(f"make({listed})")) == [1]
    assert relisted(ast.parse("FlightSetup(*values)")) == [1]
    assert relisted(ast.parse("make(options=1, par=2)")) == []


class _Changes(NamedTuple):
    """Two of PlantStep's fields, to replace."""

    phys: tuple
    integrator: int


def test_replaced_changes_the_named_fields_only_compiled_and_not():
    step = PlantStep(par=(1.0,), phys=(2.0,), options=(3,), mixer=((4.0,),), integrator=5,
                     general=())  # fmt: skip
    changes = _Changes(phys=(7.0,), integrator=2)
    expected = step._replace(phys=(7.0,), integrator=2)
    assert replaced(step, changes) == expected
    compiled = njit(lambda bundle, new: replaced(bundle, new))(step, changes)
    assert isinstance(compiled, PlantStep) and compiled == expected
