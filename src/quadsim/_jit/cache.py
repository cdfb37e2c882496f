"""Where quadsim keeps its compiled machine code, keyed on everything it depends on.

numba's on-disk cache checks only the source file of a cached function, not
the files whose functions it inlined (numba issue 1833): edit an equation in
``dynamics.py`` and every loop that inlines it would go on running the old
machine code. quadsim therefore keeps its cache in a folder named by a
*key*: a hash of every source file of the package, the numba, llvmlite and
Python versions and the processor (name and features) numba compiles for.
Any edit, ``git pull`` or upgrade gives a new key, so compiled code is never
stale; the old folder stays until ``quadsim cache --clear`` removes it.

The folder is, in this order of preference:

1. ``$QUADSIM_CACHE_DIR/<key>`` when that variable is set, then
   ``$NUMBA_CACHE_DIR/<key>`` (numba's own variable) when that one is; an
   empty value counts as unset;
2. ``<package>/__pycache__/numba/<key>`` when the package folder is
   writable (a clone, an editable or a user install);
3. the user's cache folder (``$XDG_CACHE_HOME/quadsim`` or
   ``~/.cache/quadsim`` on Linux, the platform's convention elsewhere);
4. otherwise a temporary folder of this process, removed at exit: every
   run compiles again, and one line of warning says so.

A variable naming a folder that cannot be used (a file, a path below a file,
a folder this user cannot write) is not ignored: one line of warning on
stderr names the variable, its path and why, and the next folder of the list
is used. A warning, not an error, because this module runs when quadsim is
imported (by the command line, a script or a sweep's worker), where an
exception would be a traceback and compiled code can always go somewhere.

``quadsim cache --clear`` (:func:`clear_cache`) removes only key folders
whose marker file is one quadsim wrote for that folder (:func:`marker_key`),
and inside them only the files quadsim and numba write
(:func:`is_compiled_file`); a folder that also holds anything else is kept
with that content. With either variable set it clears only the folders they
name, unless asked for every root.

This module must be imported before any module that compiles with
``cache=True`` (``quadsim/__init__.py`` imports it first): numba picks a
function's cache folder when the function is decorated.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import llvmlite
import llvmlite.binding
import numba
from numba.core import caching
from numba.misc.appdirs import AppDirs

#: The package whose sources key the cache.
PACKAGE = Path(__file__).resolve().parent.parent
#: Environment variable that names the cache's parent folder.
ENV_CACHE_DIR = "QUADSIM_CACHE_DIR"
#: Environment variables that name a cache parent folder, most preferred first.
ENV_VARIABLES = (ENV_CACHE_DIR, "NUMBA_CACHE_DIR")
#: File in each key folder that records what the key was made of; ``clear``
#: removes only folders whose marker quadsim wrote for them (:func:`marker_key`).
MARKER = "quadsim-cache.json"
#: The fields of a marker: the key and what it was made of (:func:`_platform_record`).
MARKER_FIELDS = frozenset(("key", "numba", "llvmlite", "python", "cpu", "cpu_features", "opt"))
#: A key as :func:`cache_key` makes it.
_KEY = re.compile(r"[0-9a-f]{16}")
#: Largest marker read, bytes: quadsim's are about 2 kB; a larger file is not one of them.
_MARKER_MAX_BYTES = 65536
#: Files numba writes in a cache folder, and the lock quadsim adds beside an index:
#: ``<module>.<function>-<line>.py<XY>[abiflags]`` then ``.nbi`` (index), ``.<n>.nbc``
#: (data), ``.nbi.lock`` (:func:`_index_lock`), or either of the first two followed by
#: ``.tmp.<hex>`` (numba writes under that name, then renames).
_COMPILED_FILE = re.compile(
    r"(?P<module>[A-Za-z_]\w*)\.[^/]*-\d+\.py\d+[a-z]*"
    r"\.(?:nbi|nbi\.lock|\d+\.nbc|nbi\.tmp\.[0-9a-f]+|\d+\.nbc\.tmp\.[0-9a-f]+)"
)
#: The temporary name :func:`_write_marker` writes the marker under (``mkstemp``'s 8 characters).
_MARKER_TEMPORARY = re.compile(re.escape(f".{MARKER}.") + r"[a-z0-9_]{8}")
#: A key folder's subfolder for one source folder of the package (:class:`_KeyedLocator`):
#: its path in the package, dots for slashes.
_SUBFOLDER = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*")
#: Key folders kept under the package folder or the user cache: the most recently
#: used ones (by their marker's time), so that editing or upgrading does not fill a disk.
KEEP_VERSIONS = 4


def _sources_digest() -> hashlib._Hash:
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        digest.update(path.relative_to(PACKAGE).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest


def _platform_record() -> dict:
    """What compiled code depends on besides the sources."""
    return {
        "numba": numba.__version__,
        "llvmlite": llvmlite.__version__,
        "python": sys.version,
        "cpu": numba.config.CPU_NAME or llvmlite.binding.get_host_cpu_name(),
        "cpu_features": numba.config.CPU_FEATURES
        or llvmlite.binding.get_host_cpu_features().flatten(),
        "opt": str(numba.config.OPT),
    }


def cache_key() -> str:
    """The key of this installation's compiled code (16 hexadecimal digits)."""
    digest = _sources_digest()
    digest.update(json.dumps(_platform_record(), sort_keys=True).encode())
    return digest.hexdigest()[:16]


