"""Reproduce the seed report: its four figures and six numbers, for either preset.

:func:`reproduce` flies the seed manoeuvre and computes the metrics;
:func:`write_outputs` writes the files; :func:`format_table` renders the
comparison with the published values. The CLI only strings them together.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from .files import atomic_open
from .metrics import SeedMetrics, StepMetrics, seed_metrics, step_metrics
from .params import Preset, preset
from .plots import CHANNEL_STYLES, channel_figure, overview_figure
from .published import published_step
from .result import SEED_CSV_COLUMNS, SimulationResult
from .scenario import CHANNEL_STATE_INDEX, CHANNELS, StepScenario

#: Keys of each channel's entry in ``metrics.json``, in column order of ``metrics.csv``.
METRIC_KEYS = (
    "t98",
    "overshoot_pct",
    "rise_time",
    "settling_time",
    "peak",
    "peak_time",
    "steady_state",
)
#: Formats the figures are written in.
FIGURE_FORMATS = ("png", "svg")


@dataclass(frozen=True)
class ChannelOutcome:
    """Metrics of one channel of one reproduced flight."""

    channel: str
    seed: SeedMetrics
    step: StepMetrics

    def as_dict(self) -> dict[str, float]:
        """The :data:`METRIC_KEYS` of this channel."""
        values = {**self.seed.as_dict(), **self.step.as_dict()}
        return {key: values[key] for key in METRIC_KEYS}


@dataclass(frozen=True)
class PresetOutcome:
    """One preset's reproduced flight and its per-channel metrics."""

    preset: Preset
    scenario: StepScenario
    result: SimulationResult
    channels: tuple[ChannelOutcome, ...]

    def channel(self, name: str) -> ChannelOutcome:
        """Return the outcome of channel ``name``."""
        return self.channels[CHANNELS.index(name)]


def reproduce_preset(name: str) -> PresetOutcome:
    """Fly the seed manoeuvre with preset ``name`` and measure every channel.

    The seed's own metric (t98, overshoot) uses a unit step; the ``stepinfo``
    metrics are measured from the step at ``StepScenario.seed().step_time``.
    """
    # Imported here so that importing quadsim.reproduce does not need the kernel.
    from .simulation import simulate

    chosen = preset(name)
    scenario = StepScenario.seed()
    result = simulate(chosen, scenario)
    if not result.success:
        raise RuntimeError(f"preset {name!r}: the seed manoeuvre failed: {result.message}")
    channels = []
    for channel, index, amplitude in zip(
        CHANNELS, CHANNEL_STATE_INDEX, scenario.amplitudes, strict=True
    ):
        y = result.states[:, index]
        channels.append(
            ChannelOutcome(
                channel=channel,
                seed=seed_metrics(result.t, y, amplitude=amplitude),
                step=step_metrics(result.t, y, step_time=scenario.step_time),
            )
        )
    return PresetOutcome(chosen, scenario, result, tuple(channels))


def reproduce(names: tuple[str, ...]) -> tuple[PresetOutcome, ...]:
    """Reproduce each preset in ``names``, in that order."""
    return tuple(reproduce_preset(name) for name in names)


def _json_number(value: float) -> float | None:
    """JSON has no NaN: a metric that does not exist is written as null."""
    return value if math.isfinite(value) else None


def metrics_document(outcomes: tuple[PresetOutcome, ...]) -> dict:
    """The content of ``metrics.json``: preset -> channel -> metric -> value."""
    return {
        outcome.preset.name: {
            channel.channel: {k: _json_number(v) for k, v in channel.as_dict().items()}
            for channel in outcome.channels
        }
        for outcome in outcomes
    }


def write_outputs(outcomes: tuple[PresetOutcome, ...], out_dir: str | Path) -> list[Path]:
    """Write figures, trajectories and metrics of ``outcomes`` under ``out_dir``.

    Every file is written atomically. Returns the paths written.
    """
    root = Path(out_dir)
    written: list[Path] = []
    for outcome in outcomes:
        folder = root / outcome.preset.name
        folder.mkdir(parents=True, exist_ok=True)
        for style in CHANNEL_STYLES:
            figure = channel_figure(outcome.result, style.channel)
            for fmt in FIGURE_FORMATS:
                written.append(_save_figure(figure, folder / f"{style.channel}.{fmt}", fmt))
        written.append(
            _save_figure(overview_figure(outcome.result), folder / "responses.png", "png")
        )
        csv_path = folder / "trajectory.csv"
        outcome.result.to_csv(csv_path, columns=SEED_CSV_COLUMNS)
        written.append(csv_path)

    json_path = root / "metrics.json"
    with atomic_open(json_path) as handle:
        json.dump(metrics_document(outcomes), handle, indent=2)
        handle.write("\n")
    written.append(json_path)

    csv_path = root / "metrics.csv"
    with atomic_open(csv_path) as handle:
        handle.write(",".join(("preset", "channel", *METRIC_KEYS)) + "\n")
        for outcome in outcomes:
            for channel in outcome.channels:
                values = channel.as_dict()
                cells = ("" if math.isnan(values[k]) else repr(values[k]) for k in METRIC_KEYS)
                handle.write(",".join((outcome.preset.name, channel.channel, *cells)) + "\n")
    written.append(csv_path)
    return written


def _save_figure(figure, path: Path, fmt: str) -> Path:
    with atomic_open(path, "wb") as handle:
        figure.savefig(handle, format=fmt)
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
