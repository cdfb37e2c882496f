"""Atomic file output: a file is either absent or complete, never half-written."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO


def current_umask() -> int:
    """The process umask (reading it means setting it, so it is put straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file beside ``path``; rename it onto ``path`` on success.

    If the block raises (or the process is interrupted), the temporary file is
    removed and ``path`` keeps its previous content, if any.

    Parameters
    ----------
    path : path-like
        Final file name; its directory must exist.
    mode : {"w", "wb"}
        Text (UTF-8, ``\\n`` line ends) or binary.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    encoding = None if "b" in mode else "utf-8"
    newline = None if "b" in mode else "\n"
    with (
        _replacing(Path(path), ".tmp") as (fd, _),
        os.fdopen(fd, mode, encoding=encoding, newline=newline) as handle,
    ):
        yield handle
        handle.flush()
        os.fsync(handle.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary file name beside ``path`` for a writer that opens files by name.

    The block writes the file at the yielded path (an encoder subprocess, say);
    on success it is renamed onto ``path``. If the block raises (or the
    process is interrupted), the temporary file is removed and ``path`` keeps
    its previous content, if any. The name ends with ``path``'s own suffix, so
    a writer that picks its format from the extension (ffmpeg, Pillow) picks
    the right one.

    Parameters
    ----------
    path : path-like
        Final file name; its directory must exist.
    """
    target = Path(path)
    with _replacing(target, f".tmp{target.suffix}") as (fd, tmp_name):
        os.close(fd)
        yield Path(tmp_name)
        with open(tmp_name, "rb") as handle:
            os.fsync(handle.fileno())


@contextlib.contextmanager
def _replacing(target: Path, suffix: str) -> Iterator[tuple[int, str]]:
    """A new temporary file beside ``target``, as (descriptor, name): renamed onto
    ``target`` when the block ends, removed if it raises (or is interrupted)."""
    # The writer's PID in the name: what a killed process left is known as stale
    # (TEMPORARY) and removed by the next command that claims the same file
    # (quadsim._util.outputs.claim_file) or by quadsim clean.
    fd, tmp_name = tempfile.mkstemp(
        dir=target.parent, prefix=temporary_prefix(target), suffix=suffix
    )
    try:
        # mkstemp creates the file private (0600); give it the mode a plain open() would.
        os.fchmod(fd, 0o666 & ~current_umask())
        yield fd, tmp_name
        os.replace(tmp_name, target)
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        # A full disk fails a write() or fsync(), whose error names no file: name it.
        if isinstance(error, OSError) and error.filename is None and error.errno:
            raise OSError(error.errno, os.strerror(error.errno), str(target)) from None
        raise


#: Longest name (bytes) kept whole in the names of temporary and lock files beside it; a
#: longer one is shortened (:func:`name_tag`) so that the name with quadsim's additions
#: (``.quadsim-<pid>-<8>.tmpdir``, at most 40 bytes) still fits in NAME_MAX (255).
TAGGED_NAME_MAX = 200


def name_tag(name: str) -> str:
    """``name`` as the names of its temporary and lock files carry it: whole, or, past
    :data:`TAGGED_NAME_MAX` bytes, its first 100 characters and a hash of the whole."""
    if len(os.fsencode(name)) <= TAGGED_NAME_MAX:
        return name
    digest = hashlib.sha256(os.fsencode(name)).hexdigest()[:16]
    return f"{name[:100]}~{digest}"


def temporary_prefix(target: Path) -> str:
    """How this process's temporary names beside ``target`` start (see :data:`TEMPORARY`)."""
    return f".{name_tag(target.name)}.quadsim-{os.getpid()}-"


#: A temporary file or folder quadsim writes beside ``<name>``:
#: ``.<name>.quadsim-<pid>-<8 characters>.tmp[<suffix>]`` (a file),
#: ``...tmpdir`` (a folder being written) or ``...old`` (a folder being replaced).
TEMPORARY = re.compile(
    r"\.(?P<name>.+)\.quadsim-(?P<pid>\d+)-[A-Za-z0-9_]{8}\.(?:tmp(?:\..*)?|tmpdir|old)"
)

#: The temporary files of earlier versions: ``.<name>.<8 characters>.tmp[<suffix>]``.
_UNTAGGED_TEMPORARY = re.compile(r"\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp(?:\..*)?")


def temporary_target(name: str) -> str | None:
    """The name of the file a temporary file named ``name`` was for; None if it is none.

    Both :data:`TEMPORARY` and the untagged names of earlier versions, which a
    caller must check against the names it writes.
    """
    match = TEMPORARY.fullmatch(name) or _UNTAGGED_TEMPORARY.fullmatch(name)
    return None if match is None else match["name"]


def process_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user's counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stale_temporaries(folder: Path, name: str | None = None) -> list[Path]:
    """Temporary files and folders in ``folder`` (not below) that a process now dead left.

    Parameters
    ----------
    folder : Path
        Where to look.
    name : str, optional
        Only those beside this name (``.<name>.quadsim-...``).
    """
    found = []
    with contextlib.suppress(OSError):
        for entry in folder.iterdir():
            match = TEMPORARY.fullmatch(entry.name)
            if match is None or (name is not None and match["name"] != name_tag(name)):
                continue
            if entry.is_symlink() or process_alive(int(match["pid"])):
                continue
            found.append(entry)
    return sorted(found)


def remove_stale(folder: Path, name: str | None = None) -> list[Path]:
    """Remove :func:`stale_temporaries` of ``folder`` (a folder with its content); return them."""
    removed = []
    for entry in stale_temporaries(folder, name):
        with contextlib.suppress(OSError):
            if entry.is_dir():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    return removed


#: Longest file name (one path component, bytes) when the file system does not say.
NAME_MAX = 255
#: Longest path (bytes) when the file system does not say.
PATH_MAX = 4096


def _limit(probe: Path, name: str, default: int) -> int:
    """``os.pathconf`` of the existing folder ``probe``, or ``default`` where unknown."""
    try:
        value = os.pathconf(probe, name)
    except (OSError, ValueError, AttributeError):  # no pathconf (Windows), or no limit known
        return default
    return value if value is not None and value > 0 else default


def _check_path_text(path: str | os.PathLike, name: str) -> Path:
    """Refuse an empty path, a NUL byte and a path that cannot be encoded; return the Path."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    # Path("") is ".", the current folder: an empty --out would write there unasked.
    if text.strip() == "":
        raise ValueError(f"{name} {text!r}: empty path; give a folder or file name")
    if "\0" in text:
        raise ValueError(f"{name} {text!r}: contains a NUL byte")
    try:
        os.fsencode(text)
    except UnicodeError as error:
        raise ValueError(f"{name} {text!r}: cannot be encoded as a file name ({error})") from None
    return Path(text)


def _nearest_existing(target: Path, name: str) -> Path:
    """``target`` or its nearest ancestor that exists (``.`` for a relative path's start)."""
    probe = target
    while True:
        try:
            if probe.exists():
                return probe
        except OSError as error:
            # A name too long does not exist; _check_lengths names it. Anything else
            # (a symlink loop, say) is named here, before any work.
            if error.errno != errno.ENAMETOOLONG:
                raise ValueError(f"{name} {str(target)!r}: {error.strerror or error}") from None
        if probe.parent == probe:
            return probe
        probe = probe.parent


def _check_lengths(target: Path, probe: Path, name: str) -> None:
    """Refuse a component longer than NAME_MAX or a path longer than PATH_MAX bytes."""
    folder = probe if probe.is_dir() else probe.parent
    name_max = _limit(folder, "PC_NAME_MAX", NAME_MAX)
    path_max = _limit(folder, "PC_PATH_MAX", PATH_MAX)
    for part in target.parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise ValueError(
                f"{name}: the name {part[:24]!r}... is {size} bytes long, longer than the "
                f"file system allows ({name_max} bytes)"
            )
    size = len(os.fsencode(str(target.absolute())))
    if size > path_max:
        raise ValueError(
            f"{name}: the path is {size} bytes long, longer than the file system allows "
            f"({path_max} bytes)"
        )


def check_writable_dir(path: str | os.PathLike, name: str = "out") -> Path:
    """Check, without writing anything, that ``path`` is or can become a writable directory.

    Every command that writes a folder calls this before any flight, so a bad
    path costs no work.

    Raises
    ------
    ValueError
        Naming ``name`` and the path, if it is empty or holds a NUL byte, a
        component is longer than the file system's NAME_MAX (or the whole
        path than PATH_MAX), a component is a file, or the nearest existing
        ancestor is not writable.
    """
    target = _check_path_text(path, name)
    probe = _nearest_existing(target, name)
    _check_lengths(target, probe, name)
    if probe.exists() and not probe.is_dir():
        raise ValueError(f"{name} {str(target)!r}: {str(probe)!r} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{name} {str(target)!r}: {str(probe)!r} is not writable")
    return target


def check_writable_file(path: str | os.PathLike, name: str = "out") -> Path:
    """Check, without writing anything, that a file can be written at ``path``.

    The checks of :func:`check_writable_dir` on its folder and on the name,
    and that ``path`` is not a directory.

    Raises
    ------
    ValueError
        Naming ``name`` and the path.
    """
    target = _check_path_text(path, name)
    probe = _nearest_existing(target, name)
    _check_lengths(target, probe, name)
    if target.is_dir() or os.fspath(path).endswith(("/", os.sep)):
        raise ValueError(f"{name} {str(target)!r} is a directory; give a file name")
    check_writable_dir(target.parent, name)
    return target


def json_number(value: float) -> float | None:
    """JSON has no NaN: a metric that does not exist is written as null."""
    return value if math.isfinite(value) else None
