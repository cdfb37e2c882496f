"""The HTML report of a sweep's folder (``quadsim report out/sweeps/NAME``).

One self-contained page, built by :func:`quadsim.report.html.build_page` like a
run's report: the summary (flights, failures, share settled, quantiles), the
distributions of the step metrics over the flights, the share settled per
channel, the two-key heatmap and the tracking error, then the spec and its base
scenario. It reads only the sweep's own files: ``summary.json``, the flights
table (``flights.parquet`` or ``.csv``) and the copies ``spec.toml`` and
``scenario.toml``, so it works wherever the folder is moved.

Sizes. The histograms are binned here (:data:`quadsim.sweep.figures.BINS` bins)
and the heatmap is one median per grid point, so the page's size does not grow
with the number of flights.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim.io.run_folder import read_json_object
from quadsim.report.html import (
    Section,
    build_page,
    metrics_table,
    preformatted,
    require_view_extra,
)
from quadsim.sweep.figures import BINS, TIME_METRICS, heatmap_cells
from quadsim.sweep.spec import SweepSpec, load_sweep, stepped_channels
from quadsim.sweep.store import (
    FORMATS,
    SCENARIO_COPY,
    SPEC_COPY,
    SUMMARY_FILE,
    column_kinds,
    read_table,
    table_path,
)

#: Colour of the bars (that of the sweep's PNG figures).
BAR_COLOUR = "#0072BD"
#: Background of the heatmap, showing through the cells whose median flight never settled.
NOT_SETTLED_COLOUR = "#cccccc"
#: The step metrics whose distributions are drawn, with their axis labels.
DISTRIBUTIONS = (("settling_time", "2% settling time (s)"), ("overshoot", "overshoot (%)"))


def table_file(folder: str | os.PathLike) -> Path | None:
    """The folder's flights table, Parquet first, or None."""
    for fmt in FORMATS:
        path = table_path(Path(folder), fmt)
        if path.is_file():
            return path
    return None


def is_sweep_folder(folder: str | os.PathLike) -> bool:
    """True if ``folder`` holds a sweep's ``summary.json`` and its flights table."""
    return (Path(folder) / SUMMARY_FILE).is_file() and table_file(folder) is not None


@dataclass(frozen=True)
class SweepFolder:
    """What a report shows of a sweep's folder.

    Attributes
    ----------
    path : Path
    summary : dict
        ``summary.json``.
    spec : SweepSpec
        Read from the folder's copies of the spec and the base scenario.
    table : dict
        The flights table, one numpy array per column.
    spec_text, scenario_text : str
        The two copies' text.
    """

    path: Path
    summary: dict
    spec: SweepSpec
    table: dict
    spec_text: str
    scenario_text: str


def read_sweep_folder(folder: str | os.PathLike) -> SweepFolder:
    """Read a finished sweep's folder.

    Raises
    ------
    ValueError
        For a folder without ``summary.json``, the flights table or the copies
        of the spec and base scenario, a spec the copies do not make, or a table
        whose rows are not the spec's flights. The message names the file.
    MissingExtraError
        For a Parquet table without pyarrow (the ``sweep`` extra).
    """
    folder = Path(folder)
    summary = read_json_object(folder / SUMMARY_FILE)
    table_at = table_file(folder)
    if summary is None or table_at is None:
        raise ValueError(f"{folder}: no {SUMMARY_FILE} and flights table of a finished sweep")
    for name in (SPEC_COPY, SCENARIO_COPY):
        if not (folder / name).is_file():
            raise ValueError(f"{folder}: no {name} (a sweep writes a copy of its {name[:-5]})")
    spec_path, scenario_path = folder / SPEC_COPY, folder / SCENARIO_COPY
    spec = load_sweep(spec_path, scenario=scenario_path)
    fmt = table_at.suffix[1:]
    if fmt == "parquet":
        from quadsim.sweep import require_sweep_extra

        require_sweep_extra()
    try:
        table = read_table(table_at, fmt, column_kinds(spec))
    except (KeyError, IndexError, ValueError, TypeError) as error:
        raise ValueError(f"{table_at}: unreadable ({error})") from None
    flights = np.asarray(table.get("flight", ()))
    if not np.array_equal(flights, np.arange(spec.n_flights)):
        raise ValueError(
            f"{table_at}: holds {flights.size} flights, not the {spec.n_flights} of {spec_path}"
        )
    return SweepFolder(
        folder, summary, spec, table, spec_path.read_text(encoding="utf-8"),
        scenario_path.read_text(encoding="utf-8"),
    )  # fmt: skip


