"""``quadsim report`` without a browser: the page is self-contained, its tables are the
folder's numbers, long records are decimated, and bad input is one line, exit 2, nothing written.

tests/test_report_browser.py opens the same pages in chromium.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli, stderr_lines
from report_helpers import fly_grid_sweep, fly_seed, write_synthetic_run

plotly = pytest.importorskip("plotly", reason="quadsim report needs plotly (the view extra)")

from quadsim.cli import main  # noqa: E402
from quadsim.io import run_folder  # noqa: E402
from quadsim.report import html as report_html  # noqa: E402
from quadsim.report import page_plots  # noqa: E402


class Page(HTMLParser):
    """Every tag's attributes, each script's text, and the metrics tables' cells."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.scripts: list[str] = []
        self.tables: list[list[list[tuple[str, dict, str]]]] = []
        self._in_script = False
        self._cell: list | None = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        self.tags.append((tag, attributes))
        if tag == "script":
            self._in_script = True
            self.scripts.append("")
        elif tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th") and self.tables:
            self._cell = [tag, attributes, ""]

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False
        elif tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append(tuple(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._in_script:
            self.scripts[-1] += data
        elif self._cell is not None:
            self._cell[2] += data


def table_values(table) -> dict[tuple, object]:
    """Row labels (the ``th`` cells) + column header -> the exact value a cell carries."""
    header = [text for _, _, text in table[0]]
    values = {}
    for row in table[1:]:
        labels = tuple(text for tag, _, text in row if tag == "th" and text)
        for column, (tag, attributes, _) in enumerate(row):
            if tag == "td" and "data-value" in attributes:
                key = header[column].split(" (")[0]
                values[(*labels, key)] = json.loads(attributes["data-value"])
    return values


def json_leaves(document, prefix=()) -> dict[tuple, object]:
    leaves = {}
    for key, value in document.items():
        if isinstance(value, dict):
            leaves.update(json_leaves(value, (*prefix, key)))
        else:
            leaves[(*prefix, key)] = value
    return leaves


def assert_self_contained(text: str) -> None:
    """plotly.js inline, no script or stylesheet loaded from elsewhere, no network URL fetched."""
    page = Page(text)
    assert report_html.plotly_js() in page.scripts, "plotly.js is not inlined whole"
    for tag, attributes in page.tags:
        for name in ("src", "href", "data", "srcset", "poster", "action"):
            value = attributes.get(name)
            if value is None:
                continue
            assert not re.match(r"\s*(https?:|//|ftp:|ws:)", value, re.IGNORECASE), (tag, value)
            if name == "href":
                assert value.startswith("#"), (tag, value)  # only the page's own sections
        if tag == "script":
            assert "src" not in attributes, attributes
        if tag == "link":
            raise AssertionError(f"a <link> element: {attributes}")
    # No CSS import or url() outside the page either.
    for style in re.findall(r"<style>(.*?)</style>", text, flags=re.DOTALL):
        assert "@import" not in style and "url(" not in style


@pytest.fixture(scope="module")
def seed_report(tmp_path_factory):
    folder = fly_seed(tmp_path_factory.mktemp("report") / "seed")
    completed = run_cli("report", str(folder))
    assert completed.returncode == 0, completed.stderr
    return folder, completed


@pytest.fixture(scope="module")
def sweep_report(tmp_path_factory):
    pytest.importorskip("pyarrow", reason="a sweep needs the sweep extra")
    folder = fly_grid_sweep(tmp_path_factory.mktemp("sweep_report"))
    out = folder.parent / "sweep.html"
    completed = run_cli("report", str(folder), "--out", str(out))
    assert completed.returncode == 0, completed.stderr
    return folder, out, completed


# --- A run's report ----------------------------------------------------------------------
def test_report_writes_report_html_into_the_run_folder(seed_report):
    folder, completed = seed_report
    out = folder / "report.html"
    assert out.is_file()
    size = out.stat().st_size
    assert re.fullmatch(
        rf"wrote {re.escape(str(out))} \(\d+\.\d MiB\) in \d+\.\d\d s\n", completed.stdout
    )
    assert stderr_lines(completed) == []
    # plotly.js is most of it; the plotted data is decimated (at most 5000 points a trace).
    assert 4e6 < size < 8e6, size


def test_the_page_needs_no_network(seed_report):
    folder, _ = seed_report
    assert_self_contained((folder / "report.html").read_text(encoding="utf-8"))


def test_the_page_has_the_3d_path_and_the_time_series(seed_report):
    folder, _ = seed_report
    page = Page((folder / "report.html").read_text(encoding="utf-8"))
    divs = [a["id"] for tag, a in page.tags if "plotly-graph-div" in a.get("class", "")]
    assert divs == [report_html.PATH_ID, report_html.TIME_SERIES_ID]
    text = "".join(page.scripts)
    # plotly writes the figure's JSON with non-ASCII characters escaped.
    assert "Plotly.addFrames" in text and "\\u25b6 Play" in text


def test_the_metrics_table_holds_metrics_json_exactly(seed_report):
    folder, _ = seed_report
    page = Page((folder / "report.html").read_text(encoding="utf-8"))
    metrics = json.loads((folder / "metrics.json").read_text())
    expected = json_leaves(metrics)
    tables = [table_values(t) for t in page.tables if t and t[0] and t[0][0][0] == "th"]
    shown = next(values for values in tables if set(values) == set(expected))
    assert shown == expected
    assert ("script", "altitude", "t98") in shown


def test_the_scenario_section_shows_run_json_and_the_scenario_file(seed_report):
    folder, _ = seed_report
    text = (folder / "report.html").read_text(encoding="utf-8")
    run = json.loads((folder / "run.json").read_text())
    assert f"<td>{run['message']}</td>" in text
    assert "thrust_law = &quot;acceleration&quot;" in text  # scenarios/seed.toml, inline


def test_a_second_report_replaces_the_first(seed_report):
    folder, _ = seed_report
    again = run_cli("report", str(folder))
    assert again.returncode == 0, again.stderr
    assert [p.name for p in folder.iterdir() if p.name.startswith(".report.html")] == []


# --- Decimation --------------------------------------------------------------------------
def test_min_max_decimation_keeps_the_ends_and_the_extremes():
    rng = np.random.default_rng(3)
    values = np.cumsum(rng.normal(size=20001))
    values[7777] = 1e3  # a spike one sample wide
    kept = page_plots.min_max_indices(values, 5000)
    assert kept.size <= 5000 and kept[0] == 0 and kept[-1] == values.size - 1
    assert np.all(np.diff(kept) > 0)
    assert 7777 in kept and int(np.argmin(values)) in kept


def test_run_ends_draw_the_same_line():
    t = np.arange(10001) * 1e-3
    step = np.where(t >= 1.0, 1.0, 0.0)
    kept = page_plots.run_ends(step)
    assert kept.tolist() == [0, 999, 1000, 10000]
    assert np.array_equal(np.interp(t, t[kept], step[kept]), step)
    assert page_plots.run_ends(np.zeros(5)).tolist() == [0, 4]


def test_a_20_s_run_keeps_at_most_5000_points_a_trace_and_200_frames(tmp_path):
    folder = write_synthetic_run(tmp_path / "long", duration=20.0)
    trajectory = run_folder.read_trajectory(folder / "trajectory.csv")
    assert len(trajectory) == 20001
    path, frame_times = page_plots.path_figure(trajectory)
    assert len(path["frames"]) == page_plots.MAX_FRAMES == frame_times.size
    assert frame_times[0] == 0.0 and frame_times[-1] == pytest.approx(20.0)
    figure = page_plots.time_series_figure(trajectory, "quaternion")
    lengths = {trace.name: len(trace.x) for trace in figure.data}
    assert max(lengths.values()) <= page_plots.MAX_POINTS
    assert lengths["vx"] == 2 and lengths["z_des"] == 4  # runs of equal values: their ends
    r = next(trace for trace in figure.data if trace.name == "r")
    assert float(np.max(r.y)) == 7.5  # the one-sample spike survives


def test_a_reproduce_preset_folder_takes_its_metrics_from_the_parent(tmp_path):
    folder = write_synthetic_run(tmp_path / "reproduce" / "script", duration=1.0)
    (folder / "run.json").unlink()
    (folder / "metrics.json").rename(tmp_path / "reproduce" / "metrics.json")
    document = json.loads((tmp_path / "reproduce" / "metrics.json").read_text())
    document["script"] = document.pop("synthetic")
    (tmp_path / "reproduce" / "metrics.json").write_text(json.dumps(document))
    loaded = run_folder.read_run_folder(folder)
    assert loaded.run is None and loaded.metrics == {"script": document["script"]}


# --- A sweep's report --------------------------------------------------------------------
def test_a_sweep_report_has_distributions_settled_and_heatmap(sweep_report):
    folder, out, _ = sweep_report
    text = out.read_text(encoding="utf-8")
    assert_self_contained(text)
    page = Page(text)
    divs = [a["id"] for tag, a in page.tags if "plotly-graph-div" in a.get("class", "")]
    assert divs == ["plot-distributions-0", "plot-distributions-1", "plot-heatmap-0"]
    summary = json.loads((folder / "summary.json").read_text())
    values = {}
    for table in page.tables:
        if table and table[0] and table[0][0][0] == "th":
            values.update(table_values(table))
    for channel, entry in summary["channels"].items():
        assert values[(channel, "share_settled")] == entry["share_settled"]
        for quantile, value in entry["settling_time"].items():
            assert values[(channel, "2% settling time (s)", quantile)] == value
    assert values[("flights", "all")] == summary["flights"] == 4
    assert not (folder / "report.html").exists()  # --out elsewhere: nothing in the folder


# --- Bad input ---------------------------------------------------------------------------
# One case runs the command in a child process, as a user would; the others call main() in
# this one (its exit status and output are the command's), 2 s less each.
def _assert_refused(completed, *needles: str) -> None:
    lines = stderr_lines(completed)
    assert completed.returncode == 2, completed
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), completed.stderr
    assert "Traceback" not in completed.stderr and completed.stdout == ""
    for needle in needles:
        assert needle in lines[0], lines[0]


def _refused(capsys, *args: str) -> subprocess.CompletedProcess:
    """``main(args)`` as a finished process: its exit status and what it printed."""
    status = main(list(args))
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, status, out, err)


