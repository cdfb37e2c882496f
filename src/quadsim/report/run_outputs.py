"""What ``quadsim run`` writes (:func:`write_run`) and prints (:func:`format_run_summary`).

The figures and metrics of a closed-loop flight come from the same functions as
``quadsim reproduce``'s (:mod:`quadsim.report.reproduce`), so the seed's
manoeuvre gives the same files; the run folder's format (its files' names,
``trajectory.csv`` and ``run.json``) is :mod:`quadsim.io.run_folder`'s.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

from quadsim._jit import layout
from quadsim.analysis.measure import RunOutcome
from quadsim.io.run_folder import (
    ESTIMATE_FIGURE_FILE,
    METRICS_FILE,
    OVERVIEW_FILE,
    SENSORS_FIGURE_FILE,
    listed_files,
    tracking_document,
    write_estimate,
    write_json,
    write_run_file,
    write_sensors,
    write_trajectory,
)
from quadsim.report.estimate_figure import estimate_figure
from quadsim.report.figures import flight_figure
from quadsim.report.reproduce import (
    format_overshoot,
    format_seconds,
    is_own_file,
    save_figure,
    write_flight_figures,
    write_metrics,
)
from quadsim.report.sensor_figure import sensor_figure
from quadsim.sim.run_spec import RunSpec


def run_folder_entries(folder: str | os.PathLike) -> Callable[[Path], bool]:
    """Which entries of an earlier run folder quadsim wrote, for
    :func:`quadsim._util.outputs.claim_folder`.

    Those that the folder's ``run.json`` lists (and ``run.json`` itself) as
    regular files (:func:`quadsim.io.run_folder.listed_files`), a report
    (:func:`quadsim.report.html.is_report_file`) and a video
    (:func:`quadsim.report.animation.is_animation_file`) of it. A folder without
    a readable ``run.json`` has none: only an empty one may be written.
    """
    listed = listed_files(folder)
    return lambda entry: is_own_file(entry, listed)


def overview_title(spec: RunSpec) -> str:
    """Title of ``responses.png``; for the seed's file that of ``quadsim reproduce``."""
    if spec.closed_loop:
        return f"quadsim: {spec.name} manoeuvre, preset '{spec.preset.name}'"
    return f"quadsim: {spec.name}, open loop, preset '{spec.preset.name}'"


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
    written = [write_trajectory(result, root)]
    if result.sensors is not None:
        written.append(write_sensors(result, root))
    if result.estimate is not None:
        written.append(write_estimate(result, root))
    closed = outcome.preset_outcome
    if closed is not None:
        written.extend(write_metrics((closed,), root))
    if outcome.tracking is not None:
        document = {spec.name: {"tracking": tracking_document(outcome.tracking)}}
        written.append(write_json(document, root / METRICS_FILE))
    if spec.figures and closed is not None:
        written.extend(write_flight_figures(result, root, title=overview_title(spec)))
    elif spec.figures:
        figure = flight_figure(result, overview_title(spec))
        written.append(save_figure(figure, root / OVERVIEW_FILE, "png"))
    if spec.figures and result.sensors is not None:
        figure = sensor_figure(result, f"{spec.name}: the onboard sensors")
        written.append(save_figure(figure, root / SENSORS_FIGURE_FILE, "png"))
    if spec.figures and result.estimate is not None:
        figure = estimate_figure(result, f"{spec.name}: the estimate against the truth")
        written.append(save_figure(figure, root / ESTIMATE_FIGURE_FILE, "png"))
    written.append(write_run_file(outcome, root, source, [path.name for path in written]))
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
    if outcome.estimation is not None:
        est = outcome.estimation
        parts = [] if math.isnan(est.position_rms) else [
            f"position rms {est.position_rms:.3g} m", f"velocity rms {est.velocity_rms:.3g} m/s"
        ]  # fmt: skip
        parts.append(f"attitude rms {est.attitude_rms:.3g} rad")
        line = "estimation error: " + ", ".join(parts)
        if est.nees_dimension:
            line += (
                f"; NEES mean {est.nees_mean:.3g} of {est.nees_dimension} errors "
                f"({100 * est.inside:.0f} % of samples in its 95 % band "
                f"[{est.nees_band[0]:.3g}, {est.nees_band[1]:.3g}])"
            )
        lines.append(line)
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