def _histogram(values: np.ndarray):
    """Bar positions, widths and counts of ``values``' finite entries in BINS bins."""
    finite = values[np.isfinite(values)]
    if not finite.size:
        return finite, np.array([]), np.array([]), np.array([], dtype=int)
    counts, edges = np.histogram(finite, bins=BINS)
    return finite, (edges[:-1] + edges[1:]) / 2.0, np.diff(edges), counts


def distributions_figure(sweep: SweepFolder):
    """Histograms of each stepped channel's settling time and overshoot; None if none stepped.

    One column per stepped channel, one row per metric of :data:`DISTRIBUTIONS`,
    over the flights stepping the channel (the sweep's ``settling_time.png``
    and ``overshoot.png`` side by side).
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    stepped = stepped_channels(sweep.spec, sweep.table)
    if not stepped:
        return None
    titles, cells = [], []
    for metric, label in DISTRIBUTIONS:
        for channel, mask in stepped.items():
            values = np.asarray(sweep.table[f"{channel}_{metric}"], dtype=float)[mask]
            finite, centres, widths, counts = _histogram(values)
            what = "settled" if metric == "settling_time" else "measured"
            titles.append(f"{channel}: {finite.size} of {values.size} flights {what}")
            cells.append((label, centres, widths, counts))
    figure = make_subplots(rows=len(DISTRIBUTIONS), cols=len(stepped), subplot_titles=titles)
    for index, (label, centres, widths, counts) in enumerate(cells):
        row, col = divmod(index, len(stepped))
        figure.add_trace(
            go.Bar(x=centres, y=counts, width=widths, marker={"color": BAR_COLOUR},
                   showlegend=False, name=label,
                   hovertemplate=f"{label} %{{x:.4g}}: %{{y}} flights<extra></extra>"),
            row=row + 1, col=col + 1,
        )  # fmt: skip
        figure.update_xaxes(title={"text": label}, row=row + 1, col=col + 1)
        figure.update_yaxes(title={"text": "flights"}, row=row + 1, col=col + 1)
    figure.update_layout(
        template="plotly_white", height=330 * len(DISTRIBUTIONS), bargap=0.0,
        margin={"l": 60, "r": 20, "t": 40, "b": 50},
    )  # fmt: skip
    return figure


def settled_figure(sweep: SweepFolder):
    """A bar per stepped channel: the share of its flights that settled (%); None if none."""
    import plotly.graph_objects as go

    channels = sweep.summary.get("channels") or {}
    if not channels:
        return None
    shares = [100.0 * float(entry["share_settled"]) for entry in channels.values()]
    figure = go.Figure(
        go.Bar(x=list(channels), y=shares, marker={"color": BAR_COLOUR},
               text=[f"{share:.1f}%" for share in shares], textposition="outside",
               hovertemplate="%{x}: %{y:.1f}% settled<extra></extra>")
    )  # fmt: skip
    figure.update_layout(
        template="plotly_white", height=360, margin={"l": 60, "r": 20, "t": 20, "b": 40},
        yaxis={"title": {"text": "flights that settled (2 %) (%)"}, "range": [0, 110]},
    )  # fmt: skip
    return figure


def heatmap_figure(sweep: SweepFolder):
    """The two-key grid's median metric per grid point (as ``plots/heatmap.png``); or None."""
    import plotly.graph_objects as go

    cells = heatmap_cells(sweep.spec, sweep.table)
    if cells is None:
        return None
    metric, medians = cells
    rows, columns = sweep.spec.grid
    unit = "s" if metric.endswith(TIME_METRICS) else "%" if metric.endswith("overshoot") else ""
    label = f"{metric} ({unit})" if unit else metric
    # Categories, as the PNG's ticks: evenly spaced cells whatever the values' spacing.
    x = [f"{v:.4g}" for v in columns.values]
    y = [f"{v:.4g}" for v in rows.values]
    figure = go.Figure(
        go.Heatmap(
            z=medians, x=x, y=y, colorscale="Viridis", colorbar={"title": {"text": label}},
            hovertemplate=f"{columns.path} = %{{x}}<br>{rows.path} = %{{y}}<br>median "
            f"{metric} = %{{z:.4g}}<extra></extra>",
        )
    )  # fmt: skip
    summary = "median over samples" if sweep.spec.samples > 1 else "one flight per cell"
    note = "; grey: did not settle" if metric.endswith(TIME_METRICS) else ""
    figure.update_layout(
        template="plotly_white", height=480, plot_bgcolor=NOT_SETTLED_COLOUR,
        title={"text": f"{metric} ({summary}){note}"},
        xaxis={"title": {"text": columns.path}, "type": "category"},
        yaxis={"title": {"text": rows.path}, "type": "category"},
        margin={"l": 80, "r": 20, "t": 50, "b": 60},
    )  # fmt: skip
    return figure


