"""Spec files and table comparisons shared by the sweep tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadsim.sweep.store import column_kinds, read_table

#: A short flight: altitude and roll stepped, 2 s (2000 steps).
BASE = """
[setpoints]
z = 1.0
phi = 0.5

[simulation]
duration = 2.0
"""
RANDOM_SPEC = """
[grid]
"controller.gains.kp_z" = [1.5, 2.5]

[random]
samples = 5
seed = 11
"vehicle.mass" = { uniform = [-0.2, 0.2], relative = true }
"vehicle.Ix" = { normal = [0.0, 0.02], relative = true }
"initial.position[2]" = { uniform = [0.0, 0.5] }
"sensors.seed" = { integers = [0, 1000] }
"""


def write_spec(folder: Path, body: str, *, base: str = BASE, name: str = "spec") -> Path:
    """A spec ``<name>.toml`` over ``base.toml`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.toml").write_text(base)
    path = folder / f"{name}.toml"
    path.write_text(f'scenario = "base.toml"\n{body}')
    return path


def assert_tables_equal(a: dict, b: dict) -> None:
    """Same columns in the same order, every value bit for bit (NaN equal to NaN)."""
    assert list(a) == list(b)
    for name in a:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert x.dtype.kind == y.dtype.kind, name
        equal_nan = x.dtype.kind == "f"
        assert np.array_equal(x, y, equal_nan=equal_nan), name


def final_table(result) -> dict:
    """The ``flights`` table a :class:`quadsim.sweep.runner.SweepResult` wrote, as numpy arrays."""
    return read_table(result.table, result.table.suffix[1:], column_kinds(result.spec))
