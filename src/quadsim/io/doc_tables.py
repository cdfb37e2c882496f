"""The key tables of ``docs/scenarios.md`` and ``docs/sweeps.md``, generated from their
declarations.

Each table of the scenario schema's root (:func:`quadsim.io.schema.scenario`) that holds
values has one, and each of the sweep spec's declared tables
(:data:`quadsim.sweep.data.DOC_TABLES`, given by the caller: sweep stands above io),
written between the marks :data:`DOC_BEGIN` and :data:`DOC_END` (``make schema``,
``quadsim schema --markdown``; a test checks each doc against them).
"""

from __future__ import annotations

import dataclasses
import math

from quadsim._util.declare import Key, Table, TableArray
from quadsim.io.schema import ROOT, scenario, table


def _format_number(value) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _doc_default(key: Key) -> str:
    if key.default_doc is not None:
        return key.default_doc
    value = key.default
    if value is None:
        return ""
    if isinstance(value, bool):
        return f"`{'true' if value else 'false'}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, tuple):
        return "`[" + ", ".join(f"{v:g}" for v in value) + "]`"
    return _format_number(value)


def _bound(value) -> str:
    # A large integer bound is a power, as the docs' prose states it (2^20, 10^9).
    if isinstance(value, int) and value >= 1024:
        for base in (2, 10):
            power = round(math.log(value, base))
            if base**power == value:
                return f"{base}^{power}"
    return f"{value:g}"


def _range_doc(key: Key, what: str) -> str:
    low, high = key.low, key.high
    if key.kind == "integer" and key.low_open and isinstance(low, int):
        # An integer above ``low`` is one from ``low + 1``: "[1, 2^20]", not "(0, 2^20]".
        return _range_doc(dataclasses.replace(key, low=low + 1, low_open=False), what)
    if low is not None and high is not None:
        left, right = "(" if key.low_open else "[", ")" if key.high_open else "]"
        return f"{what} in {left}{_bound(low)}, {_bound(high)}{right}"
    if low is not None:
        return f"{what} {'>' if key.low_open else '≥'} {_bound(low)}"
    if high is not None:
        return f"{what} {'<' if key.high_open else '≤'} {_bound(high)}"
    return what


def _doc_type(key: Key) -> str:
    if key.type_doc is not None:
        text = key.type_doc
    elif key.kind == "number":
        text = _range_doc(key, "float")
    elif key.kind == "integer":
        text = _range_doc(key, "integer")
    elif key.kind == "choice":
        quoted = [f'`"{c}"`' for c in key.choices]
        text = quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]
    elif key.kind == "vector":
        text = "`[" + ", ".join(key.labels) + "]`"
        if key.low is not None:
            text += ", " + _range_doc(key, "floats")
    else:
        text = key.kind
    return f"{text}, **required**" if key.required else text


def _doc_row(key: Key, shown: str, defaults: str | None = None) -> str:
    default = _doc_default(key) if defaults is None else defaults
    cells = (f"`{shown}`", _doc_type(key), key.unit, default, key.description)
    return "| " + " | ".join(cells) + " |"


def markdown_table(path: str, node: Table | None = None) -> str:
    """The docs' table of the keys of the table at dotted ``path`` of the scenario schema
    (``"controller.pid.*"``: the keys every PID channel has, with each channel's default),
    or of the declared table ``node`` if given (a sweep spec's; ``path`` is then its name
    in the doc's marks, and ``"root"`` the root's).

    One row per key holding a value (and per table declared with a ``row``);
    the table's other sub-tables have their own.
    """
    lines = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    if path.endswith(".*"):
        family = [t for t in table(path[:-2]).entries if isinstance(t, Table)]
        first = family[0]
        for key in first.leaves():
            defaults = [_doc_default(t[key.name]) for t in family]
            if len(set(defaults)) == 1:
                shown = defaults[0]
            else:
                shown = ", ".join(f"{t.name} {d}" for t, d in zip(family, defaults, strict=True))
            lines.append(_doc_row(key, key.name, shown))
        return "\n".join(lines)
    for entry in (table(path) if node is None else node).entries:
        if isinstance(entry, Key):
            lines.append(_doc_row(entry, entry.name))
        elif isinstance(entry, Table) and entry.row is not None:
            prefix = f"{path}." if path and path != ROOT else ""
            lines.append(_doc_row(entry.row, f"[{prefix}{entry.name}]"))
    return "\n".join(lines)


