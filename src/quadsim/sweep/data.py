"""Sweep specifications as data: the spec's declared keys, a checked sweep, its grid axes and
random parameters.

A sweep spec is a TOML file naming a base scenario file (``docs/scenarios.md``)
and the parameters to vary: a full-factorial ``[grid]`` and seeded ``[random]``
draws. The spec's own keys are declared here once (:data:`SWEEP_SPEC`, of
:class:`~quadsim._util.declare.Table` and :class:`~quadsim._util.declare.Key`, as the
scenario file's are in :mod:`quadsim.io.schema`): the reader
(:mod:`quadsim.sweep.reader`) reads them with the scenario files' table reader
(:class:`~quadsim.io.table_reader.FileTable`), and the key tables of
``docs/sweeps.md`` are generated from them (:data:`DOC_TABLES`). The reader checks all
of it and returns a :class:`SweepSpec`: plain, picklable data from which any flight can
be rebuilt on any machine (:mod:`quadsim.sweep.draws`). The limits a spec must keep,
and the syntax of a parameter path, are here.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from quadsim._util.declare import Key, Table
from quadsim.io.scenario_file import ScenarioFileError
from quadsim.sim.batch import METRIC_COLUMNS, PRECISIONS

DEFAULT_CHUNK_SIZE = 256
DEFAULT_SEED = 0
#: Seeds and integer draws stay within int64, like the scenario files' seeds.
SEED_LIMIT = 2**63
#: Integer draws map a 53-bit uniform onto the range; wider ranges would leave gaps.
INTEGER_RANGE_LIMIT = 2**53
#: Folder under which a sweep writes ``<name>/`` when no ``--out`` is given.
SWEEP_OUTPUT_ROOT = "out/sweeps"
#: Most flights in one sweep: beyond, a typo in a grid is likelier than a plan (split it).
MAX_FLIGHTS = 10**9
#: Most values of one grid axis (``num`` of a range): each is held as a Python float.
MAX_GRID_VALUES = 10**6
#: Most flights in one chunk (``chunk_size``): a chunk's arrays are held in memory at once.
MAX_CHUNK_SIZE = 2**20


# --- The spec's own keys, declared once ---------------------------------------------
#: ``[plots]``.
PLOTS = Table(
    "plots",
    (
        Key("figures", "boolean", "write `plots/*.png`", default=True),
        Key(
            "heatmap",
            "choice",
            "metric column the two-parameter heatmap maps",
            default_doc="below",
            choices=METRIC_COLUMNS,
            type_doc="a metric column",
        ),
    ),
    "the summary plots",
    row=Key("plots", "string", "the summary plots", type_doc="table"),
)
#: ``[random]``: these settings, and any other key is a parameter path (``open``) to a
#: distribution (:data:`DISTRIBUTION`), which the reader reads by hand.
RANDOM = Table(
    "random",
    (
        # Positive, not "at least 1": the reader's message says "a positive integer". Its upper
        # end is the sweep's flights limit, which the reader states as such.
        Key(
            "samples",
            "integer",
            "draws per grid point; the number of flights without `[grid]`",
            low=0,
            low_open=True,
            high=MAX_FLIGHTS,
            required=True,
        ),
        Key(
            "seed",
            "integer",
            "seed of the draws",
            default=DEFAULT_SEED,
            low=0,
            high=SEED_LIMIT,
            high_open=True,
        ),
    ),
    "seeded random draws: these settings, and parameter path → distribution",
    row=Key(
        "random",
        "string",
        "`samples`, `seed`, and parameter path → distribution (below)",
        type_doc="table",
    ),
    open=True,
)
#: ``[grid]``: every key is a parameter path (``open``) to a list of values or a range
#: (:data:`RANGE`), which the reader reads by hand.
GRID = Table(
    "grid",
    (),
    "full factorial: parameter path → values, in the order written",
    row=Key("grid", "string", "parameter path → values (below)", type_doc="table"),
    open=True,
)
#: The root of a sweep spec.
SWEEP_SPEC = Table(
    "",
    (
        Key(
            "name",
            "string",
            "name of the sweep; `DIR` defaults to `out/sweeps/<name>`, so no `/` or `\\`",
            default_doc="file name without `.toml`",
        ),
        Key("description", "string", "copied into `summary.json`", default=""),
        Key(
            "scenario",
            "string",
            "the base scenario file, relative to the spec's folder (or absolute)",
            required=True,
        ),
        Key(
            "chunk_size",
            "integer",
            "consecutive flights per chunk: the unit of work, of files and of resuming",
            default=DEFAULT_CHUNK_SIZE,
            low=0,
            low_open=True,
            high=MAX_CHUNK_SIZE,
        ),
        Key(
            "precision",
            "choice",
            "float type of the batched loop's arithmetic; `float32` flies the seed's model "
            "only, about twice as fast (docs/sweeps.md)",
            default="float64",
            choices=tuple(PRECISIONS),
        ),
        GRID,
        RANDOM,
        PLOTS,
    ),
    "a sweep spec",
)
#: A ``{ start, stop, num }`` grid axis (numpy.linspace), read by the reader by hand: its
#: messages name the axis's path.
RANGE = Table(
    "range",
    (
        Key("start", "number", "first value", required=True),
        Key("stop", "number", "last value (included)", required=True),
        Key("num", "integer", "number of values", low=1, high=MAX_GRID_VALUES, required=True),
    ),
    "a grid axis of evenly spaced values, `numpy.linspace(start, stop, num)`",
)
#: A ``[random]`` parameter's table: exactly one distribution, and ``relative``.
DISTRIBUTION = Table(
    "distribution",
    (
        Key("uniform", "numbers", "uniform in [low, high); low ≤ high", type_doc="`[low, high]`"),
        Key("normal", "numbers", "Gaussian; std ≥ 0", type_doc="`[mean, std]`"),
        Key(
            "integers",
            "numbers",
            "a uniform integer, both ends included; low ≤ high, range narrower than 2^53; for "
            "seeds",
            type_doc="`[low, high]`",
        ),
        Key(
            "relative",
            "boolean",
            "the value is `base * (1 + draw)` (`uniform` and `normal` only)",
            default=False,
        ),
    ),
    "one random parameter: exactly one distribution",
)
#: The generated key tables of ``docs/sweeps.md``, by the name its marks give them.
DOC_TABLES = {
    "root": SWEEP_SPEC,
    "range": RANGE,
    "random": RANDOM,
    "distribution": DISTRIBUTION,
    "plots": PLOTS,
}

#: Top-level keys of a sweep spec.
SPEC_KEYS = SWEEP_SPEC.names
#: Keys of a ``{ start, stop, num }`` grid axis (numpy.linspace).
LINSPACE_KEYS = RANGE.names
#: Keys of one ``[random]`` parameter: its distribution, and ``relative``.
RANDOM_PARAMETER_KEYS = DISTRIBUTION.names
#: Distributions of ``[random]`` parameters.
DISTRIBUTIONS = tuple(key.name for key in DISTRIBUTION.leaves() if key.kind == "numbers")
#: Settings of ``[random]`` (every other key there is a parameter path).
RANDOM_SETTINGS = RANDOM.names
PLOT_KEYS = PLOTS.names
#: Version of the table layout; part of the digest, so a change never mixes layouts.
TABLE_LAYOUT_VERSION = 1

#: A key: a table of a registered controller may have a hyphen (controller.rate-pid).
_NAME = r"[A-Za-z_][A-Za-z0-9_-]*"
_SEGMENT = rf"{_NAME}(?:\[\d+\])*"
#: A parameter path: dotted names, each with any number of ``[index]``.
PATH = re.compile(rf"{_SEGMENT}(?:\.{_SEGMENT})*")
_TOKEN = re.compile(rf"({_NAME})|\[(\d+)\]")
#: Standard deviations within which an environment keeps its normal draws (clipped beyond): the
#: ends its check flies (:func:`quadsim.sweep.reader.randomisation`). 4 std clip 6e-5 of them.
NORMAL_SPAN = 4.0


class SweepSpecError(ScenarioFileError):
    """A sweep spec that cannot run; ``str()`` is one line, ``<file>: <key>: <reason>``.

    The scenario loader's error with the sweep's file and key: the same
    attributes (:attr:`ScenarioFileError.path`, :attr:`ScenarioFileError.key`,
    :attr:`ScenarioFileError.reason`) and the same one-line message.
    """


# --- The parsed spec -------------------------------------------------------------
@dataclass(frozen=True)
class GridAxis:
    """One ``[grid]`` key: a parameter and the values it takes, in order.

    Attributes
    ----------
    path : str
        Parameter path, e.g. ``vehicle.mass`` or ``initial.position[2]``.
    values : tuple
        Python numbers, strings or booleans (one type per axis).
    kind : {"float", "int", "bool", "str"}
        Column type in the table.
    """

    path: str
    values: tuple
    kind: str


@dataclass(frozen=True)
class RandomParameter:
    """One ``[random]`` parameter.

    Attributes
    ----------
    path : str
        Parameter path.
    distribution : {"uniform", "normal", "integers"}
        ``uniform = [low, high]``, ``normal = [mean, std]``, ``integers = [low, high]``
        (both ends included).
    bounds : tuple
        The two numbers after the distribution's name.
    relative : bool
        If true the value is ``base * (1 + draw)``.
    base : float or None
        The base scenario's value, for a relative draw.
    key : int
        64-bit hash of ``path``: with the seed, the Philox key of its draws.
    """

    path: str
    distribution: str
    bounds: tuple
    relative: bool = False
    base: float | None = None
    key: int = 0

    @property
    def kind(self) -> str:
        """Column type in the table: ``int`` for integer draws, else ``float``."""
        return "int" if self.distribution == "integers" else "float"


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep: the base scenario and the parameters, as plain data.

    Attributes
    ----------
    name : str
        Name of the sweep (default the spec file's stem).
    description : str
        Free text.
    source : str
        The spec file, as given (for messages).
    scenario_source : str
        The base scenario file, resolved against the spec's folder.
    base : dict
        The base scenario as :mod:`tomllib` parsed it, with the omitted vectors
        whose elements are swept written out at their defaults. Never modified.
    chunk_size : int
        Flights per chunk.
    precision : str
        A key of :data:`quadsim.sim.batch.PRECISIONS`: the float type the flights are
        flown in.
    grid : tuple of GridAxis
        Full-factorial axes, first slowest.
    random : tuple of RandomParameter
        Randomly drawn parameters.
    samples : int
        Random draws per grid point (1 without ``[random]``).
    seed : int
        Seed of the draws.
    figures : bool
        Whether summary plots are written.
    heatmap : str or None
        Metric column of the two-parameter heatmap; None for the default.
    digest : str
        SHA-256 of the spec's and the base scenario's parsed content.
    """

    name: str
    description: str
    source: str
    scenario_source: str
    base: dict
    chunk_size: int
    precision: str
    grid: tuple[GridAxis, ...]
    random: tuple[RandomParameter, ...]
    samples: int
    seed: int
    figures: bool
    heatmap: str | None
    digest: str

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Number of values of each grid axis."""
        return tuple(len(axis.values) for axis in self.grid)

    @property
    def n_flights(self) -> int:
        """Flights in the sweep: grid points times samples."""
        return math.prod(self.grid_shape) * self.samples

    @property
    def n_chunks(self) -> int:
        """Chunks of :attr:`chunk_size` consecutive flights (the last may be shorter)."""
        return -(-self.n_flights // self.chunk_size)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Swept parameter paths in column order: grid keys, then random ones."""
        return (*(axis.path for axis in self.grid), *(p.path for p in self.random))

    def chunk_bounds(self, chunk: int) -> tuple[int, int]:
        """First flight and one past the last of ``chunk``."""
        if not 0 <= chunk < self.n_chunks:
            raise ValueError(f"chunk must lie in [0, {self.n_chunks}), got {chunk}")
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.n_flights)

    def parameter_kinds(self) -> dict[str, str]:
        """Column type of each swept parameter ("float", "int", "bool" or "str")."""
        return {axis.path: axis.kind for axis in self.grid} | {p.path: p.kind for p in self.random}


def path_tokens(path: str) -> tuple:
    """``initial.position[2]`` -> ``("initial", "position", 2)``."""
    return tuple(name if name else int(index) for name, index in _TOKEN.findall(path))
