"""The Allan deviation and its noise fit against an independent library (allantools) and
against records of known noise (numpy, fixed seeds); ``quadsim allan`` on files.

Tolerances follow from the statistics: the deviation at tau = m / rate of an n-sample
record is known to a relative ``1 / sqrt(2 (n / m - 1))`` (El-Sheimy et al. 2008, eq. 8).
"""

from __future__ import annotations

import math
import os
import tomllib

import numpy as np
import pytest

from cli_helpers import run_cli, stderr_lines
from quadsim.analysis.allan import (
    BIAS_FLOOR,
    allan_deviation,
    default_taus,
    fit_noise,
    local_slopes,
    noise_toml,
    random_walk_step_std,
    white_noise_std,
)

RATE = 100.0  # Hz
N = 1.0e-3  # rad/s/sqrt(Hz), a white noise density
K = 2.0e-4  # rad/s*sqrt(Hz), a bias random walk


def _white(rng, samples, rate=RATE, density=N):
    return rng.standard_normal(samples) * white_noise_std(density, rate)


def _walk(rng, samples, rate=RATE, random_walk=K):
    return np.cumsum(rng.standard_normal(samples)) * random_walk_step_std(random_walk, rate)


def _allantools():
    """allantools, which `make test` installs; without it a skip, but a failure in CI."""
    try:
        import allantools
    except ImportError:
        reason = "allantools is missing (pip install --no-deps 'allantools>=2019.9')"
        if os.environ.get("CI"):
            pytest.fail(f"{reason}; in CI it must run (make test installs it)")
        pytest.skip(reason)
    return allantools


def test_the_overlapping_deviation_equals_allantools_oadev():
    allantools = _allantools()
    rng = np.random.default_rng(1)
    samples = _white(rng, 20_000) + _walk(rng, 20_000)
    ours = allan_deviation(samples, RATE)
    taus, adev, _, _ = allantools.oadev(samples, rate=RATE, data_type="freq", taus=ours.tau)
    np.testing.assert_allclose(taus, ours.tau, rtol=1e-12)
    np.testing.assert_allclose(ours.adev, adev, rtol=1e-10, atol=0.0)
    # Three axes at once are three records.
    axes = np.column_stack([samples, 2.0 * samples, samples[::-1]])
    np.testing.assert_allclose(
        allan_deviation(axes, RATE).adev,
        np.column_stack([ours.adev, 2.0 * ours.adev, allan_deviation(samples[::-1], RATE).adev]),
        rtol=1e-12,
    )


def test_the_default_taus_are_whole_samples_about_ten_per_decade():
    taus = default_taus(100_000, RATE)
    m = taus * RATE
    np.testing.assert_allclose(m, np.round(m), rtol=1e-12)
    assert m[0] == 1 and m[-1] == 100_000 // 9
    assert 35 <= taus.size <= 41  # 4 decades, fewer at the start where m rounds together
    assert np.all(np.diff(m) > 0)


def test_white_noise_std_is_the_two_sided_density_by_welch():
    """Independent of the Allan deviation: white noise of sample std N sqrt(fs) has the
    two-sided power spectral density N^2 (Welch's estimate, averaged over its band)."""
    from scipy import signal

    rng = np.random.default_rng(2)
    record = _white(rng, 400_000)
    _, psd = signal.welch(record, fs=RATE, nperseg=4096, return_onesided=False)
    assert np.mean(psd) == pytest.approx(N**2, rel=0.02)


def test_white_noise_gives_its_density_and_the_slope_minus_half():
    rng = np.random.default_rng(3)
    result = allan_deviation(_white(rng, 200_000), RATE)
    fit = fit_noise(result)
    # Fitted over the well-determined short cluster times (thousands of clusters): 5 %.
    assert fit.noise_density.value == pytest.approx(N, rel=0.05)
    slopes = local_slopes(result)
    # Where the deviation is known to 2 % (1000 clusters or more) the slope is -1/2 to 0.05.
    well = result.clusters >= 1000
    assert np.nanmax(np.abs(slopes[well] + 0.5)) < 0.05
    # No random walk and no floor in white noise: said, not guessed.
    assert fit.random_walk.value is None and "random walk" in fit.random_walk.reason
    assert fit.bias_instability.value is None and "beyond the record" in fit.bias_instability.reason


