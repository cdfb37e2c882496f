"""Running the ``quadsim`` command as a user would, for the CLI tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def run_cli(
    *args: str, cwd: Path | None = None, env: dict | None = None
) -> subprocess.CompletedProcess:
    """``python -m quadsim ARGS`` in a child process; its output captured, never raising."""
    return subprocess.run(
        [sys.executable, "-m", "quadsim", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        cwd=cwd,
        timeout=300,
        check=False,
    )


def stderr_lines(completed: subprocess.CompletedProcess) -> list[str]:
    """The child's stderr lines besides the compile notice, which a cold cache prints
    (``quadsim: compiling ... done in N s``) whichever test first flies a variant."""
    return [
        line for line in completed.stderr.splitlines() if not line.startswith("quadsim: compiling ")
    ]
