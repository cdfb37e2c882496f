"""The ``quadsim`` command line: parses, calls the library, prints.

Bad input never produces a traceback: it is one line on stderr and exit
status 2, and nothing is written. ``quadsim run`` exits with status 1 when the
flight itself fails (non-finite state, gimbal lock), after writing what it has.
``quadsim tune`` exits with status 2 when the specification cannot be met,
after printing the best gains found. ``quadsim sweep`` exits with status 130
when interrupted (the chunks written are whole; ``--resume`` continues) and 1
when a chunk cannot be computed. ``quadsim animate`` exits with status 130
when interrupted, leaving no partial video.

SIGTERM and SIGHUP end every command as Ctrl-C does (temporary files
removed, nothing half-written), with exit status 143 and 129 (128 + the
signal). No command replaces a file or folder it did not write
(:mod:`quadsim._util.outputs`); ``--force`` lets one replace a user's regular
file. A closed standard output (``quadsim vehicles | head -1``) ends the
command quietly with status 1, as Python's own command-line tools do.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Sequence

from quadsim._util import signals
from quadsim.cli.commands import COMMANDS
from quadsim.cli.common import (
    EXIT_BROKEN_PIPE,
    EXIT_FLIGHT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NOT_MET,
    EXIT_USAGE,
    WORKERS_PER_CORE,
    UsageError,
)
from quadsim.cli.parser import build_parser

__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_FLIGHT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_NOT_MET",
    "EXIT_USAGE",
    "WORKERS_PER_CORE",
    "UsageError",
    "build_parser",
    "console_main",
    "main",
]


def _quiet_stdout() -> None:
    """Point standard output at the null device: Python flushes it once more at exit, which
    would report the closed pipe again."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``quadsim`` command; return its exit status."""
    parser = build_parser()
    try:
        with signals.interrupts_on_termination():
            args = parser.parse_args(argv)
            status = COMMANDS[args.command](args)
            sys.stdout.flush()
            return status
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except (UsageError, ValueError, OSError) as error:  # after BrokenPipeError, an OSError
        print(f"quadsim: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        status = signals.exit_status()
        by = "" if status == EXIT_INTERRUPTED else f" by {signal.Signals(status - 128).name}"
        print(f"quadsim: interrupted{by}; files already written are complete", file=sys.stderr)
        return status


def console_main() -> None:
    """Entry point of the installed ``quadsim`` script."""
    sys.exit(main())
