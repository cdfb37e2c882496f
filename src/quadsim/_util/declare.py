"""Declarations of parameters and keys: each is declared once, everything else reads it.

A :class:`Key` declares one value a user gives: its kind, range or choices, default,
unit and one-line description. The scenario file's schema (:mod:`quadsim.io.schema`)
is a tree of :class:`Table` of keys; the configuration dataclasses (a controller's
gains, ...) declare their fields with :func:`param`, which puts the same
declaration in the field's metadata, without its name (the field's) and default
(the field's). From a declared dataclass come

- its checks (:func:`check_fields`, called by its ``__post_init__``; the loader's
  checks of a file read the same :class:`Key` through :meth:`Key.reason`);
- its schema table (:func:`table_of`), hence the loader's keys, the JSON Schema,
  the docs tables and the sweep paths;
- its block of the compiled kernel's parameters (:func:`block_of`, :func:`pack`):
  the offsets the compiled law reads, in field order;
- its rule for another vehicle (:func:`scaled`), from each field's ``scale``.

This module is at the bottom of the layers (``_util``) so that the physics, the
controllers and a user's own controller can declare their parameters.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import math
import numbers
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import ClassVar

#: What a :class:`Key` may hold.
KINDS = ("number", "integer", "boolean", "string", "choice", "vector", "numbers", "vectors")
#: Upper end (excluded) of the integer keys (seeds, record_every): they travel in int64 arrays.
INT64_LIMIT = 2**63


@dataclass(frozen=True)
class Key:
    """One key holding a value.

    Attributes
    ----------
    name : str
        The key in its table.
    kind : {"number", "integer", "boolean", "string", "choice", "vector", "numbers", "vectors"}
        ``number``: a finite float (an integer is fine, a boolean is not);
        ``vector``: an array of ``len(labels)`` numbers; ``numbers``: an array of
        numbers of any length up to ``max_items``; ``vectors``: an array of vectors.
    description : str
        One line: what the key does.
    unit : str
        SI unit ("" for none).
    default : object
        The value when the key is left out; None when there is none (the key is
        required, or leaving it out means something the description says).
    default_doc : str or None
        How the docs print the default when it is not a literal (e.g. "preset's (0.65)").
    low, high : float or None
        Range of a number (of each entry of a vector); None for unbounded.
    low_open, high_open : bool
        Whether ``low`` / ``high`` are excluded.
    choices : tuple of str
        The strings a ``choice`` takes.
    labels : tuple of str
        Names of a vector's entries (``("x", "y", "z")``).
    max_items : int or None
        Most entries of a ``numbers`` or ``vectors`` array.
    required : bool
        Whether the file must give it (when its table is there).
    type_doc : str or None
        The docs' type column, when the generated one would say less.
    sweep : bool
        Whether a sweep may vary it (a parameter path).
    library : str
        The name the library's own messages give this value, when the loader hands
        it to a constructor whose checks of combinations may refuse it
        (``"control_rate"`` for ``controller.rate``): such a message is blamed on this key.
    """

    name: str
    kind: str
    description: str
    unit: str = ""
    default: object = None
    default_doc: str | None = None
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    labels: tuple[str, ...] = ()
    max_items: int | None = None
    required: bool = False
    type_doc: str | None = None
    sweep: bool = True
    library: str = ""

    def __post_init__(self) -> None:
        # A declaration the loader, the JSON Schema or the docs could not read fails at import.
        if self.kind not in KINDS:
            raise ValueError(f"key {self.name!r}: kind must be one of {KINDS}, got {self.kind!r}")
        if (self.kind == "choice") != bool(self.choices):
            raise ValueError(f"key {self.name!r}: choices are for (and needed by) a choice")
        if self.kind in ("vector", "vectors") and not self.labels:
            raise ValueError(f"key {self.name!r}: a {self.kind} needs the labels of its entries")

    def reason(self, value) -> str | None:
        """Why the number ``value`` is outside this key's range ("must be positive"), or None."""
        low, high = self.low, self.high
        if low is not None:
            if self.low_open and value <= low:
                return "must be positive" if low == 0 else f"must be above {low:g}"
            if value < low:
                if low == 0:
                    return "must be non-negative"
                # A physical range's lower end (vehicle.mass >= 1e-6 kg): zero or less is no mass.
                return "must be positive" if value <= 0 < low else f"must be at least {low:g}"
        if high is not None:
            if self.high_open and value >= high:
                return f"must be below {high:g}"
            if value > high:
                return f"must be at most {high:g}"
        return None


