"""The ``quadsim`` command line: parses, calls the library, prints.

Bad input never produces a traceback: it is one line on stderr and exit
status 2, and nothing is written. ``quadsim run`` exits with status 1 when the
flight itself fails (non-finite state, gimbal lock), after writing what it has.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from .files import check_writable_dir
from .params import PRESET_NAMES

#: Exit status of ``quadsim run`` when the flight stopped early (status not "success").
EXIT_FLIGHT_FAILED = 1
#: Exit status for bad input (as argparse uses).
EXIT_USAGE = 2
#: Exit status when interrupted by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130


class UsageError(Exception):
    """Bad command-line input; the message is shown as one line."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, not usage plus message."""

    def error(self, message: str):
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``quadsim`` command."""
    parser = _Parser(prog="quadsim", description="Modelling and simulation of quadcopters.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True
    reproduce = commands.add_parser(
        "reproduce",
        help="reproduce the seed report's figures and numbers",
        description=(
            "Fly the seed report's manoeuvre and write its four figures, the trajectory "
            "and the metrics; print them beside the published values."
        ),
    )
    reproduce.add_argument(
        "--preset",
        choices=(*PRESET_NAMES, "all"),
        default="all",
        help="which configuration to fly: 'script' (what produced the published numbers), "
        "'report' (the equations as printed) or 'all' (default)",
    )
    reproduce.add_argument(
        "--out", default="out/reproduce", metavar="DIR", help="output folder (default %(default)s)"
    )
    run = commands.add_parser(
        "run",
        help="fly the flight a scenario file describes",
        description=(
            "Fly the flight described by a TOML scenario file (docs/scenarios.md) and write "
            "trajectory.csv, run.json, in closed loop metrics.json and metrics.csv, and the "
            "figures. Exit status 1 if the flight stops early, 2 for a bad file."
        ),
    )
    run.add_argument("scenario", metavar="SCENARIO", help="the scenario file (.toml)")
    run.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default out/<name of the run>)"
    )
    return parser


def _run_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import format_table, reproduce, write_outputs

    out_dir = check_writable_dir(args.out, "--out")
    names = PRESET_NAMES if args.preset == "all" else (args.preset,)
    start = time.perf_counter()
    outcomes = reproduce(names)
    written = write_outputs(outcomes, out_dir)
    print(format_table(outcomes))
    for outcome in outcomes:
        print(f"{outcome.preset.name}: {outcome.result.message}")
    elapsed = time.perf_counter() - start
    print(f"wrote {len(written)} files under {out_dir} in {elapsed:.2f} s")
    return 0


def _run_scenario(args: argparse.Namespace) -> int:
    from .scenario_file import RUN_OUTPUT_ROOT, fly, format_run_summary, load_scenario, write_run

    # Both checks come before the flight: a bad file or folder writes nothing.
    spec = load_scenario(args.scenario)
    out = args.out if args.out is not None else Path(RUN_OUTPUT_ROOT) / spec.name
    out_dir = check_writable_dir(out, "--out")
    start = time.perf_counter()
    outcome = fly(spec)
    written = write_run(outcome, out_dir, source=args.scenario)
    print(format_run_summary(outcome))
    elapsed = time.perf_counter() - start
    print(f"wrote {len(written)} files under {out_dir} in {elapsed:.2f} s")
    if not outcome.result.success:
        print(
            f"quadsim: flight stopped early ({outcome.result.status}): {outcome.result.message}",
            file=sys.stderr,
        )
        return EXIT_FLIGHT_FAILED
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``quadsim`` command; return its exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "reproduce":
            return _run_reproduce(args)
        if args.command == "run":
            return _run_scenario(args)
        raise UsageError(f"unknown command {args.command!r}")  # pragma: no cover
    except (UsageError, ValueError) as error:
        print(f"quadsim: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:
        print(f"quadsim: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("quadsim: interrupted; files already written are complete", file=sys.stderr)
        return EXIT_INTERRUPTED


def console_main() -> None:
    """Entry point of the installed ``quadsim`` script."""
    sys.exit(main())
