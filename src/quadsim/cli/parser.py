"""The ``quadsim`` command's arguments: :func:`build_parser`, its commands' options and help."""

from __future__ import annotations

import argparse
import textwrap

from quadsim.cli.common import UsageError
from quadsim.control.registry import BUILT_IN
from quadsim.physics.params import PRESET_NAMES
from quadsim.sim import registries
from quadsim.sim.scenario import CHANNELS


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, not usage plus message."""

    def error(self, message: str):
        raise UsageError(message)


class _LineFormatter(argparse.HelpFormatter):
    """Wraps each line of a description or epilog by itself, continuing it under its text,
    so that a list (the controllers) stays a list and a paragraph wraps as usual."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        filled = []
        for line in text.splitlines():
            body = line.lstrip()
            lead = indent + line[: len(line) - len(body)]
            # A list entry "name  summary" continues under its summary.
            gap = body.find("  ")
            start = gap + len(body[gap:]) - len(body[gap:].lstrip()) if gap > 0 else 0
            filled.append(
                textwrap.fill(
                    body, width, initial_indent=lead, subsequent_indent=lead + " " * start
                )
            )
        return "\n".join(filled)


def _choices_help() -> str:
    """The registries' options a scenario file names, one line each with its summary."""
    sections = (
        ("controllers (controller.type in the scenario file)", BUILT_IN),
        ("integrators (simulation.integrator)", registries.INTEGRATORS),
        ("actuator models (actuator.model)", registries.ACTUATORS),
        ("wind models (keys of [wind]; they add up)", registries.DISTURBANCES),
    )
    width = max(len(record.name) for _, records in sections for record in records)
    # The entries line up: the formatter continues each under its summary.
    return "\n\n".join(
        f"{title}:\n" + "\n".join(f"  {r.name:<{width}}  {r.summary}" for r in records)
        for title, records in sections
    )


