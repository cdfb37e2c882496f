"""The files of a sweep: chunk tables, the final table, the manifest, the output folder.

Tables are dicts of equal-length 1-D numpy arrays, written as Parquet (pyarrow)
or, when pyarrow is not importable, as CSV with every float at full precision
(``repr``), so either format reads back bit for bit. Every file is written
atomically (:func:`quadsim._util.files.atomic_open`): a chunk file that exists is
whole.

The folder of a sweep (``docs/sweeps.md``)::

    manifest.json        digest of the spec and base scenario, sizes, format
    spec.toml            copy of the spec file
    scenario.toml        copy of the base scenario file
    chunks/chunk-000012.parquet   one per chunk, as soon as it is flown
    flights.parquet      every chunk in order (when all are done)
    summary.json         counts, share settled, settling-time quantiles
    plots/*.png          summary figures
    report.html          written by ``quadsim report``, not by the sweep, but counted as the
                         sweep's own: ``--resume`` does not refuse the folder for it
"""

from __future__ import annotations

import contextlib
import csv
import importlib.util
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim._jit.status import Status
from quadsim._util.files import atomic_open, check_writable_dir, temporary_target
from quadsim.io.run_folder import REPORT_FILE
from quadsim.sim.batch import METRIC_COLUMNS
from quadsim.sweep.spec import SweepSpec

MANIFEST_FILE = "manifest.json"
SPEC_COPY = "spec.toml"
SCENARIO_COPY = "scenario.toml"
CHUNKS_DIR = "chunks"
TABLE_STEM = "flights"
SUMMARY_FILE = "summary.json"
PLOTS_DIR = "plots"
FORMATS = ("parquet", "csv")
#: Status of a flight whose drawn values the scenario loader refused (nothing flown).
INVALID_STATUS = Status.INVALID.label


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
#: Every figure :func:`quadsim.sweep.figures.write_plots` can write into ``plots/``.
PLOT_FILES = (
    "settling_time.png", "overshoot.png", "settled.png", "heatmap.png", "tracking_error.png"
)  # fmt: skip
_CHUNK = re.compile(r"chunk-(?P<number>\d{6})\.(?P<fmt>[a-z]+)")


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
    remove : tuple of Path
        Files this sweep wrote that :func:`start_output` removes: incomplete
        chunk files and temporary files a killed run left. Nothing else is
        ever removed.
    """

    out: Path
    fmt: str
    done: frozenset
    remove: tuple = ()


def manifest(spec: SweepSpec, fmt: str) -> dict:
    """The content of ``manifest.json``: what identifies this sweep's chunks."""
    from quadsim import __version__

    return {
        "name": spec.name,
        "digest": spec.digest,
        "spec_file": spec.source,
        "scenario_file": spec.scenario_source,
        "flights": spec.n_flights,
        "chunk_size": spec.chunk_size,
        "precision": spec.precision,
        "chunks": spec.n_chunks,
        "format": fmt,
        "columns": list(table_columns(spec)),
        "quadsim_version": __version__,
    }


def _own_names(spec: SweepSpec, fmt: str) -> dict[str, object]:
    """Per place (``""``, ``chunks``, ``plots``): a test of the names this sweep writes there."""
    # REPORT_FILE: `quadsim report` of the finished sweep, a file of quadsim's in its folder too.
    top = {MANIFEST_FILE, SPEC_COPY, SCENARIO_COPY, SUMMARY_FILE, REPORT_FILE}
    top.add(table_path(Path(), fmt).name)

    def chunk(name: str) -> bool:
        match = _CHUNK.fullmatch(name)
        return bool(match) and match["fmt"] == fmt and int(match["number"]) < spec.n_chunks

    return {"": top.__contains__, CHUNKS_DIR: chunk, PLOTS_DIR: set(PLOT_FILES).__contains__}


def _foreign_entry(spec: SweepSpec, out: Path, fmt: str) -> tuple[Path | None, list[Path]]:
    """The first entry of ``out`` this sweep did not write, and the temporary files it did.

    An entry is the sweep's when its name is one the sweep writes in its place
    (a chunk number below the manifest's count, in its format) or the
    temporary file of such a name, and it is a regular file (or, for
    ``chunks`` and ``plots``, a folder), not a symbolic link.
    """
    own = _own_names(spec, fmt)
    temporary = []
    for place, recognise in own.items():
        folder = out / place if place else out
        if place and not (folder.exists() or folder.is_symlink()):
            continue
        for entry in sorted(folder.iterdir()):
            if not place and entry.name in own and entry.is_dir() and not entry.is_symlink():
                continue  # chunks/ and plots/: their content is checked in turn
            is_file = entry.is_file() and not entry.is_symlink()
            if is_file and recognise(entry.name):
                continue
            target = temporary_target(entry.name)
            if is_file and target is not None and recognise(target):
                temporary.append(entry)
                continue
            return entry, temporary
    return None, temporary