@dataclass(frozen=True)
class Table:
    """A table of keys and sub-tables.

    Attributes
    ----------
    name : str
        The table's key in its parent ("" for the root).
    entries : tuple
        Its :class:`Key`, :class:`Table` and :class:`TableArray` entries, in document order.
    description : str
        One line: what the table holds.
    row : Key or None
        For a table of uniform keys (``[sensors.noise]``): how the parent's doc
        table lists it, as one row.
    sweep : bool
        Whether a sweep may vary its keys.
    library : str
        As :attr:`Key.library`, for a message about the whole table.
    open : bool
        Whether, besides its declared keys, it takes keys of the user's choosing (a sweep
        spec's ``[grid]`` and ``[random]`` take parameter paths): the table reader then
        checks the declared ones and leaves the others to its caller.
    """

    name: str
    entries: tuple
    description: str = ""
    row: Key | None = None
    sweep: bool = True
    library: str = ""
    open: bool = False
    by_name: dict = field(init=False, repr=False, compare=False)
    names: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        by_name = {entry.name: entry for entry in self.entries}
        if len(by_name) != len(self.entries):
            raise ValueError(f"table {self.name!r} declares a key twice")
        object.__setattr__(self, "by_name", by_name)
        object.__setattr__(self, "names", tuple(by_name))

    def __getitem__(self, name: str):
        return self.by_name[name]

    def leaves(self) -> Iterator[Key]:
        """Its keys holding values (not its sub-tables)."""
        return (entry for entry in self.entries if isinstance(entry, Key))


@dataclass(frozen=True)
class TableArray:
    """An array of tables (``[[wind.gust]]``), each of ``table``'s keys."""

    name: str
    table: Table

    @property
    def description(self) -> str:
        return self.table.description

    @property
    def sweep(self) -> bool:
        return self.table.sweep


# --- Short forms of the common keys ------------------------------------------------
def number(name, description, unit="", default=None, **kw) -> Key:
    return Key(name, "number", description, unit, default, **kw)


def positive(name, description, unit="", default=None, **kw) -> Key:
    return Key(name, "number", description, unit, default, low=0.0, low_open=True, **kw)


def nonnegative(name, description, unit="", default=None, **kw) -> Key:
    return Key(name, "number", description, unit, default, low=0.0, **kw)


def choice(name, choices, description, default=None, **kw) -> Key:
    return Key(name, "choice", description, "", default, choices=tuple(choices), **kw)


def vector(name, labels, description, unit="", default=None, **kw) -> Key:
    return Key(name, "vector", description, unit, default, labels=tuple(labels), **kw)


def seed(description) -> Key:
    return Key(
        "seed",
        "integer",
        description,
        default=0,
        low=0,
        high=INT64_LIMIT,
        high_open=True,
    )


# --- Declared dataclass fields --------------------------------------------------------
#: The key of a field's metadata that holds its :class:`Param`.
META = "quadsim"
#: How a field's value changes for a vehicle of other mass and inertia (:func:`scaled`):
#: times the mass ratio, times each axis's inertia ratio (a vector over roll, pitch, yaw),
#: times one axis's, times the mean of the roll and pitch ratios, or times the factor its
#: parent table is scaled by (the fields of a PID channel).
SCALES = ("mass", "inertia", "roll", "pitch", "yaw", "tilt", "factor")


@dataclass(frozen=True)
class Param:
    """A field's declaration: a :class:`Key` without the name and default (the field's).

    Attributes
    ----------
    key : dict
        The :class:`Key` arguments other than ``name`` and ``default``.
    limit : bool
        The library also takes an infinite value (no limit), which a file cannot spell.
    kernel : callable, False or None
        How the value enters the compiled law's parameter block: None as it is (a
        number, or a vector's entries), a callable mapping it to a float (degrees to
        radians, a choice to its code), False not at all.
    scale : str or None
        One of :data:`SCALES`, or None: the same for every vehicle.
    item : type or None
        The declared class of a ``table`` field whose default is None (an optional
        table) and of each entry of a ``tables`` field.
    name : str or None
        The field's key in the file when it is not the field's name (``[[wind.step]]``
        of the field ``steps``).
    """

    key: dict
    limit: bool = False
    kernel: Callable | bool | None = None
    scale: str | None = None
    item: type | None = None
    name: str | None = None