def test_a_random_walk_gives_its_coefficient_the_slope_plus_half_and_the_floor():
    """n = 10^6 samples at 100 Hz: the +1/2 line is fitted over taus of 30-1000 s, that is
    10^4 / tau = 330-10 clusters, each known to 4-24 %; their mean to about 5 %: 12 %."""
    rng = np.random.default_rng(4)
    samples = 1_000_000
    result = allan_deviation(_white(rng, samples) + _walk(rng, samples), RATE)
    fit = fit_noise(result)
    assert fit.noise_density.value == pytest.approx(N, rel=0.05)
    assert fit.random_walk.value == pytest.approx(K, rel=0.12)
    slopes = local_slopes(result)
    assert np.any(np.abs(slopes + 0.5) < 0.05) and np.any(np.abs(slopes - 0.5) < 0.05)
    # The floor of N / sqrt(tau) (+) K sqrt(tau / 3) is sqrt(2 N K / sqrt(3)), at
    # tau = sqrt(3) N / K = 8.7 s (1150 clusters, 2 %); B is it over sqrt(2 ln 2 / pi).
    floor = math.sqrt(2.0 * N * K / math.sqrt(3.0))
    assert fit.bias_instability.value == pytest.approx(floor / 0.6643, rel=0.05)
    assert pytest.approx(0.6643, abs=1e-4) == BIAS_FLOOR  # sqrt(2 ln 2 / pi)
    text = noise_toml(fit, unit="rad/s")
    table = tomllib.loads(text)
    assert set(table) == {"noise_density", "bias_instability", "random_walk"}
    for key, value in table.items():
        assert value == pytest.approx(getattr(fit, key).value, rel=1e-5)  # 6 digits written


def test_a_low_pass_filtered_white_noise_still_gives_its_density_where_the_std_does_not():
    """A real sensor's anti-alias filter: first order at fs / 10. Its shortest cluster
    times are not white; N is fitted where the slope is -1/2. The variance of the filtered
    noise is about N^2 pi fc (not N^2 fs), so a density from the std is about half N."""
    from scipy import signal

    rng = np.random.default_rng(5)
    rate = 1000.0
    b, a = signal.butter(1, rate / 10.0, fs=rate)
    record = signal.lfilter(b, a, _white(rng, 400_000, rate=rate))
    fit = fit_noise(allan_deviation(record, rate))
    assert fit.noise_density.value == pytest.approx(N, rel=0.05)
    assert fit.noise_density.taus[0] > 10.0 / rate  # the bent short taus are left out
    naive = np.std(record) / math.sqrt(rate)  # std = N sqrt(fs) for unfiltered white noise
    assert abs(naive / N - 1.0) > 0.3


def test_a_short_record_says_which_terms_it_does_not_show():
    rng = np.random.default_rng(6)
    fit = fit_noise(allan_deviation(_white(rng, 2_000) + _walk(rng, 2_000), RATE))
    assert fit.random_walk.value is None
    assert "does not show the random walk" in fit.random_walk.reason
    text = noise_toml(fit)
    assert "# random_walk: not determined" in text
    assert set(tomllib.loads(text)) <= {"noise_density", "bias_instability"}


@pytest.mark.parametrize(
    ("samples", "rate", "taus", "message"),
    [
        (np.zeros(50), RATE, None, "at least 100 samples"),
        (np.r_[np.zeros(200), np.nan], RATE, None, "sample 200 is not a finite"),
        (np.zeros((200, 2, 2)), RATE, None, "shape"),
        (np.zeros(200), 0.0, None, "positive number of Hz"),
        (np.zeros(200), RATE, [0.015], "whole number"),
        (np.zeros(200), RATE, [0.02, 0.01], "increase"),
        (np.zeros(200), RATE, [1.5], "longer than half"),
    ],
)
def test_bad_records_are_refused(samples, rate, taus, message):
    with pytest.raises(ValueError, match=message):
        allan_deviation(samples, rate, taus=taus)


