"""The table reader of scenario files and sweep specs: each table's keys checked against
its declaration.

A :class:`FileTable` is one table of a parsed file with its declared
:class:`~quadsim._util.declare.Table` (the scenario schema, :mod:`quadsim.io.schema`, or
a sweep spec's, :data:`quadsim.sweep.data.SWEEP_SPEC`): unknown keys are refused with a
"did you mean" hint, values are checked for their type and range and read with their
defaults. Every problem is a :class:`ScenarioFileError` (or the error the reader is
given, a sweep spec's), one line ``<file>: <key>: <reason>`` naming the dotted key;
:func:`build` turns the library constructors' own ``ValueError`` into one, blaming the
key their message names.
"""

from __future__ import annotations

import difflib
import json
import math

from quadsim._util.declare import INT64_LIMIT
from quadsim.io import schema

#: Integers with more digits than this are described by their length in messages.
_LONGEST_INTEGER_SHOWN = 20


class ScenarioFileError(ValueError):
    """A scenario file that cannot be flown; ``str()`` is one line naming file and key.

    Attributes
    ----------
    path : str
        The file, as given.
    key : str or None
        Dotted key concerned (``vehicle.mass``, ``wind.gust[0].duration``);
        None for a file that cannot be read or parsed.
    reason : str
        What is wrong, with the value found.
    """

    def __init__(self, path: str, key: str | None, reason: str):
        self.path = path
        self.key = key
        # One line whatever the reason: messages are read in logs and terminals.
        self.reason = " ".join(str(reason).split())
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {self.reason}")


def describe(value: object) -> str:
    """A value as the file spells it, for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        digits = str(abs(value))
        # tomllib reads integers of any size; a huge one is described, not printed.
        if len(digits) > _LONGEST_INTEGER_SHOWN:
            return f"an integer of {len(digits)} digits"
        return str(value)
    return f"{value} ({type(value).__name__})"


def suggest(word: str, choices) -> str:
    """ "; did you mean 'x'?" for the closest of ``choices`` to a misspelt ``word``, or ""."""
    close = difflib.get_close_matches(word, list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _strip_name(message: str, name: str) -> str:
    """The library's message without its leading ``name``, if it starts with it."""
    rest = message[len(name) :]
    if message.startswith(name) and rest[:1] == " " and rest[1:2].isalnum():
        return rest[1:]
    return message


def blame(source: str, message: str, fallback: str) -> ScenarioFileError:
    """The file error for a library ``ValueError``: the key its message names, or ``fallback``."""
    # Names the library's own messages start with, and the file key each one is.
    for name, key in schema.library_names():
        if message.startswith(name) and message[len(name) : len(name) + 1] in (" ", ":", ""):
            return ScenarioFileError(source, key, _strip_name(message, name))
    return ScenarioFileError(source, fallback, message)


def build(source: str, fallback: str, factory, *args, **kwargs):
    """Call a library constructor; turn its ``ValueError`` into a :class:`ScenarioFileError`.

    The values are checked one by one before; what is left are the checks of
    combinations the constructors make (e.g. a step time after the end).
    """
    try:
        return factory(*args, **kwargs)
    except ValueError as error:
        raise blame(source, str(error), fallback) from None