def _first_file(entry: Path) -> Path:
    """``entry``, or the first file (in name order) in the folder ``entry``, to name it."""
    while entry.is_dir() and not entry.is_symlink():
        inside = sorted(entry.iterdir())
        if not inside:
            break
        entry = inside[0]
    return entry


def _refuse_foreign(out: Path, entry: Path) -> SweepOutputError:
    kind = "folder" if entry.is_dir() else "file"
    return SweepOutputError(
        f"--out {str(out)!r}: holds the {kind} {str(entry)!r}, which this sweep did not "
        "write; a sweep writes only into a new or empty folder or its own earlier run's, "
        "and never removes what it did not write: move it or choose another folder"
    )


def plan_output(spec: SweepSpec, out, resume: bool, fmt: str | None = None) -> OutputPlan:
    """Check, writing nothing, that ``out`` can take this sweep; find the chunks done.

    The folder must be new or empty, or hold an earlier run of this sweep and
    nothing else: a file or folder the sweep would not have written (a user's
    notes in ``chunks/``, say) is refused and left alone, since the sweep
    overwrites and removes files in those places. A folder holding chunks of
    a different spec (or base scenario) is refused, with or without
    ``resume``, rather than mixing results. A folder holding chunks of this
    spec is refused without ``resume`` (which continues it).

    Raises
    ------
    SweepOutputError
        Naming the folder (and the file found) and what to do.
    """
    out = check_writable_dir(out, "--out")
    fmt = default_format() if fmt is None else fmt
    if fmt not in FORMATS:
        raise ValueError(f"table format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if out.exists() and not out.is_dir():
        raise SweepOutputError(f"--out {str(out)!r}: is not a directory")
    manifest_path = out / MANIFEST_FILE
    if not manifest_path.is_file() or manifest_path.is_symlink():
        entries = sorted(out.iterdir()) if out.is_dir() else []
        if entries:
            found = _first_file(entries[0])
            raise SweepOutputError(
                f"--out {str(out)!r}: holds {str(found)!r} and no {MANIFEST_FILE}, so no "
                "sweep of quadsim's; a sweep writes only into a new or empty folder or its "
                "own earlier run's, and never removes what it did not write: choose another "
                "folder"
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
            f"--out {str(out)!r}: holds a sweep of a different spec or base scenario (or "
            f"controller plugin) ({previous.get('spec_file')!s}); choose another folder or "
            "remove it"
        )
    if previous_fmt != fmt:
        raise SweepOutputError(
            f"--out {str(out)!r}: its chunks are {previous_fmt} files, this run writes {fmt}"
        )
    foreign, temporary = _foreign_entry(spec, out, fmt)
    if foreign is not None:
        raise _refuse_foreign(out, foreign)
    chunks_dir = out / CHUNKS_DIR
    chunks = sorted(chunks_dir.glob("chunk-*")) if chunks_dir.is_dir() else []
    done = frozenset(c for c in range(spec.n_chunks) if chunk_is_complete(spec, out, c, fmt))
    if not resume and chunks:
        total = spec.n_chunks
        state = f"all {total}" if len(done) == total else f"{len(done)} of {total}"
        raise SweepOutputError(
            f"--out {str(out)!r}: already holds {state} chunks of this sweep; pass --resume "
            "to continue it, or remove the folder to start over"
        )
    keep = {chunk_path(out, chunk, fmt) for chunk in done}
    incomplete = [path for path in chunks if path not in keep]
    return OutputPlan(out, fmt, done, tuple(incomplete + temporary))


def start_output(spec: SweepSpec, plan: OutputPlan) -> None:
    """Create the folder; write the manifest and copies of the spec and base scenario.

    The files :func:`plan_output` listed in ``plan.remove`` (chunk files that
    are not complete, temporary files a killed run left: all recognised by
    name under this sweep's manifest) are removed, so the folder only ever
    holds whole chunks. Nothing else is removed.
    """
    # The manifest first: a run killed at any point leaves a folder it recognises.
    plan.out.mkdir(parents=True, exist_ok=True)
    with atomic_open(plan.out / MANIFEST_FILE) as handle:
        json.dump(manifest(spec, plan.fmt), handle, indent=2)
        handle.write("\n")
    (plan.out / CHUNKS_DIR).mkdir(exist_ok=True)
    for path in plan.remove:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
    for source, name in ((spec.source, SPEC_COPY), (spec.scenario_source, SCENARIO_COPY)):
        with atomic_open(plan.out / name, "wb") as handle:
            handle.write(Path(source).read_bytes())