def _unusable(root: Path, key: str) -> str | None:
    """Why ``root/key`` cannot hold compiled code, or None when it can.

    The folder is made when absent and a file is created (and removed) in it,
    so the answer is what this process can do, root or not. The reason reads
    after the root's path: ``"<root> is not a folder"``.
    """
    folder = root / key
    if root.exists() and not root.is_dir():
        return "is not a folder"
    if folder.exists() and not folder.is_dir():
        return f"holds a file named {key} where this version's folder goes"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        if root.is_dir():
            return f"is not writable ({error.strerror})"
        return f"cannot be made ({error.strerror})"
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError as error:
        return f"is not writable ({error.strerror})"
    return None


def candidate_roots() -> list[tuple[str, Path]]:
    """The cache's possible parent folders, most preferred first, with where each comes from."""
    roots = []
    for variable in ENV_VARIABLES:
        if os.environ.get(variable):
            roots.append((f"${variable}", Path(os.environ[variable]).expanduser()))
    roots.append(("package folder", PACKAGE / "__pycache__" / "numba"))
    roots.append(("user cache", Path(AppDirs("quadsim", appauthor=False).user_cache_dir)))
    return roots


@dataclass(frozen=True)
class CacheLocation:
    """Where this process keeps compiled code.

    Attributes
    ----------
    path : pathlib.Path
        The key folder.
    source : str
        Which candidate it is: ``"$QUADSIM_CACHE_DIR"``, ``"package folder"``,
        ``"user cache"`` or ``"temporary"`` (not kept after the process).
    key : str
        :func:`cache_key`.
    """

    path: Path
    source: str
    key: str

    @property
    def persistent(self) -> bool:
        """Whether compiled code outlives the process."""
        return self.source != "temporary"


def _named(source: str, root: Path) -> str:
    """A root as a warning names it: ``VARIABLE=path`` for a variable's, else the path."""
    return f"{source[1:]}={root}" if source.startswith("$") else str(root)


