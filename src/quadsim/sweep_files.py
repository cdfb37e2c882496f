"""The files of a sweep: chunk tables, the final table, the manifest, the output folder.

Tables are dicts of equal-length 1-D numpy arrays, written as Parquet (pyarrow)
or, when pyarrow is not importable, as CSV with every float at full precision
(``repr``), so either format reads back bit for bit. Every file is written
atomically (:func:`quadsim.files.atomic_open`): a chunk file that exists is
whole.

The folder of a sweep (``docs/sweeps.md``)::

    manifest.json        digest of the spec and base scenario, sizes, format
    spec.toml            copy of the spec file
    scenario.toml        copy of the base scenario file
    chunks/chunk-000012.parquet   one per chunk, as soon as it is flown
    flights.parquet      every chunk in order (when all are done)
    summary.json         counts, share settled, settling-time quantiles
    plots/*.png          summary figures
"""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .batch import METRIC_COLUMNS
from .files import atomic_open, check_writable_dir
from .sweep_spec import SweepSpec

MANIFEST_FILE = "manifest.json"
SPEC_COPY = "spec.toml"
SCENARIO_COPY = "scenario.toml"
CHUNKS_DIR = "chunks"
TABLE_STEM = "flights"
SUMMARY_FILE = "summary.json"
PLOTS_DIR = "plots"
FORMATS = ("parquet", "csv")
#: Status of a flight whose drawn values the scenario loader refused (nothing flown).
INVALID_STATUS = "invalid"


class SweepOutputError(ValueError):
    """An output folder a sweep cannot use; one line naming the folder."""


def default_format() -> str:
    """ "parquet" when pyarrow is importable, else "csv"."""
    return "parquet" if importlib.util.find_spec("pyarrow") is not None else "csv"


def table_columns(spec: SweepSpec) -> tuple[str, ...]:
    """Column names of a sweep's tables, in order."""
    return ("flight", *spec.parameters, "status", *METRIC_COLUMNS)


def column_kinds(spec: SweepSpec) -> dict[str, str]:
    """Type of every column: "int", "float", "bool" or "str"."""
    kinds = dict.fromkeys(METRIC_COLUMNS, "float")
    return {"flight": "int", **spec.parameter_kinds(), "status": "str", **kinds}


def chunk_path(out: Path, chunk: int, fmt: str) -> Path:
    """``out/chunks/chunk-000012.<fmt>``."""
    return Path(out) / CHUNKS_DIR / f"chunk-{chunk:06d}.{fmt}"


def table_path(out: Path, fmt: str) -> Path:
    """``out/flights.<fmt>``, the whole sweep's table."""
    return Path(out) / f"{TABLE_STEM}.{fmt}"


# --- Tables ------------------------------------------------------------------------
def _cell(value) -> str:
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        return repr(float(value))  # the shortest text that reads back to the same float
    return str(value)


_PARSERS = {"int": int, "float": float, "bool": lambda s: s == "true", "str": str}
_DTYPES = {"int": np.int64, "float": np.float64, "bool": np.bool_, "str": np.str_}


def write_table(path: Path, table: dict, fmt: str) -> Path:
    """Write ``table`` to ``path`` atomically as Parquet or CSV; return the path."""
    path = Path(path)
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        with atomic_open(path, "wb") as handle:
            pq.write_table(pa.table({k: pa.array(v) for k, v in table.items()}), handle)
        return path
    with atomic_open(path) as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(table)
        writer.writerows(zip(*(map(_cell, column) for column in table.values()), strict=True))
    return path


def read_table(path: Path, fmt: str, kinds: dict[str, str]) -> dict:
    """Read a table written by :func:`write_table`; columns typed by ``kinds`` (CSV).

    Raises
    ------
    OSError, ValueError
        For a missing or unreadable file.
    """
    if fmt == "parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        columns = {}
        for name in table.column_names:
            values = table.column(name).to_numpy(zero_copy_only=False)
            columns[name] = values.astype(str) if values.dtype == object else values
        return columns
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header, body = rows[0], rows[1:]
    columns = {}
    for i, name in enumerate(header):
        kind = kinds.get(name, "float")
        parse = _PARSERS[kind]
        columns[name] = np.asarray([parse(row[i]) for row in body], dtype=_DTYPES[kind])
    return columns


def concatenate(paths, out_path: Path, fmt: str) -> Path:
    """Write the tables at ``paths`` one after the other into ``out_path``, atomically.

    Parquet streams one row group per chunk; CSV copies the rows, so neither
    holds the whole sweep in memory.
    """
    if fmt == "parquet":
        import pyarrow.parquet as pq

        with atomic_open(out_path, "wb") as handle:
            writer = None
            for path in paths:
                table = pq.read_table(path)
                if writer is None:
                    writer = pq.ParquetWriter(handle, table.schema)
                writer.write_table(table)
            if writer is not None:
                writer.close()
        return out_path
    with atomic_open(out_path) as handle:
        for number, path in enumerate(paths):
            with open(path, encoding="utf-8", newline="") as chunk:
                header = chunk.readline()
                if number == 0:
                    handle.write(header)
                shutil.copyfileobj(chunk, handle)
    return out_path


