"""The sweep's parameter paths: the scenario schema's keys as dotted paths.

Derived from the root table (:func:`quadsim.io.schema.scenario`), so that a key the
schema gains is a path at once; the sweep reader (:mod:`quadsim.sweep.reader`) takes
its tree and paths from here.
"""

from __future__ import annotations

from collections.abc import Iterator

from quadsim._util.declare import Table, TableArray
from quadsim.io.schema import scenario


class TablesNode(dict):
    """In :func:`sweep_tree`: an array of tables (``[[wind.gust]]``), then these keys."""


def sweep_tree(node: Table | None = None) -> dict:
    """The sweepable tables and keys as nested dicts: None a key, a dict a table,
    a :class:`TablesNode` an array of tables (``name``, ``description`` and
    ``[output]`` change no flight and are left out)."""
    tree = {}
    for entry in (scenario() if node is None else node).entries:
        if not entry.sweep:
            continue
        if isinstance(entry, TableArray):
            tree[entry.name] = TablesNode(sweep_tree(entry.table))
        elif isinstance(entry, Table):
            tree[entry.name] = sweep_tree(entry)
        else:
            tree[entry.name] = None
    return tree


def sweep_paths() -> list[str]:
    """Every parameter path a sweep may vary (arrays of tables shown with ``[0]``)."""
    return list(_paths(scenario(), "", sweep_only=True))


def _paths(node: Table, prefix: str, *, sweep_only: bool) -> Iterator[str]:
    for entry in node.entries:
        if sweep_only and not entry.sweep:
            continue
        path = f"{prefix}{entry.name}"
        if isinstance(entry, TableArray):
            yield from _paths(entry.table, f"{path}[0].", sweep_only=sweep_only)
        elif isinstance(entry, Table):
            yield from _paths(entry, f"{path}.", sweep_only=sweep_only)
        else:
            yield path


def key_paths() -> list[str]:
    """Every key of the scenario file (arrays of tables shown with ``[0]``)."""
    return list(_paths(scenario(), "", sweep_only=False))
