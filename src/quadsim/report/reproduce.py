"""Reproduce the seed report: its four figures and six numbers, for either preset.

:func:`reproduce` flies the seed manoeuvre and computes the metrics;
:func:`write_outputs` writes the files; :func:`format_table` renders the
comparison with the published values. The CLI only strings them together.

A flight is measured by :mod:`quadsim.analysis.measure`; the writers of its
figures and metrics (:func:`write_flight_figures`, :func:`write_metrics`) are
shared with ``quadsim run`` (:mod:`quadsim.report.run_outputs`), so a scenario
file of the seed's manoeuvre gives the same files as the reproduction, byte for
byte.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

from quadsim._util.files import atomic_open, json_number, temporary_target
from quadsim.analysis.measure import (
    METRIC_KEYS,
    PresetOutcome,
    measure_channels,
)
from quadsim.io.run_folder import (
    FIGURE_FORMATS,
    METRICS_FILE,
    METRICS_TABLE_FILE,
    OVERVIEW_FILE,
    TRAJECTORY_FILE,
    channel_figure_file,
    write_json,
    write_trajectory,
)
from quadsim.physics.params import PRESET_NAMES, preset
from quadsim.report.figures import CHANNEL_STYLES, channel_figure, overview_figure
from quadsim.report.published import published_step
from quadsim.sim.result import SEED_CSV_COLUMNS, SimulationResult
from quadsim.sim.scenario import CHANNELS, StepScenario

#: Salt of the ids matplotlib gives SVG elements: fixed, so the same figure gives
#: the same file (matplotlib draws a random salt per file otherwise).
SVG_HASH_SALT = "quadsim"


def reproduce_preset(name: str) -> PresetOutcome:
    """Fly the seed manoeuvre with preset ``name`` and measure every channel.

    The seed's own metric (t98, overshoot) uses a unit step; the ``stepinfo``
    metrics are measured from the step at ``StepScenario.seed().step_time``.
    """
    # Imported here so that importing quadsim.report.reproduce does not need the kernel.
    from quadsim.sim.simulation import simulate

    chosen = preset(name)
    scenario = StepScenario.seed()
    result = simulate(chosen, scenario)
    if not result.success:
        raise RuntimeError(f"preset {name!r}: the seed manoeuvre failed: {result.message}")
    return PresetOutcome(chosen, scenario, result, measure_channels(result, scenario))


def reproduce(names: tuple[str, ...]) -> tuple[PresetOutcome, ...]:
    """Reproduce each preset in ``names``, in that order."""
    return tuple(reproduce_preset(name) for name in names)


def metrics_document(outcomes: tuple[PresetOutcome, ...]) -> dict:
    """The content of ``metrics.json``: preset -> channel -> metric -> value."""
    return {
        outcome.preset.name: {
            channel.channel: {k: json_number(v) for k, v in channel.as_dict().items()}
            for channel in outcome.channels
        }
        for outcome in outcomes
    }


def is_own_file(entry: Path, names: set[str]) -> bool:
    """Whether ``entry`` of an output folder is a regular file quadsim wrote there: one of
    the ``names`` its command writes (or such a file's temporary), or a report or video
    written into the folder (recognised by their marks)."""
    from quadsim.report.animation import is_animation_file
    from quadsim.report.html import is_report_file

    if entry.is_symlink() or not entry.is_file():
        return False
    if entry.name in names or temporary_target(entry.name) in names:
        return True
    return is_report_file(entry) or is_animation_file(entry)


def reproduce_folder_entries(folder: str | os.PathLike) -> Callable[[Path], bool]:
    """Which entries of an earlier ``quadsim reproduce --out`` folder it wrote, by name,
    for :func:`quadsim._util.outputs.claim_folder`: the metrics at the top, and
    a folder per preset holding only the files :func:`write_outputs` writes there
    (and a report or video of it)."""
    per_preset = {TRAJECTORY_FILE, OVERVIEW_FILE} | {
        channel_figure_file(style.channel, fmt)
        for style in CHANNEL_STYLES
        for fmt in FIGURE_FORMATS
    }

    def own(entry: Path) -> bool:
        if entry.name in PRESET_NAMES and entry.is_dir() and not entry.is_symlink():
            return all(is_own_file(inside, per_preset) for inside in entry.iterdir())
        return is_own_file(entry, {METRICS_FILE, METRICS_TABLE_FILE})

    return own


def write_outputs(outcomes: tuple[PresetOutcome, ...], out_dir: str | Path) -> list[Path]:
    """Write figures, trajectories and metrics of ``outcomes`` under ``out_dir``.

    Every file is written atomically. Presets are written in parallel, one
    process each up to the number of cores: drawing the figures is most of the
    command's time. Returns the paths written.
    """
    root = Path(out_dir)
    folders = [root / outcome.preset.name for outcome in outcomes]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
    workers = min(len(outcomes), os.cpu_count() or 1)
    if workers > 1:
        # fork: the children start with quadsim and matplotlib already imported.
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            per_preset = list(pool.map(_write_preset_files, outcomes, folders))
    else:
        per_preset = [_write_preset_files(o, f) for o, f in zip(outcomes, folders, strict=True)]
    written = [path for paths in per_preset for path in paths]
    written.extend(write_metrics(outcomes, root))
    return written


def _write_preset_files(outcome: PresetOutcome, folder: Path) -> list[Path]:
    """One preset's figures and trajectory (runs in a worker process)."""
    written = write_flight_figures(outcome.result, folder)
    return [*written, write_trajectory(outcome.result, folder, columns=SEED_CSV_COLUMNS)]


def write_flight_figures(
    result: SimulationResult, folder: str | Path, title: str | None = None
) -> list[Path]:
    """Write the four channel figures (.png, .svg) and ``responses.png`` of a flight.

    Parameters
    ----------
    result : SimulationResult
        The flight drawn.
    folder : path-like
        Existing folder the files go into.
    title : str, optional
        Title of the 2 x 2 overview; default that of
        :func:`quadsim.report.figures.overview_figure`.

    Returns
    -------
    list of Path
        The files written, atomically.
    """
    folder = Path(folder)
    written = []
    for style in CHANNEL_STYLES:
        figure = channel_figure(result, style.channel)
        for fmt in FIGURE_FORMATS:
            path = folder / channel_figure_file(style.channel, fmt)
            written.append(save_figure(figure, path, fmt))
    overview = overview_figure(result)
    if title is not None:
        overview.suptitle(title)
    written.append(save_figure(overview, folder / OVERVIEW_FILE, "png"))
    return written


def write_metrics(outcomes: tuple[PresetOutcome, ...], root: str | Path) -> list[Path]:
    """Write ``metrics.json`` (:func:`metrics_document`) and ``metrics.csv`` into ``root``.

    Returns the two paths; both files are written atomically. A NaN metric is
    ``null`` in the JSON and an empty cell in the CSV.
    """
    root = Path(root)
    json_path = write_json(metrics_document(outcomes), root / METRICS_FILE)
    csv_path = root / METRICS_TABLE_FILE
    with atomic_open(csv_path) as handle:
        handle.write(",".join(("preset", "channel", *METRIC_KEYS)) + "\n")
        for outcome in outcomes:
            for channel in outcome.channels:
                values = channel.as_dict()
                cells = ("" if math.isnan(values[k]) else repr(values[k]) for k in METRIC_KEYS)
                handle.write(",".join((outcome.preset.name, channel.channel, *cells)) + "\n")
    return [json_path, csv_path]


def save_figure(figure, path: str | Path, fmt: str, metadata: dict | None = None) -> Path:
    """Save ``figure`` to ``path`` atomically in format ``fmt``; return the path.

    SVG files carry no date and use fixed element ids, so the same figure
    always gives the same bytes (PNG files already do). ``metadata`` goes to
    ``savefig`` of a PNG or PDF (a mark such as ``{"Software": ...}``).
    """
    path = Path(path)
    if fmt != "svg":
        with atomic_open(path, "wb") as handle:
            figure.savefig(handle, format=fmt, metadata=metadata)
        return path
    # rc_context costs tens of milliseconds a call, so only SVG files pay for it.
    with (
        matplotlib.rc_context({"svg.hashsalt": SVG_HASH_SALT}),
        atomic_open(path, "wb") as handle,
    ):
        figure.savefig(handle, format=fmt, metadata={"Date": None})
    return path


def format_overshoot(value: float) -> str:
    """An overshoot in %, as MATLAB's ``format short`` shows it (2.9683, -1.3728e-05)."""
    if math.isnan(value):
        return "n/a"
    if value == 0.0 or 1e-3 <= abs(value) < 1e3:
        return f"{value:.4f}"
    return f"{value:.4e}"


def format_seconds(value: float) -> str:
    """A time in s to the millisecond, the sample interval of the seed's runs."""
    return "n/a" if math.isnan(value) else f"{value:.3f}"


def format_table(outcomes: tuple[PresetOutcome, ...]) -> str:
    """Published values beside each preset's, one row per channel and metric."""
    names = [outcome.preset.name for outcome in outcomes]
    header = f"{'channel':<9} {'metric':<26} {'published':>11}" + "".join(
        f" {name:>12}" for name in names
    )
    lines = [header, "-" * len(header)]
    for channel in CHANNELS:
        published = published_step(channel)
        outcome_rows = [outcome.channel(channel) for outcome in outcomes]
        overshoot_published = published.overshoot_text
        if published.saved_overshoot_pct is not None:
            overshoot_published = format_overshoot(published.saved_overshoot_pct)
        rows = (
            ("t98 (s)", format_seconds(published.t98),
             [format_seconds(o.seed.t98) for o in outcome_rows]),
            ("overshoot (%)", overshoot_published,
             [format_overshoot(o.seed.overshoot_pct) for o in outcome_rows]),
            ("2% settling time (s)", "-",
             [format_seconds(o.step.settling_time) for o in outcome_rows]),
        )  # fmt: skip
        for metric, published_text, values in rows:
            lines.append(
                f"{channel:<9} {metric:<26} {published_text:>11}"
                + "".join(f" {v:>12}" for v in values)
            )
    lines.append("")
    lines.append(
        "t98: first sample with y >= 0.98 of the step, minus 1 s (the report's 'settling time');"
    )
    lines.append(
        "overshoot: (max y - 1) x 100; published roll/yaw overshoots ('negligible' in the report)"
    )
    lines.append(
        "are the script's saved values; 2% settling time: stepinfo definition, from the step at"
    )
    lines.append("t = 0.999 s.")
    return "\n".join(lines)