def chunk_is_complete(spec: SweepSpec, out: Path, chunk: int, fmt: str) -> bool:
    """True if chunk ``chunk``'s file reads back with its columns and its flights, in order."""
    path = chunk_path(out, chunk, fmt)
    if not path.is_file():
        return False
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            # Reading the flight numbers alone is enough, and fast for many chunks.
            columns = tuple(pq.read_schema(path).names)
            flights = pq.read_table(path, columns=["flight"]).column("flight").to_numpy()
        else:
            table = read_table(path, fmt, column_kinds(spec))
            columns, flights = tuple(table), table["flight"]
    except Exception:  # any unreadable file is flown again, whatever pyarrow raises
        return False
    start, stop = spec.chunk_bounds(chunk)
    return columns == table_columns(spec) and np.array_equal(flights, np.arange(start, stop))


# --- The output folder ---------------------------------------------------------------
@dataclass(frozen=True)
class OutputPlan:
    """Where a sweep writes and which chunks are already there.

    Attributes
    ----------
    out : Path
        The folder.
    fmt : {"parquet", "csv"}
        Table format.
    done : frozenset of int
        Chunks whose files are complete (only with ``resume``).
    """

    out: Path
    fmt: str
    done: frozenset


def manifest(spec: SweepSpec, fmt: str) -> dict:
    """The content of ``manifest.json``: what identifies this sweep's chunks."""
    from . import __version__

    return {
        "name": spec.name,
        "digest": spec.digest,
        "spec_file": spec.source,
        "scenario_file": spec.scenario_source,
        "flights": spec.n_flights,
        "chunk_size": spec.chunk_size,
        "chunks": spec.n_chunks,
        "format": fmt,
        "columns": list(table_columns(spec)),
        "quadsim_version": __version__,
    }


def plan_output(spec: SweepSpec, out, resume: bool, fmt: str | None = None) -> OutputPlan:
    """Check, writing nothing, that ``out`` can take this sweep; find the chunks done.

    A folder holding chunks of a different spec (or base scenario) is refused,
    with or without ``resume``, rather than mixing results. A folder holding
    chunks of this spec is refused without ``resume`` (which continues it).

    Raises
    ------
    SweepOutputError
        Naming the folder and what to do.
    """
    out = check_writable_dir(out, "--out")
    fmt = default_format() if fmt is None else fmt
    if fmt not in FORMATS:
        raise ValueError(f"table format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    manifest_path = out / MANIFEST_FILE
    chunks = sorted((out / CHUNKS_DIR).glob("chunk-*")) if (out / CHUNKS_DIR).is_dir() else []
    if not manifest_path.exists():
        if chunks or any(table_path(out, f).exists() for f in FORMATS):
            raise SweepOutputError(
                f"--out {str(out)!r}: holds sweep files without {MANIFEST_FILE}; "
                "choose another folder or remove it"
            )
        return OutputPlan(out, fmt, frozenset())
    try:
        previous = json.loads(manifest_path.read_text(encoding="utf-8"))
        digest, previous_fmt = previous["digest"], previous["format"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SweepOutputError(
            f"--out {str(out)!r}: unreadable {MANIFEST_FILE} ({error}); remove the folder"
        ) from None
    if digest != spec.digest:
        raise SweepOutputError(
            f"--out {str(out)!r}: holds a sweep of a different spec or base scenario "
            f"({previous.get('spec_file')!s}); choose another folder or remove it"
        )
    if previous_fmt != fmt:
        raise SweepOutputError(
            f"--out {str(out)!r}: its chunks are {previous_fmt} files, this run writes {fmt}"
        )
    done = frozenset(c for c in range(spec.n_chunks) if chunk_is_complete(spec, out, c, fmt))
    if not resume and chunks:
        total = spec.n_chunks
        state = f"all {total}" if len(done) == total else f"{len(done)} of {total}"
        raise SweepOutputError(
            f"--out {str(out)!r}: already holds {state} chunks of this sweep; pass --resume "
            "to continue it, or remove the folder to start over"
        )
    return OutputPlan(out, fmt, done)


def start_output(spec: SweepSpec, plan: OutputPlan) -> None:
    """Create the folder; write the manifest and copies of the spec and base scenario.

    Chunk files that are not complete, and temporary files a killed run left,
    are removed, so the folder only ever holds whole chunks.
    """
    chunks = plan.out / CHUNKS_DIR
    chunks.mkdir(parents=True, exist_ok=True)
    keep = {chunk_path(plan.out, chunk, plan.fmt).name for chunk in plan.done}
    for path in chunks.iterdir():
        if path.name not in keep and path.is_file():
            path.unlink()
    for source, name in ((spec.source, SPEC_COPY), (spec.scenario_source, SCENARIO_COPY)):
        with atomic_open(plan.out / name, "wb") as handle:
            handle.write(Path(source).read_bytes())
    with atomic_open(plan.out / MANIFEST_FILE) as handle:
        json.dump(manifest(spec, plan.fmt), handle, indent=2)
        handle.write("\n")