def _choose_location() -> tuple[CacheLocation, dict[Path, str]]:
    """The first usable candidate's key folder, and why each root before it was refused.

    Prints one line of warning when a variable's folder was refused or none is usable.
    """
    key = cache_key()
    refused: dict[Path, str] = {}
    said: list[tuple[str, str]] = []  # (source, why it was refused)
    for source, root in candidate_roots():
        reason = _unusable(root, key)
        if reason is None:
            location = CacheLocation(root / key, source, key)
            chosen = [line for where, line in said if where.startswith("$")]
            if chosen:
                # The user chose that folder: say why it is not used rather than ignore it.
                # The package folder's refusal is the designed fallback: no word of it.
                print(
                    f"quadsim: warning: {', '.join(chosen)}; compiled code is kept in "
                    f"{location.path} ({source}) instead",
                    file=sys.stderr,
                )
            return location, refused
        refused[root] = reason
        said.append((source, f"{_named(source, root)} {reason}"))
    folder = Path(tempfile.mkdtemp(prefix=f"quadsim-numba-{key}-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    print(
        f"quadsim: warning: no writable cache folder ({', '.join(line for _, line in said)}); "
        "compiled code is not kept and every run compiles again; set "
        f"{ENV_CACHE_DIR} to a writable folder",
        file=sys.stderr,
    )
    return CacheLocation(folder, "temporary", key), refused


def _write_marker(location: CacheLocation) -> None:
    marker = location.path / MARKER
    if marker.exists():
        with contextlib.suppress(OSError):
            os.utime(marker)  # marks the folder as recently used, for _prune
        return
    record = {"key": location.key, **_platform_record()}
    with contextlib.suppress(OSError):
        # Written under a temporary name and renamed, so a reader never sees half of it.
        fd, tmp = tempfile.mkstemp(dir=location.path, prefix=f".{MARKER}.")
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(record, handle, indent=2)
        os.replace(tmp, marker)


class _KeyedLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba cache locator for the package's functions: the key folder of :data:`LOCATION`.

    Each source folder of the package gets its own subfolder, so functions of
    equal names in two subpackages cannot collide. numba's own check of the
    function's file (its content hash) stays on top of the key.
    """

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        relative = Path(py_file).resolve().parent.relative_to(PACKAGE)
        self._cache_path = str(LOCATION.path / relative.as_posix().replace("/", "."))

    def get_cache_path(self):
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(PACKAGE)
        except (ValueError, OSError):
            return None  # not quadsim's: numba's own locators decide
        return super().from_function(py_func, py_file)


@contextlib.contextmanager
def _index_lock(index_path: str):
    """Hold an exclusive lock on ``<index>.lock`` (POSIX advisory, released on close)."""
    with open(index_path + ".lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


def _install_locked_save() -> None:
    """Serialise numba's cache writes across processes.

    numba's ``IndexDataCacheFile.save`` reads the index, picks the first
    unused data-file number, writes the index and then the data. Two
    processes compiling two signatures of one function at once (two pytest
    workers, two Dask workers) both pick the same number, and one index entry
    then points at the other signature's machine code. Holding a lock around
    the whole save makes each save see the one before it.
    """
    cache_file = caching.IndexDataCacheFile
    if getattr(cache_file.save, "_quadsim_locked", False):
        return
    unlocked = cache_file.save

    def save(self, key, data):
        with _index_lock(self._index_path):
            unlocked(self, key, data)

    save._quadsim_locked = True
    cache_file.save = save


def marker_key(folder: Path) -> str | None:
    """The key of ``folder`` when its marker is one quadsim wrote for it, else None.

    A marker quadsim wrote is a regular file (not a link) of at most
    :data:`_MARKER_MAX_BYTES`, holding a JSON object with exactly the fields
    :data:`MARKER_FIELDS`, all strings, whose key has :func:`cache_key`'s form
    and is the folder's name. A file merely named like the marker (a user's,
    or a forged one) is not enough for quadsim to remove the folder.
    """
    marker = folder / MARKER
    try:
        if folder.is_symlink() or not folder.is_dir():
            return None
        if marker.is_symlink() or not marker.is_file():
            return None
        if marker.stat().st_size > _MARKER_MAX_BYTES:
            return None
        record = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # ValueError: not UTF-8 or not JSON
        return None
    if not isinstance(record, dict) or set(record) != MARKER_FIELDS:
        return None
    if not all(isinstance(value, str) for value in record.values()):
        return None
    key = record["key"]
    if not _KEY.fullmatch(key) or key != folder.name:
        return None
    return key


def is_compiled_file(path: Path) -> bool:
    """Whether ``path`` is a regular file (not a link) named as numba's cache files are.

    numba's index (``.nbi``) and data (``.<n>.nbc``) files, the ``.nbi.lock`` quadsim
    holds while saving, and numba's ``.tmp.<hex>`` files of an interrupted save.
    """
    return (
        _COMPILED_FILE.fullmatch(path.name) is not None and not path.is_symlink() and path.is_file()
    )


@dataclass
class _Removal:
    """What removing key folders did: files removed, bytes freed, what was kept and why."""

    files: int = 0
    freed: int = 0
    kept: list[tuple[Path, list[Path]]] = field(default_factory=list)

    def unlink(self, path: Path) -> bool:
        try:
            size = path.lstat().st_size
            path.unlink()
        except FileNotFoundError:
            return True  # another process removed it first
        except OSError:
            return False
        self.files += 1
        self.freed += size
        return True


def _remove_key_folder(folder: Path, removal: _Removal) -> None:
    """Remove what quadsim and numba wrote in ``folder`` (a key folder, checked by the caller).

    That is the compiled files at its top (the package's top-level modules) and in
    its per-subpackage folders, the marker's temporary files, those subfolders
    once empty, and finally the marker and the folder. Anything else (a user's
    file, a link, a deeper folder) is left where it is, and then so are the
    folder and its marker: it is recorded in ``removal.kept``.
    """
    foreign = []
    try:
        entries = sorted(folder.iterdir())
    except OSError:
        return
    for entry in entries:
        if entry.name == MARKER:
            continue
        if is_compiled_file(entry) or (
            _MARKER_TEMPORARY.fullmatch(entry.name) and not entry.is_symlink() and entry.is_file()
        ):
            if not removal.unlink(entry):
                foreign.append(entry)
        elif _SUBFOLDER.fullmatch(entry.name) and entry.is_dir() and not entry.is_symlink():
            try:
                inner_entries = sorted(entry.iterdir())
            except OSError:
                inner_entries = [entry]
            for inner in inner_entries:
                if not (is_compiled_file(inner) and removal.unlink(inner)):
                    foreign.append(inner)
            with contextlib.suppress(OSError):
                entry.rmdir()  # fails, as it should, when something was kept
        else:
            foreign.append(entry)
    if foreign:
        removal.kept.append((folder, foreign))
        return
    removal.unlink(folder / MARKER)
    with contextlib.suppress(OSError):
        folder.rmdir()


def _prune(location: CacheLocation) -> None:
    """Remove all but the :data:`KEEP_VERSIONS` most recently used key folders beside ours.

    Only under the package folder and the user cache, which quadsim alone
    writes, only folders whose marker quadsim wrote for them
    (:func:`marker_key`), and in them only what quadsim and numba wrote; a
    folder named by the user's environment variable is left to ``quadsim
    cache --clear``.
    """
    if location.source not in ("package folder", "user cache"):
        return
    used = []
    for marker in location.path.parent.glob(f"*/{MARKER}"):
        if marker_key(marker.parent) is None:
            continue
        with contextlib.suppress(OSError):
            used.append((marker.stat().st_mtime, marker.parent))
    used.sort(reverse=True)
    for _, folder in used[KEEP_VERSIONS:]:
        if folder != location.path:
            _remove_key_folder(folder, _Removal())


LOCATION, REFUSED = _choose_location()
_write_marker(LOCATION)
_prune(LOCATION)
if _KeyedLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes.insert(0, _KeyedLocator)
_install_locked_save()


# --- What `quadsim cache` shows and removes ------------------------------------------


def _size(folder: Path) -> int:
    total = 0
    for path in folder.rglob("*"):
        with contextlib.suppress(OSError):
            if path.is_file():
                total += path.stat().st_size
    return total


@dataclass(frozen=True)
class CacheFolder:
    """One key folder quadsim wrote: its path, size (bytes) and whether it is this version's."""

    path: Path
    size: int
    current: bool


def clear_roots(everywhere: bool = False) -> list[tuple[str, Path]]:
    """The roots :func:`clear_cache` clears, with where each comes from.

    The roots named by :data:`ENV_VARIABLES` when either is set (the user chose
    that location; the package folder's and the user cache's code may serve
    other environments), else every candidate; every candidate when ``everywhere``.
    """
    roots = candidate_roots()
    named = [(source, root) for source, root in roots if source.startswith("$")]
    return roots if everywhere or not named else named


def cache_folders(roots: list[tuple[str, Path]] | None = None) -> list[CacheFolder]:
    """Every key folder quadsim wrote under ``roots`` (default the candidate roots).

    A key folder is one whose marker quadsim wrote for it (:func:`marker_key`).
    """
    found = {}
    for _, root in candidate_roots() if roots is None else roots:
        if not root.is_dir():
            continue
        for marker in root.glob(f"*/{MARKER}"):
            folder = marker.parent
            if marker_key(folder) is None:
                continue
            current = folder.name == LOCATION.key
            found[folder.resolve()] = CacheFolder(folder, _size(folder), current)
    return sorted(found.values(), key=lambda f: (not f.current, str(f.path)))


def legacy_files() -> list[Path]:
    """numba cache files of the package's modules left by the in-tree cache of older versions.

    Only files named as numba names them (:func:`is_compiled_file`) in a
    ``__pycache__`` folder beside the module they were compiled from.
    """
    found = []
    for top, folders, _ in os.walk(PACKAGE):  # does not follow links
        if Path(top).name != "__pycache__":
            continue
        folders[:] = []  # the keyed cache below __pycache__/numba is not legacy
        cache = Path(top)
        for path in cache.iterdir():
            match = _COMPILED_FILE.fullmatch(path.name)
            if (
                match
                and is_compiled_file(path)
                and (cache.parent / f"{match['module']}.py").is_file()
            ):
                found.append(path)
    return sorted(found)


@dataclass(frozen=True)
class Cleared:
    """What :func:`clear_cache` did.

    Attributes
    ----------
    files : int
        Files removed.
    freed : int
        Their size, bytes.
    kept : list of (pathlib.Path, list of pathlib.Path)
        Key folders kept because they hold something quadsim did not write, with it.
    roots : list of (str, pathlib.Path)
        The roots cleared (:func:`clear_roots`).
    legacy : bool
        Whether the legacy in-tree files were cleared too (with the package folder).
    """

    files: int
    freed: int
    kept: list
    roots: list
    legacy: bool


def clear_cache(everywhere: bool = False) -> Cleared:
    """Remove the key folders quadsim wrote under :func:`clear_roots` and the legacy files.

    In each folder only what quadsim and numba wrote is removed; a folder that
    holds anything else is kept with it (:attr:`Cleared.kept`). The legacy
    in-tree files go with the package folder's cache. This process's own
    folder is made again, empty, so that it can go on compiling.
    """
    roots = clear_roots(everywhere)
    removal = _Removal()
    for folder in cache_folders(roots):
        _remove_key_folder(folder.path, removal)
    legacy = any(source == "package folder" for source, _ in roots)
    if legacy:
        for path in legacy_files():
            removal.unlink(path)
    with contextlib.suppress(OSError):
        LOCATION.path.mkdir(parents=True, exist_ok=True)
        _write_marker(LOCATION)
    return Cleared(removal.files, removal.freed, removal.kept, roots, legacy)
