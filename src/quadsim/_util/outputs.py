"""What a command may write: one rule for every output file and folder.

A quadsim command writes only into paths that are absent, or that a quadsim
command of the same kind wrote (recognised by a marker in the file, or by the
folder's manifest); it refuses anything else — a user's file, a device, a
FIFO, a socket, a symbolic link — before any work, naming the path. ``--force``
lets a command replace a user's *regular* file, never anything else.

A folder is written by one process at a time (:func:`folder_lock`: an
advisory lock beside it holding the writer's PID; a lock whose process died
is free) and replaced whole (:func:`replacing_folder`: the new files go into a
temporary sibling folder that is then swapped in), so a reader never sees one
flight's ``run.json`` beside another's ``trajectory.csv``.

A sweep's folder is the one output continued rather than replaced (``--resume``
adds chunks to it): :func:`quadsim.sweep.store.plan_output` applies the same rule
entry by entry, down to the chunk files, under the same lock and with the same
temporary names.

Temporary files and folders carry the writer's PID in their names
(:data:`TEMPORARY`); what a killed process left (``kill -9``) is removed by the
next command that claims the same path (:func:`claim_file`,
:func:`replacing_folder`) and by ``quadsim clean``.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from quadsim._util.files import (
    TEMPORARY,
    check_writable_dir,
    check_writable_file,
    current_umask,
    name_tag,
    process_alive,
    remove_stale,
    temporary_prefix,
)

#: The lock file beside a folder while a command writes it.
LOCK = re.compile(r"\.(?P<name>.+)\.quadsim-lock")


class OutputRefusedError(ValueError):
    """An output path that the command may not write; the message says why and what to do."""


def _describe(mode: int) -> str | None:
    """What a non-regular file is, for a message; None for a regular file."""
    kinds = (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    )
    for test, kind in kinds:
        if test(mode):
            return kind
    return None


def _existing(target: Path, where: str, command: str) -> os.stat_result | None:
    """The status of what stands at ``target`` (None if nothing); a symbolic link refused."""
    try:
        info = os.lstat(target)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(info.st_mode):
        raise OutputRefusedError(
            f"{where}: is a symbolic link; quadsim {command} writes nothing through or over a "
            "link: give the path itself or another name"
        )
    return info


def claim_file(
    path: str | os.PathLike,
    recognise: Callable[[Path], bool],
    *,
    command: str,
    name: str = "--out",
    force: bool = False,
) -> Path:
    """Check, writing nothing, that ``command`` may write the file ``path``; remove the
    temporary files a killed writer of ``path`` left beside it.

    Allowed: an absent path; a regular file that ``recognise`` says a
    ``quadsim command`` wrote; with ``force``, any regular file. Refused:
    a symbolic link (to anything), a device, a FIFO, a socket, a folder, and
    without ``force`` a regular file quadsim did not write.

    Parameters
    ----------
    path : path-like
        The output file.
    recognise : callable
        ``recognise(path) -> bool``: the file is one this command wrote (its marker).
    command : str
        The command, as the message names it (``"schema"``, ``"animate"``).
    name : str
        The option, as the message names it.
    force : bool
        Replace a regular file quadsim did not write.

    Raises
    ------
    OutputRefusedError
        One line naming the option, the path and what to do.
    """
    target = check_writable_file(path, name)
    where = f"{name} {str(target)!r}"
    info = _existing(target, where, command)
    if info is not None:
        kind = _describe(info.st_mode)
        if kind is not None:
            raise OutputRefusedError(f"{where}: is {kind}, not a file quadsim can replace")
        if not force and not recognise(target):
            raise OutputRefusedError(
                f"{where}: exists and is not a file quadsim {command} wrote; choose another "
                "name, or pass --force to replace it"
            )
    # What a writer of this path killed meanwhile left beside it: quadsim's, and stale.
    remove_stale(target.parent, target.name)
    return target


def claim_folder(
    path: str | os.PathLike,
    own: Callable[[Path], bool],
    *,
    command: str,
    name: str = "--out",
) -> Path:
    """Check, writing nothing, that ``command`` may write (replace) the folder ``path``.

    Allowed: an absent or empty folder, or one whose every entry ``own`` says
    a quadsim command wrote there (stale temporary files count as such).
    Anything else is refused: quadsim replaces a folder whole and never
    removes what it did not write.

    Parameters
    ----------
    path : path-like
        The output folder.
    own : callable
        ``own(entry) -> bool`` for an entry of the folder (a file or folder).
    command, name : str
        As the message names them.

    Raises
    ------
    OutputRefusedError
        One line naming the option, the path, the first foreign entry and what to do.
    """
    target = check_writable_dir(path, name)
    where = f"{name} {str(target)!r}"
    info = _existing(target, where, command)
    if info is None:
        return target
    if not stat.S_ISDIR(info.st_mode):
        raise OutputRefusedError(f"{where}: is {_describe(info.st_mode) or 'a file'}, not a folder")
    for entry in sorted(target.iterdir()):
        if _is_lock(entry):
            # The lock of a folder inside (a report or video being written into it): quadsim's,
            # but the folder cannot be replaced while its writer lives.
            holder = lock_holder(entry)
            if holder is not None:
                raise OutputRefusedError(
                    f"{where}: another quadsim command (PID {holder}) is writing "
                    f"{str(target / LOCK.fullmatch(entry.name)['name'])!r}; wait for it to finish"
                )
            continue
        if TEMPORARY.fullmatch(entry.name) or own(entry):
            continue
        kind = "folder" if entry.is_dir() and not entry.is_symlink() else "file"
        raise OutputRefusedError(
            f"{where}: holds the {kind} {entry.name!r}, which quadsim {command} did not write; "
            "a command replaces only a folder it wrote: move it or choose another folder"
        )
    return target


def _lock_path(target: Path) -> Path:
    return target.parent / f".{name_tag(target.name)}.quadsim-lock"


def _is_lock(entry: Path) -> bool:
    return bool(LOCK.fullmatch(entry.name)) and entry.is_file() and not entry.is_symlink()


def lock_holder(path: Path) -> int | None:
    """The PID a lock file names if that process is alive, else None (a stale lock)."""
    try:
        pid = _pid_in(path.read_text(encoding="utf-8"))
    except OSError:
        return None
    return pid if pid is not None and process_alive(pid) else None


def remove_stale_locks(folder: Path) -> list[Path]:
    """Remove the lock files in ``folder`` (not below) whose writer has ended; return them."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in sorted(folder.iterdir()):
            if _is_lock(entry) and lock_holder(entry) is None:
                with contextlib.suppress(OSError):
                    entry.unlink()
                    removed.append(entry)
    return removed