def _listing(folder: Path) -> dict:
    return {p: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_folder_without_trajectory_csv_is_one_line_exit_2(tmp_path):
    folder = tmp_path / "empty"
    folder.mkdir()
    (folder / "run.json").write_text("{}")
    _assert_refused(run_cli("report", str(folder)), "holds no trajectory.csv")
    assert [p.name for p in folder.iterdir()] == ["run.json"]


def test_a_missing_folder_is_one_line_exit_2(tmp_path, capsys):
    _assert_refused(_refused(capsys, "report", str(tmp_path / "nowhere")), "is not a folder")
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_folder_without_its_spec_copy_is_one_line_exit_2(tmp_path, capsys):
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "summary.json").write_text("{}")
    (folder / "flights.csv").write_text("flight,status\n")
    before = _listing(tmp_path)
    _assert_refused(_refused(capsys, "report", str(folder)), "no spec.toml")
    assert _listing(tmp_path) == before


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("", "empty file"),
        ("t,x,y\n0.0,1.0,2.0\n", "no column 'z'"),
        ("t,x,y,z\n0.0,1.0,oops,2.0\n", "not a table of numbers"),
        ("t,x,y,z\n", "no samples"),
    ],
    ids=["empty", "no-z", "text", "no-rows"],
)
def test_a_malformed_trajectory_is_one_line_exit_2_and_writes_nothing(
    tmp_path, capsys, content, needle
):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "trajectory.csv").write_text(content)
    before = _listing(tmp_path)
    _assert_refused(_refused(capsys, "report", str(folder)), "trajectory.csv", needle)
    assert _listing(tmp_path) == before


