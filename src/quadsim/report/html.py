"""``quadsim report``: one self-contained, interactive HTML page of a run's folder.

The page holds the flight's 3D path with a play button and a time slider, the
time series of the states, inputs and rotor speeds on one shared (linked) time
axis (:mod:`quadsim.report.page_plots`), the metrics table and the scenario.
plotly draws the plots; its JavaScript bundle is embedded in the page, so the
file opens with no network and can be mailed or archived as it is. The folder
is read by :func:`quadsim.io.run_folder.read_run_folder`.

plotly is the optional ``view`` extra (``pip install 'quadsim[view]'``). It is
imported only inside the functions that build figures, so that the command can
check the folder and say what to install before anything needs it. The page
builder (:func:`build_page`, :class:`Section`) is shared with a sweep's report,
:mod:`quadsim.sweep.html`.
"""

from __future__ import annotations

import html
import importlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadsim._util.files import atomic_open, check_writable_file
from quadsim._util.outputs import claim_file
from quadsim.io.run_folder import METRICS_FILE, RUN_FILE, RunFolder, read_run_folder
from quadsim.report.overlay import RunComparison, compare_runs
from quadsim.report.page_plots import MAX_POINTS, Overlay, path_figure, time_series_figure

#: Marks the pages quadsim writes: ``--out`` replaces such a file, and no other.
GENERATOR = "quadsim report"
_GENERATOR_TAG = f'<meta name="generator" content="{GENERATOR}">'
#: Bytes read from an existing ``--out`` file to recognise one of our pages.
_HEAD_BYTES = 4096
#: Options of every plot: no plotly logo, resizing with the window.
PLOT_CONFIG = {"displaylogo": False, "responsive": True}
#: Id of the time series' plot, which the 3D plot's animation moves a time cursor on.
TIME_SERIES_ID = "quadsim-time-series"
PATH_ID = "quadsim-path"


class MissingViewExtraError(ValueError):
    """A report was asked for without plotly installed; the text says what to install."""


def require_view_extra() -> None:
    """Raise :class:`MissingViewExtraError` unless plotly can be imported."""
    try:
        importlib.import_module("plotly")
    except ImportError:
        raise MissingViewExtraError(
            "reports need plotly (the view extra): pip install 'quadsim[view]'"
        ) from None


# --- Tables -------------------------------------------------------------------------------
#: Units of the metrics' keys (``metrics.json``; the step ones are in the channel's unit).
METRIC_UNITS = {
    "t98": "s", "overshoot_pct": "%", "rise_time": "s", "settling_time": "s",
    "peak_time": "s", "rms": "m", "max": "m", "final": "m", "rms_axis": "m",
}  # fmt: skip