def _pid_in(text: str) -> int | None:
    """The PID a lock file holds (:func:`folder_lock` writes it), or None."""
    try:
        pid = int(text.strip() or 0)
    except ValueError:
        return None
    return pid if pid > 0 else None


def _holder(handle) -> str:
    """Who holds an open lock file, for the message."""
    with contextlib.suppress(OSError):
        handle.seek(0)
        if (pid := _pid_in(handle.read())) is not None:
            return f"PID {pid}"
    return "another process"


@contextlib.contextmanager
def folder_lock(path: str | os.PathLike, *, command: str, name: str = "--out") -> Iterator[Path]:
    """Hold the write lock of the folder ``path`` for this process.

    The lock is ``.<folder>.quadsim-lock`` beside the folder (whose parents
    are made), locked with ``flock`` and holding this process's PID. The
    kernel releases it when the process ends, however it ends, so a lock
    file left by a killed process is free for the next writer.

    Raises
    ------
    OutputRefusedError
        When another process holds it, naming its PID.
    """
    target = Path(path)
    # The folders made for the lock are removed again if the command fails: a refused or
    # failed write leaves no empty folder behind.
    made = [folder for folder in (target.parent, *target.parent.parents) if not folder.exists()]
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = _lock_path(target)
    while True:
        handle = open(lock, "a+", encoding="utf-8")  # noqa: SIM115 (closed below)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(handle)
            handle.close()
            raise OutputRefusedError(
                f"{name} {str(target)!r}: another quadsim command ({holder}) is writing this "
                "folder; wait for it to finish or choose another folder"
            ) from None
        # The holder before us may have removed the file after we opened it: lock anew.
        try:
            same = os.fstat(handle.fileno()).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        handle.close()
    try:
        handle.truncate(0)
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        yield target
    except BaseException:
        _unlock(lock, handle)
        for folder in made:  # deepest first; one that now holds anything stays
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    _unlock(lock, handle)


def _unlock(lock: Path, handle) -> None:
    """Remove the lock file, then release it (removed first, so no one locks a stale inode)."""
    with contextlib.suppress(OSError):
        os.unlink(lock)
    handle.close()


def lock_if_inside(
    folder: str | os.PathLike, target: str | os.PathLike, *, command: str
) -> contextlib.AbstractContextManager:
    """:func:`folder_lock` of ``folder`` when the file ``target`` goes into it (a report or
    video written into the run folder it reads), so that no run replaces the folder under
    the reader; otherwise nothing."""
    folder = Path(folder)
    inside = folder.is_dir() and Path(target).parent.resolve() == folder.resolve()
    return folder_lock(folder, command=command) if inside else contextlib.nullcontext()


@contextlib.contextmanager
def replacing_folder(path: str | os.PathLike) -> Iterator[Path]:
    """A new temporary folder beside ``path``; swapped in for ``path`` when the block ends.

    The block writes every file of the new folder into the yielded path. On
    success the folder at ``path`` (checked by :func:`claim_folder` to hold only
    what quadsim wrote) is moved aside, the new one renamed onto ``path`` and the
    old one removed; if the block raises (an error, a full disk, a signal), the
    temporary folder is removed and ``path`` stays as it was. Call it holding
    :func:`folder_lock`.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(target.parent, target.name)
    new = Path(
        tempfile.mkdtemp(dir=target.parent, prefix=temporary_prefix(target), suffix=".tmpdir")
    )
    try:
        os.chmod(new, 0o777 & ~current_umask())
        yield new
    except BaseException:
        shutil.rmtree(new, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = Path(
            tempfile.mkdtemp(dir=target.parent, prefix=temporary_prefix(target), suffix=".old")
        )
        os.rmdir(old)
        os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException:
        if old is not None:
            os.rename(old, target)
        shutil.rmtree(new, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def file_with_marker(marker: bytes, head: int = 65536) -> Callable[[Path], bool]:
    """A ``recognise`` for :func:`claim_file`: the file's first ``head`` bytes hold ``marker``."""

    def recognise(path: Path) -> bool:
        try:
            with open(path, "rb") as handle:
                return marker in handle.read(head)
        except OSError:
            return False

    return recognise