def _csv(path, t, columns: dict):
    """A CSV file of the time column ``t`` and ``columns``, full precision."""
    names = ",".join(["t", *columns])
    table = np.column_stack([t, *columns.values()])
    np.savetxt(path, table, delimiter=",", header=names, comments="", fmt="%.17g")
    return path


def test_cli_prints_the_toml_lines_and_writes_the_figure(tmp_path):
    rng = np.random.default_rng(7)
    samples = 50_000
    t = np.arange(samples) / RATE
    record = _csv(tmp_path / "imu.csv", t, {"gx": _white(rng, samples) + _walk(rng, samples)})
    figure = tmp_path / "figs" / "allan.png"
    done = run_cli("allan", str(record), "--column", "gx", "--unit", "rad/s", "--out", str(figure))
    assert done.returncode == 0, done.stderr
    table = tomllib.loads(done.stdout[done.stdout.index("noise_density =") :].split("wrote")[0])
    assert table["noise_density"] == pytest.approx(N, rel=0.05)
    assert "rad/s/sqrt(Hz)" in done.stdout
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A second run replaces its own figure; a user's file is refused without --force.
    again = run_cli("allan", str(record), "--column", "gx", "--out", str(figure))
    assert again.returncode == 0, again.stderr
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"not quadsim's")
    refused = run_cli("allan", str(record), "--column", "gx", "--out", str(mine))
    assert refused.returncode == 2 and mine.read_bytes() == b"not quadsim's"


def test_cli_reads_a_run_folders_trajectory(tmp_path):
    rng = np.random.default_rng(8)
    t = np.arange(1000) / RATE
    folder = tmp_path / "run"
    folder.mkdir()
    _csv(folder / "trajectory.csv", t, {"x": t, "p": _white(rng, 1000)})
    done = run_cli("allan", str(folder), "--column", "p")
    assert done.returncode == 0, done.stderr
    assert "trajectory.csv: p, 1000 samples at 100 Hz" in done.stdout


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "no such file or folder"),
        ("no_t", "no time column 't'"),
        ("column", "no column 'gz'; the columns are t, gx"),
        ("decreasing", "t does not increase at row"),
        ("gap", "t is not uniform"),
        ("short", "needs at least 100"),
        ("nan", "gx is nan in row 52"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, case, message):
    t = np.arange(300) / RATE
    gx = np.sin(t)
    path = tmp_path / "imu.csv"
    column = "gx"
    if case == "no_t":
        np.savetxt(path, np.column_stack([t, gx]), delimiter=",", header="time,gx", comments="")
    elif case == "column":
        _csv(path, t, {"gx": gx})
        column = "gz"
    elif case == "decreasing":
        _csv(path, np.r_[t[:10], t[8:]], {"gx": np.r_[gx[:10], gx[8:]]})
    elif case == "gap":
        _csv(path, np.r_[t[:10], t[11:]], {"gx": np.r_[gx[:10], gx[11:]]})
    elif case == "short":
        _csv(path, t[:20], {"gx": gx[:20]})
    elif case == "nan":
        _csv(path, t, {"gx": np.where(np.arange(300) == 50, np.nan, gx)})
    done = run_cli("allan", str(path), "--column", column)
    lines = stderr_lines(done)
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith("quadsim: error: "), done.stderr
    assert message in lines[0]
    assert "Traceback" not in done.stderr


def test_cli_refuses_a_cell_that_is_not_a_number_and_a_figure_not_png(tmp_path, capsys):
    """In this process (the child's path is the one above): the same one line and status."""
    from quadsim.cli import main

    path = tmp_path / "imu.csv"
    path.write_text("t,gx\n0,1\n0.01,one\n", "utf-8")
    assert main(["allan", str(path), "--column", "gx"]) == 2
    assert capsys.readouterr().err.startswith(f"quadsim: error: {path}: ")
    _csv(path, np.arange(300) / RATE, {"gx": np.zeros(300)})
    assert main(["allan", str(path), "--column", "gx", "--out", str(tmp_path / "f.jpg")]) == 2
    assert "must end in .png" in capsys.readouterr().err
    assert not (tmp_path / "f.jpg").exists()