def _add_force(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace FILE even if quadsim did not write it (a regular file only; never a "
        "device, FIFO, folder or link)",
    )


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
        epilog=_choices_help(),
        formatter_class=_LineFormatter,
    )
    run.add_argument("scenario", metavar="SCENARIO", help="the scenario file (.toml)")
    run.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default out/<name of the run>)"
    )
    run.add_argument(
        "--vehicle",
        metavar="NAME",
        help=(
            "fly the scenario on this vehicle (quadsim vehicles) instead: its parameters, rotors, "
            "drag and PD gains, the other controllers' gains scaled by mass and inertia "
            "(docs/vehicles.md); the run is named <name>-NAME"
        ),
    )
    linearize = commands.add_parser(
        "linearize",
        help="A and B at hover of a scenario's vehicle, and its PD loops' poles",
        description=(
            "Linearise the seed's Euler-angle rigid body (eqs. (16), (19), (24)) at hover of "
            "the scenario's vehicle: print A and B, the open-loop eigenvalues, and each PD "
            "channel's closed-loop poles, damping ratio and natural frequency. Writes nothing."
        ),
    )
    linearize.add_argument("scenario", metavar="SCENARIO", help="the scenario file (.toml)")
    tune = commands.add_parser(
        "tune",
        help="gains of one channel that meet a step-response specification",
        description=(
            "Search the gains of one channel of the scenario's controller, simulating the "
            "scenario's flight, until its step response meets the targets. Exit status 0 if "
            "they are met, 2 if not (the best gains found are printed) or for bad input. "
            "Controllers with gains it searches: "
            + ", ".join(record.name for record in BUILT_IN if record.tunable)
            + "."
        ),
    )
    tune.add_argument("scenario", metavar="SCENARIO", help="the scenario file (.toml)")
    tune.add_argument(
        "--target",
        required=True,
        metavar="SPEC",
        help="comma-separated targets METRIC<=VALUE or METRIC>=VALUE, metrics of stepinfo: "
        "settling_time, rise_time, peak_time (s), overshoot, undershoot (%%), ...; "
        "e.g. 'settling_time<=1.5,overshoot<=5'",
    )
    tune.add_argument(
        "--channel",
        choices=CHANNELS,
        default=None,
        help="channel to tune (default: the one the scenario steps)",
    )
    tune.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="also write the gains and metrics to this JSON file (default: write nothing); "
        "replaces only a file quadsim tune wrote",
    )
    _add_force(tune)
    sweep = commands.add_parser(
        "sweep",
        help="fly many variants of a scenario file: grids and Monte Carlo",
        description=(
            "Fly every variant a sweep spec (docs/sweeps.md) makes of its base scenario, "
            "chunk by chunk, in this process or on a Dask cluster, and write one table row "
            "per flight (flights.parquet), summary.json and summary plots. Exit status 2 "
            "for bad input, 130 when interrupted (--resume continues)."
        ),
    )
    sweep.add_argument("spec", metavar="SPEC", help="the sweep spec (.toml)")
    sweep.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default out/sweeps/<name>)"
    )
    where = sweep.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="fly on a local Dask cluster of N single-threaded worker processes",
    )
    where.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="fly on the Dask cluster of this scheduler, e.g. tcp://host:8786",
    )
    sweep.add_argument(
        "--scheduler-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="seconds within which the --scheduler must answer as a Dask scheduler (default 10)",
    )
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="keep the complete chunks an earlier run of the same spec left in DIR",
    )
    animate = commands.add_parser(
        "animate",
        help="a 3-D animation of a finished run (.mp4 or .gif)",
        description=(
            "Draw a run folder's trajectory.csv headless as a 3-D animation: the vehicle's "
            "arms and rotors at its attitude (enlarged, by the factor the title gives), its "
            "body axes, the trail, the ground grid, a tracking run's reference and waypoints, "
            "and the time. Frame k shows the sample nearest k x speed / fps s after the first; "
            "floor(duration x fps / speed) + 1 frames. .mp4 needs imageio-ffmpeg "
            "(pip install 'quadsim[view]'); .gif needs nothing more. Exit status 2 for bad input."
        ),
    )
    animate.add_argument(
        "run_dir", metavar="RUN_DIR", help="a folder quadsim run (or quadsim reproduce) wrote"
    )
    animate.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="FILE.mp4 or FILE.gif (default RUN_DIR/animation.mp4); replaces only a video "
        "quadsim animate wrote",
    )
    _add_force(animate)
    animate.add_argument(
        "--fps",
        type=int,
        default=30,
        metavar="N",
        help="frames per second of video, 1 to 120 (.gif: to 50; default %(default)s)",
    )
    animate.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="simulated seconds per second of video (default %(default)g)",
    )
    report = commands.add_parser(
        "report",
        help="an interactive HTML report of a run's or a sweep's folder",
        description=(
            "Write one self-contained HTML file (plotly embedded: it opens with no network) "
            "of the folder quadsim run (or quadsim reproduce, per preset) wrote: the 3D path "
            "with play and a time slider, the states, inputs and rotor speeds on one zoomable "
            "time axis, the metrics and the scenario; of a sweep's folder: its summary, "
            "distributions and heatmap. With --overlay, a second run (a simulation and a "
            "flight log, say) drawn over a run's and their differences tabulated. Needs "
            "plotly: pip install 'quadsim[view]'. Exit "
            "status 2 for bad input; nothing is written then."
        ),
    )
    report.add_argument(
        "folder", metavar="DIR", help="a run's folder (trajectory.csv) or a sweep's (summary.json)"
    )
    report.add_argument(
        "--overlay",
        default=None,
        metavar="RUNDIR",
        help="another run's folder (a simulation over a flight log, or any two runs) to draw "
        "dotted over DIR's time series, on DIR's time axis, with a table of the RMS "
        "difference per channel over the span both cover",
    )
    report.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="the HTML file, .html or .htm (default DIR/report.html); replaces only an "
        "earlier report",
    )
    _add_force(report)
    cache = commands.add_parser(
        "cache",
        help="where compiled machine code is kept, and its size",
        description=(
            "Show where quadsim keeps the machine code numba compiled for it (keyed on every "
            "source file, the numba and llvmlite versions and the processor, so it is never "
            "stale) and how much space each version's folder takes."
        ),
    )
    cache.add_argument(
        "--clear",
        action="store_true",
        help=(
            "remove the compiled-code folders quadsim wrote (the next runs compile again); "
            "with QUADSIM_CACHE_DIR or NUMBA_CACHE_DIR set, only those under it; a "
            "folder that also holds files quadsim did not write is kept with them"
        ),
    )
    cache.add_argument(
        "--all",
        action="store_true",
        help="with --clear: every folder shown, also when QUADSIM_CACHE_DIR is set",
    )
    clean = commands.add_parser(
        "clean",
        help="remove the temporary files a killed quadsim left under a folder",
        description=(
            "Remove, under DIR and its folders, the temporary files and folders that a quadsim "
            "command killed while writing left (.NAME.quadsim-PID-XXXXXXXX.tmp and the like, "
            "and .NAME.quadsim-lock, whose process has ended). Nothing else is touched. The "
            "next command writing the same path removes them too."
        ),
    )
    clean.add_argument("folder", metavar="DIR", help="the folder to clean")
    warm = commands.add_parser(
        "warmup",
        help="compile ahead of time the loop variants the examples use",
        description=(
            "Fly a few samples of one small scenario per compiled variant of the time loop, "
            "so that later runs load machine code instead of compiling it (each variant "
            "takes up to about a minute, once). Default: the seed's flight and its batch "
            "(quadsim reproduce, scenarios/seed.toml, sweeps of the seed's model)."
        ),
    )
    warm.add_argument(
        "variants",
        nargs="*",
        metavar="VARIANT",
        help="compile only these (names as --all --list prints them)",
    )
    warm.add_argument(
        "--all",
        action="store_true",
        help="every variant the example scenarios and sweeps use, and the Gymnasium "
        "environments' step where the rl extra is installed (each compiles once, 10-40 s)",
    )
    warm.add_argument(
        "--list", action="store_true", help="list the variants without compiling anything"
    )
    vehicles = commands.add_parser(
        "vehicles",
        help="the vehicle library: list it, or every value of one vehicle with its source",
        description=(
            "Without NAME: every vehicle a scenario can fly ([vehicle] preset = NAME), with the "
            "hover speed, hover thrust per rotor and thrust-to-weight ratio quadsim computes. "
            "With NAME: each of its values, what its source publishes and the conversion."
        ),
    )
    vehicles.add_argument("name", nargs="?", metavar="NAME", help="one vehicle")
    vehicles.add_argument(
        "--file", default=None, metavar="FILE.toml",
        help="a vehicle file of the library's format (one quadsim identify wrote), not NAME",
    )  # fmt: skip
    schema = commands.add_parser(
        "schema",
        help="write the JSON Schema of scenario files, for editors",
        description=(
            "Write the scenario files' schema as a JSON Schema (draft 2020-12), for an editor "
            "that checks and completes TOML against one (taplo, VS Code's Even Better TOML): "
            "every table and key with its description, unit, default, choices and range. "
            "With --markdown, the key tables of docs/scenarios.md instead; with --sweep, the "
            "sweep spec's (docs/sweeps.md)."
        ),
    )
    schema.add_argument(
        "--out",
        metavar="FILE",
        help="write to FILE (default: standard output); replaces only a file quadsim schema wrote",
    )
    _add_force(schema)
    schema.add_argument(
        "--markdown",
        action="store_true",
        help="the key tables of docs/scenarios.md (Markdown) instead of the JSON Schema",
    )
    schema.add_argument(
        "--sweep",
        action="store_true",
        help="the sweep spec's keys (docs/sweeps.md) instead of the scenario file's",
    )
    allan = commands.add_parser(
        "allan",
        help="Allan deviation of a sensor record, its noise terms as a sensor table's TOML",
        description=(
            "Compute the overlapping Allan deviation of one column of a record at rest (a "
            "gyroscope's rate, an accelerometer's specific force) and fit white noise, bias "
            "instability and random walk, each where its slope holds (docs/sensors.md); print "
            "them and the TOML lines a sensor table takes (noise_density, bias_instability, "
            "random_walk, SI units). Exit status 2 for bad input."
        ),
    )
    allan.add_argument(
        "record",
        metavar="FILE",
        help="a CSV file with a header row and a time column t (s) at a uniform rate, or a "
        "run folder (its trajectory.csv)",
    )
    allan.add_argument("--column", required=True, metavar="NAME", help="the column to analyse")
    allan.add_argument(
        "--unit",
        default="u",
        metavar="UNIT",
        help="the column's unit, for the printout and the figure (rad/s, m/s^2; default u)",
    )
    allan.add_argument(
        "--out",
        default=None,
        metavar="FIG.png",
        help="also draw the deviation with the fitted lines into this PNG file; replaces only "
        "a figure quadsim allan wrote",
    )
    _add_force(allan)
    log = commands.add_parser(
        "log",
        help="turn a flight log (PX4 ULog) into a run folder",
        description=(
            "Read a PX4 ULog (pyulog: pip install 'quadsim[logs]'), or a table (CSV, Parquet) "
            "with a TOML column map (--map), and write a run folder of "
            "quadsim's format: the measured state (trajectory.csv), the sensors' readings "
            "(sensors.csv), the motors' commands and setpoints (inputs.csv), all in quadsim's "
            "frames and resampled to one clock without extrapolation, gaps kept as gaps; the "
            "log's hardware, parameters and topics in run.json (docs/flight-logs.md). "
            "quadsim report and quadsim animate read it as a simulated flight's. Exit status "
            "2 for bad input."
        ),
    )
    log.add_argument("log", metavar="FILE", help="the ULog (.ulg), or a table (.csv, .parquet)")
    log.add_argument(
        "--map", default=None, metavar="MAP.toml",
        help="for a table: which of its columns are which of quadsim's (docs/flight-logs.md)",
    )  # fmt: skip
    log.add_argument(
        "--out", required=True, metavar="DIR",
        help="the run folder to write; replaces only a folder quadsim wrote",
    )  # fmt: skip
    log.add_argument(
        "--rate", type=float, default=None, metavar="HZ",
        help="the common clock's rate (default: the fastest series', the IMU's on PX4)",
    )  # fmt: skip
    identify = commands.add_parser(
        "identify",
        help="fit a vehicle file to a flight log",
        description=(
            "Fit what a flight log determines of a vehicle (the thrust and its curve, the roll, "
            "pitch and yaw effectiveness, the linear drag, the motors' lag where the log is "
            "fast enough) by least squares on the first 70 %% of its airborne samples, write "
            "the vehicle file (each value citing the log or, where the log cannot determine "
            "it, the base vehicle, saying why), and replay the model on the other 30 %% with "
            "the base vehicle and the fitted one: the prediction error by horizon "
            "(docs/flight-logs.md). Exit status 2 for bad input."
        ),
    )
    identify.add_argument(
        "log", metavar="LOG", help="a run folder of quadsim log, or a PX4 ULog (.ulg)"
    )
    identify.add_argument(
        "--vehicle", required=True, metavar="NAME|FILE",
        help="the vehicle to start from: a library vehicle (quadsim vehicles) or a vehicle file",
    )  # fmt: skip
    identify.add_argument(
        "--out", required=True, metavar="FILE.toml",
        help="the vehicle file to write; replaces only one quadsim identify wrote",
    )  # fmt: skip
    identify.add_argument(
        "--mass", type=float, default=None, metavar="KG",
        help="the vehicle's mass (default the base vehicle's): the thrust is fitted from it",
    )  # fmt: skip
    identify.add_argument(
        "--figure", default=None, metavar="FILE.png",
        help="also draw the replay error by horizon, before and after, into this figure",
    )  # fmt: skip
    return parser
