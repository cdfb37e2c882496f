"""What ``quadsim run`` writes (:func:`write_run`) and prints (:func:`format_run_summary`).

The figures and metrics of a closed-loop flight come from the same functions as
``quadsim reproduce``'s (:mod:`quadsim.report.reproduce`), so the seed's
manoeuvre gives the same files.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

from quadsim._jit import layout
from quadsim._util.files import atomic_open, json_number
from quadsim.analysis.measure import RunOutcome
from quadsim.report.figures import flight_figure
from quadsim.report.reproduce import (
    format_overshoot,
    format_seconds,
    is_own_file,
    save_figure,
    write_flight_figures,
    write_metrics,
)
from quadsim.sim.result import QUATERNION_NAMES
from quadsim.sim.run_spec import RunSpec

#: Folder under which ``quadsim run`` writes ``<name>/`` when no ``--out`` is given.
RUN_OUTPUT_ROOT = "out"
TRAJECTORY_FILE = "trajectory.csv"
RUN_FILE = "run.json"
OVERVIEW_FILE = "responses.png"


def run_folder_entries(folder: str | os.PathLike) -> Callable[[Path], bool]:
    """Which entries of an earlier run folder quadsim wrote, for
    :func:`quadsim._util.outputs.claim_folder`.

    Those that the folder's ``run.json`` lists (and ``run.json`` itself) as
    regular files, a report (:func:`quadsim.report.html.is_report_file`) and a
    video (:func:`quadsim.report.animation.is_animation_file`) of it. A folder
    without a readable ``run.json`` has none: only an empty one may be written.
    """
    root = Path(folder)
    listed: set[str] = set()
    manifest = root / RUN_FILE
    if manifest.is_file() and not manifest.is_symlink():
        try:
            files = json.loads(manifest.read_text(encoding="utf-8"))["files"]
            listed = {RUN_FILE, *(name for name in files if isinstance(name, str))}
        except (OSError, ValueError, KeyError, TypeError):
            listed = set()

    return lambda entry: is_own_file(entry, listed)


def overview_title(spec: RunSpec) -> str:
    """Title of ``responses.png``; for the seed's file that of ``quadsim reproduce``."""
    if spec.closed_loop:
        return f"quadsim: {spec.name} manoeuvre, preset '{spec.preset.name}'"
    return f"quadsim: {spec.name}, open loop, preset '{spec.preset.name}'"


def tracking_document(tracking) -> dict:
    """Tracking metrics as JSON: RMS, maximum and final position error (m), RMS per axis."""
    return {
        "rms": json_number(float(tracking.rms)),
        "max": json_number(float(tracking.max)),
        "final": json_number(float(tracking.final)),
        "rms_axis": [json_number(float(v)) for v in tracking.rms_axis],
    }


def waypoints_document(trajectory) -> dict | None:
    """A trajectory's timed waypoints as JSON, ``{"times": [s], "points": [[x, y, z] m]}``;
    None for a trajectory without waypoints (hover, circle, figure-eight) or none at all."""
    points = getattr(trajectory, "points", None)
    times = getattr(trajectory, "times", None)
    if points is None or times is None:
        return None
    return {
        "times": [float(t) for t in times],
        "points": [[float(v) for v in point] for point in points],
    }


def run_document(outcome: RunOutcome, source: str | None, files: list[str]) -> dict:
    """The content of ``run.json``: what was flown and how the flight ended.

    Keys are documented in ``docs/scenarios.md``; a value that does not exist
    (e.g. the time of the first saturated sample when none was) is null.
    """
    spec, result = outcome.spec, outcome.result
    saturation = result.saturation
    final_state = None
    if result.t.size:
        names = (*layout.STATE_NAMES, *QUATERNION_NAMES)
        values = (*result.states[-1], *result.quaternion[-1])
        final_state = {name: json_number(float(v)) for name, v in zip(names, values, strict=True)}
    return {
        "name": spec.name,
        "description": spec.description,
        "scenario_file": source,
        "preset": spec.preset.name,
        "controller": spec.options.controller,
        "attitude": spec.options.attitude,
        "integrator": spec.options.integrator,
        # The vehicle's geometry, for drawing it (quadsim animate).
        "frame": spec.options.frame,
        "arm_length": spec.preset.vehicle.arm_length,
        "status": result.status,
        "message": result.message,
        "samples": int(result.t.size),
        "record_every": spec.record_every,
        "final_time": json_number(float(result.t[-1])) if result.t.size else None,
        "saturation": {
            "samples": saturation.samples,
            "duration": saturation.duration,
            "first_time": json_number(saturation.first_time),
            "intervals": saturation.intervals,
        },
        "negative_rotor_speed_requests": [
            {"motor": m.motor, "samples": m.samples, "first_time": m.first_time}
            for m in result.motor_infeasibility
        ],
        "final_state": final_state,
        "touchdown": None
        if result.touchdown is None
        else {"time": result.touchdown[0], "speed": result.touchdown[1]},
        "tracking": None if outcome.tracking is None else tracking_document(outcome.tracking),
        "waypoints": waypoints_document(spec.options.trajectory),
        "files": files,
    }


