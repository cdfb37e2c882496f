"""Test-session set-up: compiled code cached per version of the sources.

numba invalidates a cached function only when its own file changes, not when a
function it inlines from another file does. The tests therefore keep their
compiled code in a folder named by a hash of every source file, so an edit
anywhere in the package can never be tested against stale machine code. This
must run before numba is imported, which conftest.py does.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_SOURCES = Path(__file__).resolve().parents[1] / "src" / "quadsim"


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for path in sorted(_SOURCES.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


os.environ.setdefault(
    "NUMBA_CACHE_DIR", str(_SOURCES.parents[1] / ".numba-cache" / _sources_digest())
)