#: Marks around a generated table in ``docs/scenarios.md``: ``<!-- schema: PATH -->``,
#: the table, then :data:`DOC_END`.
DOC_BEGIN = "<!-- schema: {path} -->"
DOC_END = "<!-- /schema -->"


def doc_tables() -> list[str]:
    """The dotted paths of the tables ``docs/scenarios.md`` shows, in its order."""
    paths = [ROOT]
    for entry in scenario().entries:
        if isinstance(entry, Table):
            paths.extend(_doc_paths(entry, entry.name))
    return paths


def _doc_paths(node: Table, path: str) -> list[str]:
    if path == "controller.pid":
        return ["controller.pid.*"]
    paths = [path] if any(isinstance(e, Key) for e in node.entries) else []
    for entry in node.entries:
        if isinstance(entry, TableArray):
            paths.extend(_doc_paths(entry.table, f"{path}.{entry.name}"))
        elif isinstance(entry, Table) and entry.row is None:
            paths.extend(_doc_paths(entry, f"{path}.{entry.name}"))
    return paths


def render_doc(text: str, tables: dict[str, Table] | None = None) -> str:
    """``text`` (``docs/scenarios.md``) with every generated table written anew; with
    ``tables`` (mark name -> declared table, in the doc's order), the doc of those
    (``docs/sweeps.md`` of :data:`quadsim.sweep.data.DOC_TABLES`).

    Raises
    ------
    ValueError
        If a mark is not closed, or the doc's marks are not :func:`doc_tables`.
    """
    out, rest, found = [], text, []
    opening = DOC_BEGIN.split("{path}")[0]
    while (start := rest.find(opening)) != -1:
        head_end = rest.index("-->", start) + len("-->")
        path = rest[start + len(opening) : head_end - len("-->")].strip()
        end = rest.find(DOC_END, head_end)
        if end == -1:
            raise ValueError(f"the mark of {path!r} is not closed by {DOC_END}")
        out.append(rest[:head_end])
        out.append("\n" + _markdown_of(path, tables) + "\n")
        rest = rest[end:]
        found.append(path)
        out.append(rest[: len(DOC_END)])
        rest = rest[len(DOC_END) :]
    out.append(rest)
    expected = doc_tables() if tables is None else list(tables)
    if found != expected:
        raise ValueError(f"the doc's generated tables are {found}, the declarations' {expected}")
    return "".join(out)


def _markdown_of(path: str, tables: dict[str, Table] | None) -> str:
    """The table of mark ``path``: the scenario schema's, or that of ``tables``."""
    if tables is None:
        return markdown_table(path)
    if path not in tables:
        raise ValueError(f"the doc marks {path!r}, which is none of {list(tables)}")
    return markdown_table(path, tables[path])


def markdown(tables: dict[str, Table] | None = None) -> str:
    """Every generated key table, each under its mark (``quadsim schema --markdown``): the
    scenario schema's, or those of ``tables`` (as in :func:`render_doc`)."""
    paths = doc_tables() if tables is None else list(tables)
    return "\n\n".join(
        f"{DOC_BEGIN.format(path=p)}\n{_markdown_of(p, tables)}\n{DOC_END}" for p in paths
    )


def update_doc(path, tables: dict[str, Table] | None = None) -> bool:
    """Write the generated tables into the doc ``path`` (``docs/scenarios.md``, or with
    ``tables`` as in :func:`render_doc`, ``docs/sweeps.md``); return whether it changed.
    Its marks must already be there (:func:`render_doc`)."""
    from pathlib import Path

    doc = Path(path)
    text = doc.read_text(encoding="utf-8")
    new = render_doc(text, tables)
    if new != text:
        doc.write_text(new, encoding="utf-8")
    return new != text
