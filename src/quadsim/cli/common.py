"""What the command line's parts share: its exit statuses, bounds, marks and usage error."""

from __future__ import annotations

#: Exit status of ``quadsim run`` when the flight stopped early (status not "success").
EXIT_FLIGHT_FAILED = 1
#: Exit status for bad input (as argparse uses).
EXIT_USAGE = 2
#: Exit status of ``quadsim tune`` when the specification is not met.
EXIT_NOT_MET = 2
#: Exit status when interrupted by Ctrl-C (128 + SIGINT); SIGTERM gives 143 and SIGHUP 129.
EXIT_INTERRUPTED = 130
#: Exit status when standard output was closed under the command (Python's own tools' status).
EXIT_BROKEN_PIPE = 1
#: Most worker processes ``quadsim sweep --workers`` starts, per core of the machine: past a
#: few per core they only add start-up time and memory (each holds quadsim and Dask).
WORKERS_PER_CORE = 4
#: Memory one local worker process takes (bytes), checked against what is available.
WORKER_MEMORY = 300 * 1024**2
#: Written into the files ``quadsim schema`` and ``quadsim tune`` write: ``--out`` replaces
#: such a file and no other.
SCHEMA_MARK = "written by quadsim schema"
TUNE_MARK = "quadsim tune"


class UsageError(Exception):
    """Bad command-line input; the message is shown as one line."""
