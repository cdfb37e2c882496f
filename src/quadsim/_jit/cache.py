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

1. ``$QUADSIM_CACHE_DIR/<key>`` when that variable is set (then also
   ``$NUMBA_CACHE_DIR/<key>``, numba's own variable);
2. ``<package>/__pycache__/numba/<key>`` when the package folder is
   writable (a clone, an editable or a user install);
3. the user's cache folder (``$XDG_CACHE_HOME/quadsim`` or
   ``~/.cache/quadsim`` on Linux, the platform's convention elsewhere);
4. otherwise a temporary folder of this process, removed at exit: every
   run compiles again, and one line of warning says so.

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
import shutil
import sys
import tempfile
from dataclasses import dataclass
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
#: File in each key folder that records what the key was made of; ``clear``
#: removes only folders that hold it, so it never deletes what quadsim did not write.
MARKER = "quadsim-cache.json"
#: Key folders kept under the package folder or the user cache: the most recently
#: used ones (by their marker's time), so that editing or upgrading does not fill a disk.
KEEP_VERSIONS = 4
#: Suffixes of numba's cache files, which its in-tree locator left in the package's
#: ``__pycache__`` folders before quadsim kept a keyed cache.
_LEGACY_SUFFIXES = (".nbi", ".nbc")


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


def _writable(folder: Path) -> bool:
    """Whether ``folder`` exists or can be made, and a file can be created in it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def candidate_roots() -> list[tuple[str, Path]]:
    """The cache's possible parent folders, most preferred first, with where each comes from."""
    roots = []
    for variable in (ENV_CACHE_DIR, "NUMBA_CACHE_DIR"):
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


def _choose_location() -> CacheLocation:
    key = cache_key()
    refused = []
    for source, root in candidate_roots():
        if _writable(root / key):
            return CacheLocation(root / key, source, key)
        refused.append(str(root))
    folder = Path(tempfile.mkdtemp(prefix=f"quadsim-numba-{key}-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    print(
        f"quadsim: warning: no writable cache folder ({', '.join(refused)}); compiled code "
        f"is not kept and every run compiles again; set {ENV_CACHE_DIR} to a writable folder",
        file=sys.stderr,
    )
    return CacheLocation(folder, "temporary", key)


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


def _prune(location: CacheLocation) -> None:
    """Remove all but the :data:`KEEP_VERSIONS` most recently used key folders beside ours.

    Only under the package folder and the user cache, which quadsim alone
    writes, and only folders holding :data:`MARKER`; a folder named by the
    user's environment variable is left to ``quadsim cache --clear``.
    """
    if location.source not in ("package folder", "user cache"):
        return
    used = []
    for marker in location.path.parent.glob(f"*/{MARKER}"):
        with contextlib.suppress(OSError):
            used.append((marker.stat().st_mtime, marker.parent))
    used.sort(reverse=True)
    for _, folder in used[KEEP_VERSIONS:]:
        if folder != location.path:
            shutil.rmtree(folder, ignore_errors=True)


LOCATION = _choose_location()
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


def cache_folders() -> list[CacheFolder]:
    """Every key folder quadsim wrote under the candidate roots (marked by :data:`MARKER`)."""
    found = {}
    for _, root in candidate_roots():
        if not root.is_dir():
            continue
        for marker in root.glob(f"*/{MARKER}"):
            folder = marker.parent
            current = folder.name == LOCATION.key
            found[folder.resolve()] = CacheFolder(folder, _size(folder), current)
    return sorted(found.values(), key=lambda f: (not f.current, str(f.path)))


def legacy_files() -> list[Path]:
    """numba cache files of the package's modules left by the in-tree cache of older versions."""
    return sorted(
        path
        for path in PACKAGE.rglob("__pycache__/*")
        if path.suffix in _LEGACY_SUFFIXES and path.is_file()
    )


def clear_cache() -> tuple[int, int]:
    """Remove every key folder quadsim wrote and the legacy cache files.

    This process's own folder is made again, empty, so that it can go on
    compiling. Returns (files removed, bytes freed).
    """
    files = freed = 0
    for folder in cache_folders():
        for path in folder.path.rglob("*"):
            with contextlib.suppress(OSError):
                if path.is_file():
                    files += 1
                    freed += path.stat().st_size
        shutil.rmtree(folder.path, ignore_errors=True)
    for path in legacy_files():
        with contextlib.suppress(OSError):
            size = path.stat().st_size
            path.unlink()
            files += 1
            freed += size
    with contextlib.suppress(OSError):
        LOCATION.path.mkdir(parents=True, exist_ok=True)
        _write_marker(LOCATION)
    return files, freed
