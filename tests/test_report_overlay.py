"""``quadsim report DIR --overlay OTHER``: a second run drawn over the first, and their differences.

The differences are checked against values worked out by hand: runs whose channels are
linear in time (so that linear interpolation onto the first run's clock is exact) on two
different clocks, a yaw through ±pi, a quaternion of the opposite sign, a gap. The command
is run on the committed PX4 log imported and a run folder written here from it; the
refusals (a folder that is not a run's, no common span) are one line, exit 2, nothing
written. A run's name is text wherever the overlay shows it (plotly reads tags in text).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from quadsim.cli import main
from quadsim.io.run_folder import read_run_folder, write_columns
from quadsim.report.overlay import common_span, compare_runs, run_label

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "tests" / "data" / "ulog" / "sample_px4_events.ulg"


def _write_run(folder: Path, columns: dict, run: dict | None = None) -> Path:
    """A run folder with ``columns`` as its trajectory.csv and ``run`` as its run.json."""
    folder.mkdir(parents=True, exist_ok=True)
    write_columns(columns, folder / "trajectory.csv")
    if run is not None:
        (folder / "run.json").write_text(json.dumps(run), encoding="utf-8")
    return folder


def _columns(t: np.ndarray, **values) -> dict:
    columns = {name: np.zeros_like(t) for name in ("x", "y", "z", "phi", "theta", "psi")}
    columns.update(values)
    return {"t": t, **columns}


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


@pytest.fixture
def two_clocks(tmp_path):
    """A first run at 100 Hz over 0-10 s and a second at about 37 Hz over 2-12 s."""
    t1 = np.arange(1001) * 0.01
    t2 = 2.0 + np.arange(371) / 37.0
    first = _write_run(
        tmp_path / "first",
        _columns(t1, x=t1, y=2.0 * t1, z=np.ones_like(t1), psi=_wrap(1.5 * t1)),
        {"kind": "flight log"},
    )
    # x is off by 0.5 m; y by a ramp 0.1 t; z the same; yaw 0.01 rad ahead, wrapped, so
    # that it passes through ±pi between two of the second's samples many times.
    second = _write_run(
        tmp_path / "second",
        _columns(t2, x=t2 + 0.5, y=2.1 * t2, z=np.ones_like(t2), psi=_wrap(1.5 * t2 + 0.01)),
        {"name": "model", "controller": "cascade"},
    )
    return read_run_folder(first), read_run_folder(second), t1


def test_differences_are_taken_on_the_first_clock_over_the_common_span(two_clocks):
    first, second, t1 = two_clocks
    comparison = compare_runs(first, second)
    inside = t1[(t1 >= 2.0) & (t1 <= 2.0 + 370 / 37.0)]
    # No extrapolation: the first's samples before 2 s (where the second has none) are not
    # compared, nor any after the second's last sample (the first ends first here).
    assert (comparison.start, comparison.end) == (2.0, 10.0)
    assert comparison.span_samples == inside.size == 801
    assert comparison.difference("x").rms == pytest.approx(0.5, abs=1e-12)
    assert comparison.difference("x").largest == pytest.approx(0.5, abs=1e-12)
    expected = np.sqrt(np.mean((0.1 * inside) ** 2))
    assert comparison.difference("y").rms == pytest.approx(expected, rel=1e-12)
    assert comparison.difference("y").largest == pytest.approx(1.0, rel=1e-12)
    assert comparison.difference("z").rms == 0.0
    # The yaw through ±pi: interpolated without unwrapping, or compared without wrapping,
    # its difference would be about pi wherever it wraps.
    assert comparison.difference("psi").rms == pytest.approx(0.01, abs=1e-9)
    assert comparison.difference("psi").largest == pytest.approx(0.01, abs=1e-9)
    assert {entry.unit for entry in comparison.channels} == {"m", "rad"}
    assert all(entry.samples == 801 for entry in comparison.channels)


def test_either_order_compares_the_same_span(two_clocks):
    first, second, _ = two_clocks
    reverse = compare_runs(second, first)
    assert (reverse.start, reverse.end) == (2.0, 10.0)
    assert reverse.difference("x").rms == pytest.approx(0.5, abs=1e-12)
    assert reverse.labels == ("simulation model", "flight log first")


def test_gaps_are_left_out_and_quaternion_signs_agree(tmp_path):
    t = np.arange(501) * 0.02
    q = np.column_stack([np.cos(0.05 * t), np.sin(0.05 * t), 0 * t, 0 * t])
    names = ("qw", "qx", "qy", "qz")
    first = _columns(t, x=t, **dict(zip(names, q.T, strict=True)))
    second = _columns(t, x=t + 0.25, **dict(zip(names, -q.T, strict=True)))
    second["x"][100:200] = np.nan  # a dropout of 2 s
    quaternion = {"attitude": "quaternion"}
    one = read_run_folder(_write_run(tmp_path / "one", first, quaternion))
    two = read_run_folder(_write_run(tmp_path / "two", second, quaternion))
    comparison = compare_runs(one, two, attitude="quaternion")
    x = comparison.difference("x")
    # Samples next to the gap interpolate with a NaN neighbour: NaN, left out too.
    assert x.samples == 501 - 100
    assert x.rms == pytest.approx(0.25, abs=1e-12)
    for name in names:
        assert comparison.difference(name).rms == pytest.approx(0.0, abs=1e-12)


def test_runs_with_no_common_span_are_refused(tmp_path):
    t = np.arange(11) * 0.1
    one = read_run_folder(_write_run(tmp_path / "one", _columns(t)))
    two = read_run_folder(_write_run(tmp_path / "two", _columns(t + 5.0)))
    with pytest.raises(ValueError, match="no common span"):
        common_span(one, two)
    assert run_label(one) == "run one"


@pytest.fixture
def log_and_model(tmp_path):
    """The committed log imported at 20 Hz, and a 'simulation' written from it: z 0.25 m
    higher, on a clock 0.05 s later, from 5 s to 25 s only."""
    pytest.importorskip("plotly", reason="quadsim report needs plotly (the view extra)")
    pytest.importorskip("pyulog", reason="quadsim log needs pyulog (the logs extra)")
    log = tmp_path / "log"
    assert main(["log", str(LOG), "--out", str(log), "--rate", "20"]) == 0
    trajectory = read_run_folder(log).trajectory
    keep = (trajectory["t"] >= 5.0) & (trajectory["t"] <= 25.0)
    columns = {name: trajectory[name][keep] for name in trajectory.columns}
    columns["t"] = columns["t"] + 0.05
    columns["z"] = columns["z"] + 0.25
    model = _write_run(tmp_path / "model", columns, {"name": "x500", "controller": "geometric"})
    return log, model


def test_report_overlays_a_simulation_on_a_log_and_the_other_way_round(log_and_model, capsys):
    log, model = log_and_model
    assert main(["report", str(log), "--overlay", str(model)]) == 0
    page = (log / "report.html").read_text(encoding="utf-8")
    assert "solid: flight log log; dotted: simulation x500" in page
    assert '<section id="overlay"><h2>Overlay</h2>' in page
    comparison = compare_runs(read_run_folder(log), read_run_folder(model))
    # The model's run lies inside the log's: the span is the model's.
    t = read_run_folder(model).trajectory["t"]
    assert (comparison.start, comparison.end) == (t[0], t[-1])
    # The clocks are 0.05 s apart: z differs by 0.25 m plus what it moved in 0.05 s.
    assert comparison.difference("z").rms == pytest.approx(0.25, abs=0.05)
    for entry in comparison.channels:
        assert f'data-value="{json.dumps(entry.rms)}"' in page
    out = model / "over_log.html"
    assert main(["report", str(model), "--overlay", str(log), "--out", str(out)]) == 0
    assert "solid: simulation x500; dotted: flight log log" in out.read_text(encoding="utf-8")
    capsys.readouterr()


def _refused(capsys, args, needle: str) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    return err


def test_bad_overlays_are_one_line_exit_2_and_write_nothing(log_and_model, capsys, tmp_path):
    log, model = log_and_model
    before = sorted(p.name for p in log.iterdir())
    _refused(capsys, ["report", str(log), "--overlay", str(tmp_path / "nowhere")], "not a folder")
    empty = tmp_path / "empty"
    empty.mkdir()
    _refused(capsys, ["report", str(log), "--overlay", str(empty)], "not a run's folder")
    late = read_run_folder(model).trajectory
    columns = {name: late[name] for name in late.columns}
    columns["t"] = columns["t"] + 100.0
    later = _write_run(tmp_path / "later", columns)
    _refused(capsys, ["report", str(log), "--overlay", str(later)], "no common span")
    assert sorted(p.name for p in log.iterdir()) == before


def test_a_runs_name_is_text_in_the_overlays_title_legends_and_table(two_clocks):
    pytest.importorskip("plotly", reason="quadsim report needs plotly (the view extra)")
    from quadsim.report.html import difference_table
    from quadsim.report.page_plots import Overlay, time_series_figure

    first, second, _ = two_clocks
    labels = ("flight log first", "simulation <b>x</b> 100%{y}")
    figure = time_series_figure(first.trajectory, overlay=Overlay(second.trajectory, labels))
    # plotly reads tags (and, in a hover template, %{...}) in text: escaped, they show as text.
    assert figure.layout.title.text == (
        "solid: flight log first; dotted: simulation &lt;b&gt;x&lt;/b&gt; 100%{y}"
    )
    dotted = [trace for trace in figure.data if trace.line.dash == "dot"]
    assert dotted and all("<b>" not in trace.name for trace in dotted)
    assert all("&lt;b&gt;x&lt;/b&gt; 100&#37;{y})" in trace.hovertemplate for trace in dotted)
    comparison = dataclasses.replace(compare_runs(first, second), labels=labels)
    table = difference_table(comparison)
    assert "<b>" not in table and "dotted: simulation &lt;b&gt;x&lt;/b&gt;" in table