def param(default=dataclasses.MISSING, *, doc: str, unit: str = "", kind: str = "number",
          positive: bool = False, nonnegative: bool = False, limit: bool = False,
          kernel: Callable | bool | None = None, scale: str | None = None,
          item: type | None = None, name: str | None = None,
          default_factory=dataclasses.MISSING, **key):  # fmt: skip
    """A dataclass field declared once: default, unit, range, shape, doc, kernel, scaling.

    Parameters
    ----------
    default : object
        The field's default (a tuple for a vector).
    doc : str
        One line: what it does (the schema's description).
    unit : str
        SI unit ("" for none).
    kind : str
        As :attr:`Key.kind`; ``"table"`` for a field holding a declared dataclass (or
        None, an optional table, whose class ``item`` gives), ``"tables"`` for a tuple of
        ``item`` instances (an array of tables, ``[[wind.gust]]``), ``"labelled"`` for
        a tuple of numbers that the file spells as a table of its ``labels``
        (``[sensors.noise] z = 0.01``), each entry with its unit ``units[label]`` and
        the doc ``entry.format(label=label)``, the docs listing the table as one row
        (``row``: the :class:`Key` arguments of that row).
    positive, nonnegative : bool
        Short forms of ``low=0`` (open, closed).
    limit : bool
        An infinite value is taken (no limit, which a file cannot spell): the docs
        print "no limit" for it.
    kernel, scale, item, name
        See :class:`Param`.
    **key
        Further :class:`Key` arguments (``low``, ``high``, ``labels``, ``choices``, ...).
    """
    if positive or nonnegative:
        key.setdefault("low", 0.0)
        key.setdefault("low_open", positive)
    if scale is not None and scale not in SCALES:
        raise ValueError(f"scale must be one of {SCALES}, got {scale!r}")
    if limit:
        key.setdefault("default_doc", "no limit")
    needs_item = kind == "tables" or (kind == "table" and default is None)
    if needs_item and item is None:
        raise ValueError(f"a {kind!r} field with no default instance needs its item class")
    spec = Param(dict(key, kind=kind, description=doc, unit=unit), limit, kernel, scale, item, name)
    return field(default=default, default_factory=default_factory, metadata={META: spec})


def declared(cls) -> tuple[tuple[dataclasses.Field, Param], ...]:
    """The declared fields of the dataclass ``cls`` (instance or class), in order."""
    return _declared(cls if isinstance(cls, type) else type(cls))


@functools.cache
def _declared(cls: type) -> tuple:
    return tuple((f, f.metadata[META]) for f in dataclasses.fields(cls) if META in f.metadata)


@functools.cache
def keys_of(cls: type, base=None) -> tuple:
    """The :class:`Key` (or, for a ``table`` field, the :class:`Table`) of each declared
    field of ``cls``, with the defaults of the instance ``base`` if given (a PID channel's
    defaults are its controller's), else the fields' own."""
    entries = []
    for f, spec in declared(cls):
        default = getattr(base, f.name) if base is not None else _default(f)
        name, description = spec.name or f.name, spec.key["description"]
        if spec.key["kind"] == "tables":
            entries.append(TableArray(name, Table(name, keys_of(spec.item), description)))
            continue
        if spec.key["kind"] == "labelled":
            entries.append(_labelled_table(name, default, spec.key))
            continue
        if spec.key["kind"] == "table":
            if default is None:  # an optional table: its class's own defaults
                entries.append(Table(name, keys_of(spec.item), description))
            else:
                entries.append(Table(name, keys_of(type(default), default), description))
            continue
        # A default a file cannot spell (inf: no limit) is documented, not given.
        if isinstance(default, float) and not math.isfinite(default):
            default = None
        entries.append(Key(f.name, default=default, **spec.key))
    return tuple(entries)


def _labelled_table(name: str, default, key: dict) -> Table:
    """The table of a ``labelled`` field: one number key per label."""
    bounds = {k: key[k] for k in ("low", "low_open", "high", "high_open") if k in key}
    return Table(
        name,
        tuple(
            Key(
                label,
                "number",
                key["entry"].format(label=label),
                key["units"][label],
                value,
                **bounds,
            )
            for label, value in zip(key["labels"], default, strict=True)
        ),
        key["description"],
        row=Key(name, "number", **key["row"]),
    )


