"""Example scenarios as documents, changed by dotted keys, for tests that fly variants of them."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from quadsim.io.scenario_file import run_spec_from_dict

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def scenario_data(name: str, duration: float | None = None) -> dict:
    """``scenarios/<name>.toml`` as a document, its duration set to ``duration`` (s) if given."""
    with open(SCENARIOS / f"{name}.toml", "rb") as handle:
        data = tomllib.load(handle)
    if duration is not None:
        data.setdefault("simulation", {})["duration"] = duration
    return data


def run_of(data: dict, **changes):
    """The run of ``data`` with dotted keys changed: run_of(d, **{"vehicle.mass": 0.7})."""
    data = copy.deepcopy(data)
    for key, value in changes.items():
        *tables, last = key.split(".")
        node = data
        for table in tables:
            node = node.setdefault(table, {})
        node[last] = value
    return run_spec_from_dict(data, source="test.toml", name="test")
