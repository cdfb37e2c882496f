"""The scenario file as a JSON Schema (draft 2020-12), for editors (``quadsim schema``).

Derived from the root table (:func:`quadsim.io.schema.scenario`); the repository keeps
the result in ``docs/scenario.schema.json`` (``make schema``). A sweep spec's
(``quadsim schema --sweep``) comes the same way from its declaration
(:data:`quadsim.sweep.data.SWEEP_SPEC`), which the caller gives.
"""

from __future__ import annotations

import math

from quadsim._util.declare import Key, Table, TableArray
from quadsim.io.schema import scenario

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def json_schema(root: Table | None = None, title: str = "quadsim scenario file") -> dict:
    """The scenario file (or the file whose declared root table is ``root``, titled
    ``title``: a sweep spec) as a JSON Schema (draft 2020-12), for editors.

    Every table is an object that refuses unknown keys (``additionalProperties``
    false), but for an ``open`` one (a sweep's ``[grid]``, whose other keys are
    parameter paths, left to the reader); every key has its description (with its
    unit), default, choices (``enum``) and range. The units are also in the annotation
    ``x-unit``. Cross-key rules (a key used only by one controller type, the vehicle
    given in full, step time within the duration) are the loader's alone.
    """
    document = _json_table(scenario() if root is None else root)
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": title,
        **document,
    }


def _json_table(node: Table) -> dict:
    properties = {}
    for entry in node.entries:
        if isinstance(entry, TableArray):
            properties[entry.name] = {
                "type": "array",
                "description": entry.description,
                "items": _json_table(entry.table),
            }
        elif isinstance(entry, Table):
            properties[entry.name] = _json_table(entry)
        else:
            properties[entry.name] = _json_key(entry)
    result = {"type": "object"}
    if node.description:
        result["description"] = node.description
    result["properties"] = properties
    required = [e.name for e in node.entries if isinstance(e, Key) and e.required]
    if required:
        result["required"] = required
    if not node.open:
        result["additionalProperties"] = False
    return result


def _json_number(key: Key, kind: str = "number") -> dict:
    number: dict = {"type": kind}
    if key.low is not None:
        number["exclusiveMinimum" if key.low_open else "minimum"] = key.low
    if key.high is not None:
        number["exclusiveMaximum" if key.high_open else "maximum"] = key.high
    return number


def _json_key(key: Key) -> dict:
    description = _plain(key.description)
    if key.unit:
        description += f" [{key.unit}]"
    result: dict = {"description": description}
    if key.kind in ("number", "integer"):
        result |= _json_number(key, key.kind)
    elif key.kind == "boolean":
        result["type"] = "boolean"
    elif key.kind == "string":
        result["type"] = "string"
    elif key.kind == "choice":
        result["type"] = "string"
        result["enum"] = list(key.choices)
    elif key.kind == "vector":
        result |= _json_vector(key)
    elif key.kind == "numbers":
        result |= {"type": "array", "items": {"type": "number"}, "minItems": 1}
        if key.max_items is not None:
            result["maxItems"] = key.max_items
    elif key.kind == "vectors":
        result |= {"type": "array", "items": _json_vector(key), "minItems": 1}
        if key.max_items is not None:
            result["maxItems"] = key.max_items
    else:  # pragma: no cover - a kind added without its JSON form
        raise AssertionError(f"no JSON Schema for kind {key.kind!r}")
    default = _json_default(key.default)
    if default is not None:
        result["default"] = default
    elif key.default_doc:
        result["description"] += f"; default: {_plain(key.default_doc)}"
    if key.unit:
        result["x-unit"] = key.unit
    return result


def _plain(text: str) -> str:
    """Markdown of the docs as plain text (editors show descriptions as they are)."""
    return text.replace("`", "").replace("\\|", "|")


def _json_vector(key: Key) -> dict:
    return {
        "type": "array",
        "items": _json_number(key),
        "minItems": len(key.labels),
        "maxItems": len(key.labels),
    }


def _json_default(value):
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