@functools.cache
def table_type(f: dataclasses.Field) -> type:
    """The class of a ``table`` field (a declared configuration): its declared item's, else
    its default's."""
    return f.metadata[META].item or type(_default(f))


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None  # required


def table_of(cls: type, name: str, description: str = "", **kw) -> Table:
    """The schema table whose keys are the declared fields of ``cls``, described by
    ``description``, else by the class's ``doc`` attribute or its docstring's first line."""
    described = description or getattr(cls, "doc", "") or (cls.__doc__ or "").split("\n")[0]
    return Table(name, keys_of(cls), described.strip(), **kw)


def check_fields(instance, prefix: str) -> None:
    """Check every declared field of ``instance`` against its declaration, in place.

    Numbers become floats and vectors tuples of floats; the message of a value out of
    its declaration names ``prefix.field`` (``cascade.kp_xy must be non-negative, got -1``).

    Raises
    ------
    ValueError
        For the first field out of its declaration.
    """
    for (f, spec), key in zip(declared(instance), keys_of(type(instance)), strict=True):
        value = getattr(instance, f.name)
        name = f"{prefix}.{f.name}"
        kind = spec.key["kind"]
        if kind == "table":
            optional = f.default is None  # declared so: param(None, kind="table", item=...)
            if not isinstance(value, table_type(f)) and not (optional and value is None):
                raise ValueError(f"{name} must be a {table_type(f).__name__}"
                                 f"{' or None' if optional else ''}, got {value!r}")  # fmt: skip
            continue
        if kind == "labelled":
            value = _library_numbers(name, value, key.names, key.entries)
        elif kind == "tables":
            value = _library_entries(name, value, spec.item)
        elif kind == "integer":
            value = _library_integer(name, value, key)
        elif kind == "number":
            value = _library_number(name, value, key, spec.limit)
        elif kind == "vector":
            value = _library_numbers(name, value, key.labels, (key,) * len(key.labels))
        elif kind == "boolean" and not isinstance(value, bool):
            raise ValueError(f"{name} must be true or false, got {value!r}")
        elif kind == "choice" and value not in key.choices:
            raise ValueError(
                f"{name} must be one of {', '.join(map(repr, key.choices))}; got {value!r}"
            )
        object.__setattr__(instance, f.name, value)


def _library_number(name: str, value, key: Key, limit: bool) -> float:
    if type(value) not in (float, int) and (
        isinstance(value, bool)
        or (not isinstance(value, int | float) and not hasattr(value, "__float__"))
    ):
        raise ValueError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if math.isnan(number):
        raise ValueError(f"{name} must not be NaN")
    if math.isinf(number) and not limit:
        raise ValueError(f"{name} must be finite, got {value!r}")
    reason = key.reason(number)
    if reason:
        raise ValueError(f"{name} {reason}, got {value!r}")
    return number


def _library_integer(name: str, value, key: Key) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    reason = key.reason(value)
    if reason:
        raise ValueError(f"{name} {reason}, got {value!r}")
    return int(value)


def _library_entries(name: str, values, item: type) -> tuple:
    if isinstance(values, str | bytes | item) or not hasattr(values, "__iter__"):
        raise ValueError(f"{name} must be a sequence of {item.__name__}, got {values!r}")
    values = tuple(values)
    for i, value in enumerate(values):
        if not isinstance(value, item):
            raise ValueError(f"{name}[{i}] must be a {item.__name__}, got {value!r}")
    return values


def _library_numbers(name: str, values, labels: tuple[str, ...], keys) -> tuple[float, ...]:
    """A vector's or a labelled field's entries, entry ``label`` checked against its key."""
    if isinstance(values, str | bytes) or not hasattr(values, "__len__"):
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}")
    if len(values) != len(labels):
        raise ValueError(
            f"{name} must have {len(labels)} entries ({', '.join(labels)}), got {len(values)}"
        )
    return tuple(
        _library_number(f"{name}.{label}", value, key, False)
        for label, key, value in zip(labels, keys, values, strict=True)
    )