def tracking_figure(sweep: SweepFolder):
    """Histogram of the flights' RMS position error (m); None without tracking flights."""
    import plotly.graph_objects as go

    values = np.asarray(sweep.table.get("position_error_rms", []), dtype=float)
    finite, centres, widths, counts = _histogram(values)
    if not finite.size:
        return None
    figure = go.Figure(
        go.Bar(x=centres, y=counts, width=widths, marker={"color": BAR_COLOUR},
               hovertemplate="%{x:.4g} m: %{y} flights<extra></extra>")
    )  # fmt: skip
    figure.update_layout(
        template="plotly_white", height=360, bargap=0.0,
        xaxis={"title": {"text": "RMS position error (m)"}}, yaxis={"title": {"text": "flights"}},
        margin={"l": 60, "r": 20, "t": 20, "b": 50},
    )  # fmt: skip
    return figure


def sweep_sections(sweep: SweepFolder) -> list[Section]:
    """The sections of a sweep's report: summary, distributions, heatmap, spec."""
    summary = sweep.summary
    counts = {
        "flights": {"all": summary.get("flights"), "succeeded": summary.get("succeeded"),
                    "failed": summary.get("failed"),
                    **{f"status {k}": v for k, v in (summary.get("status") or {}).items()}},
    }  # fmt: skip
    body = [metrics_table(counts)]
    channels = summary.get("channels") or {}
    if channels:
        shares = {
            channel: {key: entry[key] for key in ("stepped", "settled", "share_settled")}
            for channel, entry in channels.items()
        }
        quantiles = {
            channel: {"2% settling time (s)": entry["settling_time"],
                      "overshoot (%)": entry["overshoot"]}
            for channel, entry in channels.items()
        }  # fmt: skip
        body += [metrics_table(shares), metrics_table(quantiles)]
    if summary.get("tracking"):
        body.append(metrics_table({"tracking error (m)": summary["tracking"]}))
    sections = [Section("Summary", "".join(body), anchor="summary")]
    plots = [
        figure
        for figure in (distributions_figure(sweep), settled_figure(sweep), tracking_figure(sweep))
        if figure is not None
    ]
    if plots:
        sections.append(
            Section(
                "Distributions",
                '<p class="note">Over the flights that step each channel; a flight that never '
                "settled has no settling time and is not counted in its histogram.</p>",
                tuple(plots), anchor="distributions",
            )
        )  # fmt: skip
    heatmap = heatmap_figure(sweep)
    if heatmap is not None:
        sections.append(Section("Heatmap", "", (heatmap,), anchor="heatmap"))
    sections.append(
        Section(
            "Spec and base scenario",
            preformatted(sweep.spec_text, SPEC_COPY + " (copy of the spec)")
            + preformatted(sweep.scenario_text, SCENARIO_COPY + " (copy of the base scenario)"),
            anchor="spec",
        )
    )
    return sections


def sweep_report(folder: str | os.PathLike) -> str:
    """The HTML page of a finished sweep's folder (what ``quadsim sweep`` wrote).

    Returns
    -------
    str
        A self-contained HTML document (:func:`quadsim.report.html.build_page`).

    Raises
    ------
    ValueError
        See :func:`read_sweep_folder`.
    """
    require_view_extra()
    sweep = read_sweep_folder(folder)
    summary = sweep.summary
    subtitle = html.escape(
        f"{summary.get('description') or ''} — {summary.get('flights')} flights, "
        f"{summary.get('failed')} failed; parameters: {', '.join(sweep.spec.parameters)}"
    )
    return build_page(f"quadsim sweep report: {sweep.spec.name}", subtitle, sweep_sections(sweep))