def write_run(outcome: RunOutcome, out_dir: str | os.PathLike, source: str | None = None):
    """Write the files of ``quadsim run`` into ``out_dir``, each atomically.

    ``trajectory.csv`` (every column), in closed loop ``metrics.json`` and
    ``metrics.csv`` (those of ``quadsim reproduce`` for this one preset), the
    figures unless the file turned them off, and ``run.json`` last.

    Parameters
    ----------
    outcome : RunOutcome
        The flown run (:func:`fly`).
    out_dir : path-like
        Folder, created if needed.
    source : str, optional
        The scenario file, recorded in ``run.json``.

    Returns
    -------
    list of Path
        The files written.
    """
    spec, result = outcome.spec, outcome.result
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    written = [root / TRAJECTORY_FILE]
    result.to_csv(written[0])
    closed = outcome.preset_outcome
    if closed is not None:
        written.extend(write_metrics((closed,), root))
    if outcome.tracking is not None:
        metrics_path = root / "metrics.json"
        with atomic_open(metrics_path) as handle:
            json.dump(
                {spec.name: {"tracking": tracking_document(outcome.tracking)}}, handle, indent=2
            )
            handle.write("\n")
        written.append(metrics_path)
    if spec.figures and closed is not None:
        written.extend(write_flight_figures(result, root, title=overview_title(spec)))
    elif spec.figures:
        figure = flight_figure(result, overview_title(spec))
        written.append(save_figure(figure, root / OVERVIEW_FILE, "png"))
    run_path = root / RUN_FILE
    document = run_document(outcome, source, [path.name for path in written])
    with atomic_open(run_path) as handle:
        json.dump(document, handle, indent=2)
        handle.write("\n")
    written.append(run_path)
    return written


def format_run_summary(outcome: RunOutcome) -> str:
    """What ``quadsim run`` prints: the metrics per channel (or the final state), the status."""
    spec, result = outcome.spec, outcome.result
    options = spec.options
    lines = [
        f"{spec.name}: preset '{spec.preset.name}', controller {options.controller}, "
        f"{options.attitude} body, {options.integrator} integrator, dt = {spec.scenario.dt:g} s",
    ]
    if spec.closed_loop:
        header = (
            f"{'channel':<9} {'step':>9} {'t98 (s)':>9} {'overshoot (%)':>14} "
            f"{'rise time (s)':>14} {'2% settling time (s)':>21}"
        )
        lines += [header, "-" * len(header)]
        units = ("m", "rad", "rad", "rad")
        for channel, amplitude, unit in zip(
            outcome.channels, spec.scenario.amplitudes, units, strict=True
        ):
            step = f"{amplitude:g} {unit}" if amplitude else "-"
            lines.append(
                f"{channel.channel:<9} {step:>9} {format_seconds(channel.seed.t98):>9} "
                f"{format_overshoot(channel.seed.overshoot_pct):>14} "
                f"{format_seconds(channel.step.rise_time):>14} "
                f"{format_seconds(channel.step.settling_time):>21}"
            )
    elif outcome.tracking is not None:
        track = outcome.tracking
        lines.append(
            f"tracking error: rms {track.rms:.4g} m, max {track.max:.4g} m, "
            f"final {track.final:.4g} m"
        )
    if not spec.closed_loop and result.t.size:
        final = result.states[-1]
        lines.append(f"final state at t = {result.t[-1]:.6g} s:")
        groups = (
            ("position (m)", ("x", "y", "z")),
            ("velocity (m/s)", ("vx", "vy", "vz")),
            ("Euler angles (rad)", ("phi", "theta", "psi")),
            ("body rates (rad/s)", ("p", "q", "r")),
        )
        for label, names in groups:
            cells = "".join(f"  {n} = {final[layout.STATE_NAMES.index(n)]:>11.6g}" for n in names)
            lines.append(f"  {label:<20}{cells}")
    lines.append(f"status: {result.status}: {result.message}")
    return "\n".join(lines)