def read_number(source: str, key: str, value: object, spec: schema.Key | None = None) -> float:
    """``value`` as a finite float in the range of ``spec`` (any finite float without one)."""
    # The exact type first: isinstance against a union costs several times this test.
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, int | float)):
        raise ScenarioFileError(source, key, f"must be a number, got {describe(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        number = math.inf
    if not math.isfinite(number):
        raise ScenarioFileError(source, key, f"must be finite, got {describe(value)}")
    if spec is not None and (reason := spec.reason(value)):
        raise ScenarioFileError(source, key, f"{reason}, got {describe(value)}")
    return number


#: What :meth:`FileTable.get` returns for a key left out: the schema's default.
_SCHEMA_DEFAULT = object()


class FileTable:
    """One table of the file: its keys checked against the schema, typed access by name.

    Parameters
    ----------
    source : str
        The file, for messages.
    data : dict
        The table as :mod:`tomllib` parsed it; empty for a table the file omits.
    prefix : str
        Dotted key of the table ("" for the root).
    spec : quadsim.io.schema.Table
        The table's declaration: its keys, their types, ranges and defaults. The keys of
        an ``open`` table that it does not declare are left to the caller.
    error : type
        What a problem raises: :class:`ScenarioFileError` or a subclass of the same
        signature (``SweepSpecError``), for this table and its sub-tables.
    elsewhere : bool
        Whether an unknown key's message may name the scenario tables that have it
        (``'mass' is a key of [vehicle]``): the scenario file's hint, not a sweep spec's.
    """

    __slots__ = ("data", "elsewhere", "error_type", "prefix", "source", "spec")

    def __init__(
        self,
        source: str,
        data: dict,
        prefix: str,
        spec: schema.Table,
        *,
        error: type[ScenarioFileError] = ScenarioFileError,
        elsewhere: bool = True,
    ):
        self.source = source
        self.data = data
        self.prefix = prefix
        self.spec = spec
        self.error_type = error
        self.elsewhere = elsewhere
        known = spec.by_name
        for name in () if spec.open else data:
            if name not in known:
                where = f"[{prefix}]" if prefix else "[root]"
                allowed = spec.names
                hint = (
                    suggest(name, allowed)
                    or (elsewhere and _elsewhere(name))
                    or f"; keys here: {', '.join(allowed)}"
                )
                raise self.error(name, f"unknown key in {where}{hint}")

    def __contains__(self, name: str) -> bool:
        return name in self.data

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, reason: str) -> ScenarioFileError:
        """The reader's error (:class:`ScenarioFileError`) about key ``name`` of this table."""
        return self.error_type(self.source, self.key(name), reason)

    def get(self, name: str, default=_SCHEMA_DEFAULT):
        """The value of key ``name``, checked against its schema entry.

        A key left out is refused if the schema requires it; else it is
        ``default``, or the schema's default when none is given (the loader
        gives one where it depends on the file, e.g. the preset's mass).
        Numbers come back as floats, vectors as tuples of floats.
        """
        spec = self.spec.by_name[name]
        if name not in self.data:
            if spec.required:
                if spec.kind == "choice":
                    raise self.error(name, f"missing (required): one of {_quoted(spec.choices)}")
                raise self.error(name, "missing (required)")
            return spec.default if default is _SCHEMA_DEFAULT else default
        value = self.data[name]
        kind = spec.kind
        if kind == "number":
            return read_number(self.source, self.key(name), value, spec)
        if kind == "vector":
            return read_vector(self.source, self.key(name), value, spec.labels, spec)
        if kind == "choice":
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, got {describe(value)}")
            if value not in spec.choices:
                raise self.error(
                    name,
                    f"must be one of {_quoted(spec.choices)}; got {describe(value)}"
                    + suggest(value, spec.choices),
                )
            return value
        if kind == "boolean":
            if not isinstance(value, bool):
                raise self.error(name, f"must be true or false, got {describe(value)}")
            return value
        if kind == "string":
            if not isinstance(value, str):
                raise self.error(name, f"must be a string, got {describe(value)}")
            return value
        if kind == "integer":
            return self._integer(name, value, spec)
        raise AssertionError(f"{self.key(name)}: kind {kind!r} is read by its own code")

    def values(self, **defaults) -> dict:
        """Every key of the table holding a value, checked (:meth:`get`), by name, in
        declaration order: a key added to the declaration is read with the others.
        ``defaults`` gives the defaults that depend on the file (a sweep's name)."""
        return {
            key.name: self.get(key.name, defaults.get(key.name, _SCHEMA_DEFAULT))
            for key in self.spec.leaves()
        }

    def _integer(self, name: str, value, spec: schema.Key) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {describe(value)}")
        low, high, got = spec.low, spec.high, describe(value)
        if low is not None and (value <= low if spec.low_open else value < low):
            if spec.low_open and low == 0:
                raise self.error(name, f"must be a positive integer, got {got}")
            if low != 0 or high != INT64_LIMIT:
                raise self.error(name, f"must be at least {low}, got {got}")
            # A seed: the int64 arrays it travels in set its range.
            raise self.error(name, f"must be an integer in [0, 2^63), got {got}")
        if high == INT64_LIMIT and value >= high:
            raise self.error(name, f"must lie in [{low}, 2^63), got {got}")
        if high is not None and (value >= high if spec.high_open else value > high):
            raise self.error(name, f"{got} is more than the {high} allowed")
        return value

    def table(self, name: str) -> FileTable:
        """The sub-table ``name`` (empty if the file omits it)."""
        value = self.data.get(name, {})
        if not isinstance(value, dict):
            raise self.error(name, f"must be a table ([{self.key(name)}]), got {describe(value)}")
        return self._child(value, self.key(name), self.spec.by_name[name])

    def _child(self, data: dict, prefix: str, spec: schema.Table) -> FileTable:
        return FileTable(
            self.source, data, prefix, spec, error=self.error_type, elsewhere=self.elsewhere
        )

    def tables(self, name: str) -> list[FileTable]:
        """The array of tables ``name`` (``[[name]]``; empty if the file omits it)."""
        value = self.data.get(name, [])
        if not isinstance(value, list) or not all(isinstance(item, dict) for item in value):
            raise self.error(
                name, f"must be an array of tables ([[{self.key(name)}]]), got {describe(value)}"
            )
        spec = self.spec.by_name[name].table
        return [self._child(item, f"{self.key(name)}[{i}]", spec) for i, item in enumerate(value)]


def _elsewhere(name: str) -> str:
    """ "; it is a key of [x]" for a key of another table of the schema, or ""."""
    tables = schema.tables_with(name)
    if not tables:
        return ""
    shown = ", ".join(tables[:2]) + (", ..." if len(tables) > 2 else "")
    return f"; {name!r} is a key of {shown}"


def _quoted(choices: tuple[str, ...]) -> str:
    return ", ".join(repr(choice) for choice in choices)


def read_vector(
    source: str, key: str, value: object, labels: tuple[str, ...], spec: schema.Key | None = None
):
    """``value`` as a tuple of ``len(labels)`` finite floats, each in ``spec``'s range."""
    if not isinstance(value, list):
        raise ScenarioFileError(
            source,
            key,
            f"must be an array of {len(labels)} numbers [{', '.join(labels)}], "
            f"got {describe(value)}",
        )
    if len(value) != len(labels):
        raise ScenarioFileError(
            source, key, f"must have {len(labels)} entries [{', '.join(labels)}], got {len(value)}"
        )
    return tuple(read_number(source, f"{key}[{i}]", entry, spec) for i, entry in enumerate(value))