def format_number(value) -> str:
    """A number as a table shows it: 6 significant digits; None (JSON null) as n/a."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "n/a" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def value_cell(value) -> str:
    """A ``<td>``: the value shown rounded, its exact JSON in ``data-value`` and the tooltip."""
    exact = json.dumps(value)
    if isinstance(value, list) and all(not isinstance(v, dict | list) for v in value):
        shown = ", ".join(format_number(v) for v in value)
    elif isinstance(value, dict | list):
        shown = json.dumps(value)  # e.g. run.json's negative_rotor_speed_requests
    else:
        shown = format_number(value)
    exact = html.escape(exact, quote=True)
    return f'<td class="num" data-value="{exact}" title="{exact}">{html.escape(shown)}</td>'


def _leaves(document: Mapping, prefix: tuple = ()) -> list[tuple[tuple, object]]:
    """Every non-dict value of a nested JSON object with its path of keys."""
    found = []
    for key, value in document.items():
        if isinstance(value, Mapping):
            found.extend(_leaves(value, (*prefix, str(key))))
        else:
            found.append(((*prefix, str(key)), value))
    return found


def metrics_table(document: Mapping, units: Mapping[str, str] | None = None) -> str:
    """``metrics.json`` as an HTML table: a row per path to a group of values, a column per key.

    For the step metrics (preset -> channel -> metric) a row per preset and
    channel and a column per metric; for tracking (name -> tracking -> metric)
    one row. Each cell carries the exact value (:func:`value_cell`). ``units``
    maps a column's key to the unit its heading shows.
    """
    units = units or {}
    rows: dict[tuple, dict] = {}
    for path, value in _leaves(document):
        rows.setdefault(path[:-1], {})[path[-1]] = value
    keys: list[str] = []
    for values in rows.values():
        keys.extend(key for key in values if key not in keys)
    depth = max((len(path) for path in rows), default=0)
    head = "".join("<th></th>" for _ in range(depth))
    for key in keys:
        unit = units.get(key)
        head += f"<th>{html.escape(key)}{f' ({unit})' if unit else ''}</th>"
    body = []
    for path, values in rows.items():
        cells = "".join(f'<th scope="row">{html.escape(part)}</th>' for part in path)
        cells += "<td></td>" * (depth - len(path))
        cells += "".join(value_cell(values[key]) if key in values else "<td></td>" for key in keys)
        body.append(f"<tr>{cells}</tr>")
    return (
        f'<table class="metrics"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def key_value_table(mapping: Mapping, skip: Sequence[str] = ()) -> str:
    """A two-column table of a JSON object's values, nested keys joined with dots."""
    rows = []
    for path, value in _leaves({k: v for k, v in mapping.items() if k not in skip}):
        key = html.escape(".".join(path))
        if isinstance(value, str) or value is None:
            shown = html.escape("null" if value is None else value)
            rows.append(f'<tr><th scope="row">{key}</th><td>{shown}</td></tr>')
        else:
            rows.append(f'<tr><th scope="row">{key}</th>{value_cell(value)}</tr>')
    return f'<table class="keys"><tbody>{"".join(rows)}</tbody></table>'


def preformatted(text: str, caption: str) -> str:
    """A file's text in a ``<pre>``, under its name."""
    return (
        f'<p class="file">{html.escape(caption)}</p><pre class="source">{html.escape(text)}</pre>'
    )


def difference_table(comparison: RunComparison) -> str:
    """The comparison as HTML: a note of the span and the rules, a row per channel."""
    first, second = (html.escape(label) for label in comparison.labels)
    rows = []
    for entry in comparison.channels:
        cells = "".join(value_cell(value) for value in (entry.rms, entry.largest, entry.samples))
        rows.append(
            f'<tr><th scope="row">{html.escape(entry.channel)}</th>'
            f"<td>{html.escape(entry.unit)}</td>{cells}</tr>"
        )
    note = (
        f'<p class="note">Solid: {first}; dotted: {second}. The difference (second minus '
        f"first) at the first's {comparison.span_samples} samples from t = "
        f"{comparison.start:.6g} to {comparison.end:.6g} s, the span both cover: the "
        "second interpolated linearly onto the first's clock, never extrapolated; samples "
        "where either is NaN (a gap) left out; angles' differences wrapped into ±π, the "
        "quaternions' signs made to agree.</p>"
    )
    if not rows:
        return note + '<p class="note">The two runs share no channel to compare.</p>'
    head = (
        "<tr><th>channel</th><th>unit</th><th>RMS difference</th>"
        "<th>largest |difference|</th><th>samples</th></tr>"
    )
    return (
        f'{note}<table class="metrics"><thead>{head}</thead><tbody>{"".join(rows)}</tbody></table>'
    )


# --- The page ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Section:
    """One section of a report: a heading, HTML, then plots.

    Attributes
    ----------
    title : str
        Its heading (plain text).
    body : str
        HTML before the plots (already escaped).
    figures : tuple
        plotly figures, each drawn in its own ``div`` (class ``plotly-graph-div``).
    ids : tuple of str
        The figures' element ids (default ``plot-<section>-<n>``).
    script : str
        JavaScript run once the section's last figure is drawn (plotly's ``then``).
    """

    title: str
    body: str = ""
    figures: tuple = ()
    ids: tuple = ()
    script: str = ""
    anchor: str = field(default="", compare=False)