def test_an_unwritable_out_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys):
    folder = write_synthetic_run(tmp_path / "run", duration=0.1)
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "notes.html").write_text("<p>my notes</p>")
    before = _listing(tmp_path)
    cases = [
        (str(tmp_path / "a_file" / "report.html"), "is not a directory"),
        (str(tmp_path), "is a directory"),
        (str(tmp_path / "notes.html"), "is not a file quadsim report wrote"),
        (str(folder / "trajectory.csv"), "the file name must end in .html or .htm"),
        ("", "empty path"),
    ]
    for out, needle in cases:
        _assert_refused(_refused(capsys, "report", str(folder), "--out", out), "--out", needle)
    assert _listing(tmp_path) == before


def test_an_unwritable_folder_is_one_line_exit_2(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root writes into a read-only folder")
    folder = write_synthetic_run(tmp_path / "run", duration=0.1)
    folder.chmod(0o555)
    try:
        _assert_refused(_refused(capsys, "report", str(folder)), "is not writable")
    finally:
        folder.chmod(0o755)
    assert not (folder / "report.html").exists()


def test_without_plotly_it_says_what_to_install(tmp_path):
    folder = write_synthetic_run(tmp_path / "run", duration=0.1)
    hidden = tmp_path / "hide"
    hidden.mkdir()
    (hidden / "plotly.py").write_text("raise ImportError('plotly hidden by the test')\n")
    path = os.pathsep.join(filter(None, (str(hidden), os.environ.get("PYTHONPATH"))))
    completed = run_cli("report", str(folder), env={"PYTHONPATH": path})
    _assert_refused(completed, "pip install 'quadsim[view]'")
    assert not (folder / "report.html").exists()


def test_a_report_in_a_sweeps_folder_does_not_stop_its_resume(sweep_report):
    folder, _, _ = sweep_report
    written = run_cli("report", str(folder))
    assert written.returncode == 0, written.stderr
    resumed = run_cli("sweep", str(folder.parent / "spec" / "spec.toml"), "--out", str(folder),
                      "--resume")  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert report_html.is_report_file(folder / "report.html")
