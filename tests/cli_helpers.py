"""Running the ``quadsim`` command as a user would, for the CLI tests."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

from quadsim import cli


def run_cli(
    *args: str, cwd: Path | None = None, env: dict | None = None, child: bool = False
) -> subprocess.CompletedProcess:
    """``quadsim ARGS``, its exit status and output captured, never raising.

    The command runs in this process (:func:`quadsim.cli.main`, all that ``python -m
    quadsim`` and the installed script call) with its standard streams captured: a child
    process for each call spent 1.5-2.5 s importing and loading compiled code, most of
    ``make test``'s time once the kernels were compiled. A child (``python -m quadsim``)
    runs it instead when ``child`` is set or ``env`` is given: variables such as the
    cache folder's are read when quadsim is imported. The tests of the entry point
    itself, of signals and of concurrent runs start their children themselves.
    """
    if child or env is not None:
        return subprocess.run(
            [sys.executable, "-m", "quadsim", *args],
            capture_output=True,
            text=True,
            env={**os.environ, **(env or {})},
            cwd=cwd,
            timeout=300,
            check=False,
        )
    # Byte buffers under the text streams: a command may write bytes to sys.stdout.buffer.
    stdout = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    stderr = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    here = os.getcwd()
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            if cwd is not None:
                os.chdir(cwd)
            try:
                status = cli.main([str(arg) for arg in args])
            except SystemExit as stop:  # argparse: --help, or a usage error (2)
                status = stop.code if isinstance(stop.code, int) else 1
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["quadsim", *args], status, _text(stdout), _text(stderr))


def _text(stream: io.TextIOWrapper) -> str:
    """What the stream took, its line ends read as a child's ``text=True`` output is."""
    stream.flush()
    return stream.buffer.getvalue().decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")


def stderr_lines(completed: subprocess.CompletedProcess) -> list[str]:
    """The command's stderr lines besides the compile notice, which a cold cache prints
    (``quadsim: compiling ... done in N s``) whichever test first flies a variant."""
    return [
        line for line in completed.stderr.splitlines() if not line.startswith("quadsim: compiling ")
    ]