_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1200px; padding: 0 20px 40px; color: #222; }
header { border-bottom: 1px solid #ddd; margin-bottom: 10px; }
h1 { font-size: 1.5em; margin: 18px 0 4px; }
h2 { font-size: 1.2em; margin: 26px 0 8px; border-bottom: 1px solid #eee; }
p.subtitle { color: #555; margin: 0 0 10px; }
nav a { margin-right: 14px; font-size: 0.9em; }
.status-success { color: #1a7f37; font-weight: 600; }
.status-failed { color: #b42318; font-weight: 600; }
table { border-collapse: collapse; font-size: 0.9em; margin: 6px 0 12px; }
th, td { border: 1px solid #ddd; padding: 3px 8px; text-align: left; }
thead th { background: #f5f5f5; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
pre.source { background: #f7f7f7; border: 1px solid #e5e5e5; padding: 8px 12px;
             overflow-x: auto; font-size: 0.85em; }
p.file, p.note { color: #555; font-size: 0.9em; margin: 4px 0; }
footer { color: #888; font-size: 0.8em; margin-top: 30px; }
"""


def plotly_js() -> str:
    """plotly.js, minified, as the installed plotly bundles it (about 4.8 MB)."""
    from plotly.offline import get_plotlyjs

    script = get_plotlyjs()
    # The bundle goes inside <script>: a "</script" in it would end the element early.
    if "</script" in script.lower():  # pragma: no cover - plotly escapes its own bundle
        raise ValueError("the installed plotly.js contains '</script'; it cannot be inlined")
    return script


def figure_html(figure, div_id: str, script: str = "") -> str:
    """The ``div`` and the script that draws ``figure`` into it (no plotly.js).

    ``figure`` is a plotly Figure, or a figure's dict (as :func:`path_figure`
    returns), which is not validated again.
    """
    import plotly.io as pio

    is_dict = isinstance(figure, dict)
    height = figure.get("layout", {}).get("height") if is_dict else figure.layout.height
    return pio.to_html(
        figure, include_plotlyjs=False, full_html=False, auto_play=False, div_id=div_id,
        config=PLOT_CONFIG, post_script=script or None, validate=not is_dict,
        default_height=f"{height}px" if height else "100%",
    )  # fmt: skip


#: Pause (or a slider step) interrupts the running animation, and plotly.js then rejects the
#: interrupted Plotly.animate call's promise with no reason, which nothing catches: the
#: browser would log "Uncaught (in promise) undefined" on every pause. Only such rejections
#: (reason undefined) are marked handled; any other error is still reported.
_QUIET_INTERRUPT = """
window.addEventListener("unhandledrejection", function (event) {
  if (event.reason === undefined) { event.preventDefault(); }
});
"""
#: Run as each plot is drawn: ``window.quadsimPlotsDrawn`` counts them, so a script (the
#: browser test) can wait until plotly has drawn every plot, not only the first SVG layers.
_DRAWN_SCRIPT = "\nwindow.quadsimPlotsDrawn = (window.quadsimPlotsDrawn || 0) + 1;\n"


def build_page(title: str, subtitle: str, sections: Sequence[Section]) -> str:
    """A whole HTML document: plotly.js inline, then each section with its plots.

    Parameters
    ----------
    title : str
        The page's title and heading (plain text).
    subtitle : str
        HTML under the heading (already escaped).
    sections : sequence of Section

    Returns
    -------
    str
        The document. It loads nothing: no ``src`` or ``href`` points outside it.
    """
    from quadsim import __version__

    anchors = [section.anchor or f"s{i}" for i, section in enumerate(sections)]
    nav = " ".join(
        f'<a href="#{a}">{html.escape(s.title)}</a>' for a, s in zip(anchors, sections, strict=True)
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        _GENERATOR_TAG,
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE}</style>",
        f"<script>{plotly_js()}</script>",
        f"<script>{_QUIET_INTERRUPT}</script>",
        "</head><body>",
        f'<header><h1>{html.escape(title)}</h1><p class="subtitle">{subtitle}</p>',
        f"<nav>{nav}</nav></header>",
    ]
    for anchor, section in zip(anchors, sections, strict=True):
        parts.append(f'<section id="{anchor}"><h2>{html.escape(section.title)}</h2>')
        parts.append(section.body)
        ids = section.ids or tuple(f"plot-{anchor}-{n}" for n in range(len(section.figures)))
        for n, (figure, div_id) in enumerate(zip(section.figures, ids, strict=True)):
            last = n == len(section.figures) - 1
            script = (section.script if last else "") + _DRAWN_SCRIPT
            parts.append(figure_html(figure, div_id, script))
        parts.append("</section>")
    parts.append(
        f"<footer>Written by quadsim {html.escape(__version__)} (quadsim report); "
        "plots by plotly, embedded: the page needs no network.</footer>"
    )
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _cursor_script(times: np.ndarray) -> str:
    """Moves the time series' cursor to the 3D animation's frame as it plays or is dragged."""
    values = json.dumps([float(v) for v in times])
    return f"""
var path = document.getElementById("{PATH_ID}");
var series = document.getElementById("{TIME_SERIES_ID}");
var times = {values};
function quadsimCursor(name) {{
  var t = times[parseInt(name, 10)];
  if (series && series.layout && t !== undefined) {{
    Plotly.relayout(series, {{"shapes[0].x0": t, "shapes[0].x1": t}});
  }}
}}
path.on("plotly_animatingframe", function (event) {{ quadsimCursor(event.name); }});
path.on("plotly_sliderchange", function (event) {{
  quadsimCursor(event.step.args[0][0]);
}});
"""


def _subtitle(folder: RunFolder) -> str:
    run = folder.run
    if run is None:
        return html.escape(f"{folder.path}: {len(folder.trajectory)} samples (no {RUN_FILE})")
    status = str(run.get("status", "?"))
    css = "status-success" if status == "success" else "status-failed"
    parts = [html.escape(str(run.get("description") or ""))]
    settings = ", ".join(
        f"{key} {run[key]}" for key in ("preset", "controller", "attitude", "integrator")
        if run.get(key) is not None
    )  # fmt: skip
    parts.append(html.escape(settings))
    parts.append(
        f'<span class="{css}">{html.escape(status)}</span>: '
        + html.escape(str(run.get("message", "")))
    )
    return "<br>".join(part for part in parts if part)


def run_sections(folder: RunFolder, overlay: RunFolder | None = None) -> list[Section]:
    """The sections of a run's report: path, time series, metrics, scenario.

    With ``overlay``, a second run's folder, the time series draws it over the first
    and a section after it holds their differences (:mod:`quadsim.report.overlay`).

    Raises
    ------
    ValueError
        For an ``overlay`` with no time span in common with ``folder``.
    """
    trajectory, run = folder.trajectory, folder.run
    attitude = run.get("attitude") if run else None
    comparison = None if overlay is None else compare_runs(folder, overlay, attitude)
    drawn_over = None if comparison is None else Overlay(overlay.trajectory, comparison.labels)
    path, frame_times = path_figure(trajectory)
    t = trajectory["t"]
    shown = min(len(t), MAX_POINTS)
    sections = [
        Section(
            "3D path",
            '<p class="note">Earth frame, z up, equal scales. ▶ Play or drag the slider: the '
            "vehicle's cross shows its attitude (body x and y axes, nose red; drawn to the "
            "path's scale, not the vehicle's) and a dotted line marks the time in the plots "
            f"below. The path shows {shown} of {len(t)} samples.</p>",
            (path,),
            (PATH_ID,),
            anchor="path",
        ),
        Section(
            "Time series",
            '<p class="note">One time axis for all rows: drag to zoom, double-click to reset. '
            f"Each trace keeps at most {MAX_POINTS} of the {len(t)} samples (first, last, and "
            "each bucket's minimum and maximum); dashed: setpoints and applied inputs.</p>",
            (time_series_figure(trajectory, attitude, drawn_over),),
            (TIME_SERIES_ID,),
            script=_cursor_script(frame_times),
            anchor="series",
        ),
    ]
    if comparison is not None:
        sections.append(Section("Overlay", difference_table(comparison), anchor="overlay"))
    if folder.metrics is not None:
        body = metrics_table(folder.metrics, METRIC_UNITS)
    else:
        body = f'<p class="note">No {METRICS_FILE} in this folder (an open-loop flight).</p>'
    sections.append(Section("Metrics", body, anchor="metrics"))
    scenario = []
    if run is not None:
        scenario.append(key_value_table(run, skip=("files",)))
    if folder.scenario_text is not None:
        scenario.append(preformatted(folder.scenario_text, str(folder.scenario_file)))
    elif folder.scenario_file:
        scenario.append(
            f'<p class="note">The scenario file {html.escape(folder.scenario_file)!s} that '
            f"{RUN_FILE} names was not found from the folder the report was written in.</p>"
        )
    else:
        scenario.append(f'<p class="note">No scenario file named (no {RUN_FILE}).</p>')
    sections.append(Section("Scenario", "".join(scenario), anchor="scenario"))
    return sections


def run_report(folder: str | os.PathLike, overlay: str | os.PathLike | None = None) -> str:
    """The HTML page of a run's folder (``quadsim run`` or one preset of ``quadsim reproduce``).

    Parameters
    ----------
    folder : path-like
        Holds ``trajectory.csv``; ``run.json`` and ``metrics.json`` are shown when there.
    overlay : path-like, optional
        A second run's folder, drawn over the first's time series and compared with it
        (:mod:`quadsim.report.overlay`).

    Returns
    -------
    str
        A self-contained HTML document (:func:`build_page`).

    Raises
    ------
    ValueError
        For a folder without ``trajectory.csv`` or with a malformed file, or two runs with
        no time span in common.
    """
    require_view_extra()
    run_folder = read_run_folder(folder)
    second = None if overlay is None else read_run_folder(overlay)
    sections = run_sections(run_folder, second)
    subtitle = _subtitle(run_folder)
    if second is not None:
        subtitle += "<br>" + html.escape(f"overlaid: {second.path}")
    return build_page(f"quadsim report: {run_folder.name}", subtitle, sections)


# --- Writing -------------------------------------------------------------------------------
def is_report_file(path: str | os.PathLike) -> bool:
    """True if ``path`` is a regular file that starts like a page :func:`build_page` wrote."""
    path = Path(path)
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with open(path, "rb") as handle:
            head = handle.read(_HEAD_BYTES)
    except OSError:
        return False
    return _GENERATOR_TAG.encode() in head


#: The file names a report may have.
SUFFIXES = (".html", ".htm")


def check_output(path: str | os.PathLike, name: str = "--out", force: bool = False) -> Path:
    """Check, writing nothing, that a report can be written at ``path``.

    The rule of every output (:func:`quadsim._util.outputs.claim_file`): ``path``
    is new or a report quadsim wrote (or, with ``force``, a regular file), and
    its name ends in ``.html`` or ``.htm``, the one format written.

    Raises
    ------
    ValueError
        Naming ``name`` and the path.
    """
    check_writable_file(path, name)
    if Path(path).suffix.lower() not in SUFFIXES:
        raise ValueError(
            f"{name} {os.fspath(path)!r}: a report is an HTML page: the file name must end in "
            f"{' or '.join(SUFFIXES)}"
        )
    return claim_file(path, is_report_file, command="report", name=name, force=force)


def write_page(text: str, path: str | os.PathLike) -> Path:
    """Write ``text`` to ``path`` atomically (its folder created if needed); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as handle:
        handle.write(text)
    return path