class Declared:
    """Base of a configuration whose fields are declared with :func:`param` (a frozen
    dataclass): construction checks every declared field (:func:`check_fields`, messages
    naming ``<prefix>.<field>``), then :meth:`validate`'s checks of combinations."""

    #: How messages name the configuration ("cascade", "actuator").
    prefix: ClassVar[str] = ""
    #: One line: what its table holds (the schema's description).
    doc: ClassVar[str] = ""
    #: Slots of its kernel block beyond its fields that its packer fills: (name, size).
    kernel_extra: ClassVar[tuple[tuple[str, int], ...]] = ()

    def __post_init__(self) -> None:
        check_fields(self, self.prefix)
        self.validate()

    def validate(self) -> None:
        """Checks of combinations of fields (each field alone is checked already)."""

    def scaled(self, mass: float, inertia: tuple[float, float, float]):
        """The configuration for a vehicle ``mass`` times as heavy with ``inertia`` times
        the moments of inertia (x, y, z), by each field's declared ``scale``
        (:func:`scaled`). With an ideal actuator that vehicle then flies this one's
        closed loop (``tests/test_vehicle_scaling.py``)."""
        return scaled(self, mass, inertia)


# --- The compiled law's parameter block --------------------------------------------------
@dataclass(frozen=True)
class Block:
    """Where each declared field of a configuration sits in the kernel's parameter block.

    Attributes
    ----------
    offsets : dict
        Field name -> index of its (first) entry from the block's start.
    size : int
        Entries of the block.
    """

    offsets: dict
    size: int

    def __getitem__(self, name: str) -> int:
        return self.offsets[name]

    def at(self, start: int):
        """The offsets plus ``start``, as a named tuple of ints (``CASCADE.at(1).kp_xy``):
        what compiled code indexes with, since numba freezes a global named tuple."""
        return _indices(tuple(self.offsets), start)(
            *(start + offset for offset in self.offsets.values())
        )


@functools.cache
def _indices(names: tuple[str, ...], start: int) -> type:
    return collections.namedtuple("Indices", names)


@functools.cache
def block_of(cls: type) -> Block:
    """The block of ``cls``: its kernel fields in declaration order (a vector's entries in
    label order, a declared sub-table's block in place), then the slots of its class's
    ``kernel_extra`` ((name, size) pairs) that its packer fills (an initial integral)."""
    offsets, size = {}, 0
    for f, spec in declared(cls):
        kind = spec.key["kind"]
        if spec.kernel is False:
            continue
        offsets[f.name] = size
        if kind == "table":
            size += block_of(table_type(f)).size
        else:
            size += len(spec.key["labels"]) if kind == "vector" else 1
    for name, extra in getattr(cls, "kernel_extra", ()):
        offsets[name] = size
        size += extra
    return Block(offsets, size)


def pack(instance, **extra) -> list[float]:
    """``instance``'s kernel block (:func:`block_of`) as floats: its fields, then its
    ``kernel_extra`` slots from ``extra`` (a float or a sequence each; zeros if not given)."""
    values = []
    for f, spec in declared(instance):
        if spec.kernel is False:
            continue
        value = getattr(instance, f.name)
        if spec.key["kind"] == "table":
            values.extend(pack(value))
        elif callable(spec.kernel):
            values.append(float(spec.kernel(value)))
        elif spec.key["kind"] == "vector":
            values.extend(float(v) for v in value)
        else:
            values.append(float(value))
    for name, size in getattr(type(instance), "kernel_extra", ()):
        given = extra.get(name, (0.0,) * size)
        values.extend(float(v) for v in (given if size > 1 or not isinstance(given, int | float)
                                         else (given,)))  # fmt: skip
    return values


# --- Another vehicle --------------------------------------------------------------------
def scaled(instance, mass: float, inertia: tuple[float, float, float], factor: float = 1.0):
    """``instance`` for a vehicle ``mass`` times as heavy with ``inertia`` times the moments
    of inertia (x, y, z): each field times the ratio its ``scale`` names (:data:`SCALES`),
    a declared sub-table scaled as a whole by its field's ratio."""
    ratios = {
        "mass": mass, "roll": inertia[0], "pitch": inertia[1], "yaw": inertia[2],
        "tilt": 0.5 * (inertia[0] + inertia[1]), "factor": factor,
    }  # fmt: skip
    changes = {}
    for f, spec in declared(instance):
        if spec.scale is None:
            continue
        value = getattr(instance, f.name)
        if spec.scale == "inertia":
            changes[f.name] = tuple(v * r for v, r in zip(value, inertia, strict=True))
        elif spec.key["kind"] == "table":
            changes[f.name] = scaled(value, mass, inertia, factor=ratios[spec.scale])
        else:
            changes[f.name] = value * ratios[spec.scale]
    return dataclasses.replace(instance, **changes)
