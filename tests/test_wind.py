"""Tests for quadsim.physics.wind: event table, deterministic wind, Dryden filters, statistics.

References are independent of the module: analytic gust values, scipy's
``expm``, Lyapunov solvers and quadrature, the forming filters' frequency
response, and Welch spectra of long simulated series.
"""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from numba import njit
from scipy import integrate, linalg, signal

from quadsim._jit.rng import stream_key
from quadsim.physics.wind import (
    TURBULENCE_STREAM,
    WIND_CONSTANT,
    WIND_GUST,
    WIND_STEP,
    DrydenTurbulence,
    Wind,
    WindGust,
    WindStep,
    deterministic_wind,
    dryden_discretisation,
    dryden_initial,
    dryden_output,
    dryden_psd,
    dryden_series,
    dryden_state_space,
    expm,
)

DT = 0.01
N_LONG = 2_000_000
# Correlation times T = L / V = (0.5, 0.5, 0.25) s: the 2e6-sample series spans
# 20 000 s, i.e. 40 000 to 80 000 correlation times (see the tolerances below).
TURBULENCE = DrydenTurbulence(
    sigma=(1.5, 1.0, 0.7), length_scale=(10.0, 10.0, 5.0), airspeed=20.0, seed=11
)


@pytest.fixture(scope="module")
def long_series():
    return dryden_series(TURBULENCE, DT, N_LONG)


@njit(cache=True)
def wind_on_grid(events, times):
    out = np.empty((times.shape[0], 3))
    for k in range(times.shape[0]):
        wx, wy, wz = deterministic_wind(events, times[k])
        out[k, 0] = wx
        out[k, 1] = wy
        out[k, 2] = wz
    return out


@njit(cache=True)
def stationary_samples(p_inf_chol, c, keys):
    out = np.empty((keys.shape[0], 3))
    for j in range(keys.shape[0]):
        gu, gv, gw = dryden_output(dryden_initial(p_inf_chol, keys[j]), c)
        out[j, 0] = gu
        out[j, 1] = gv
        out[j, 2] = gw
    return out


# --- Event table -----------------------------------------------------------------
def test_event_table_rows_and_round_trip():
    wind = Wind(
        constant=(1.0, -2.0, 0.5),
        steps=(WindStep(2.0, (0.0, 3.0, 0.0)), WindStep(5.0, (-1.0, 0.0, 0.25))),
        gusts=(WindGust(1.0, 4.0, (2.0, 0.0, -1.0)),),
        turbulence=TURBULENCE,
    )
    table = wind.event_table()
    assert table.dtype == np.float64
    expected = np.array(
        [
            [WIND_CONSTANT, 0.0, 0.0, 1.0, -2.0, 0.5],
            [WIND_STEP, 2.0, 0.0, 0.0, 3.0, 0.0],
            [WIND_STEP, 5.0, 0.0, -1.0, 0.0, 0.25],
            [WIND_GUST, 1.0, 4.0, 2.0, 0.0, -1.0],
        ]
    )
    np.testing.assert_array_equal(table, expected)
    assert Wind.from_event_table(table, TURBULENCE) == wind


def test_event_table_omits_a_zero_constant_and_is_never_one_dimensional():
    assert Wind().event_table().shape == (0, 6)  # [kind, t0, duration, ax, ay, az]
    table = Wind(steps=[WindStep(1.0, (1.0, 0.0, 0.0))]).event_table()
    assert table.shape == (1, 6) and table[0, 0] == WIND_STEP
    assert Wind.from_event_table(np.zeros((0, 6))) == Wind()
    with pytest.raises(ValueError, match="unknown kind"):
        Wind.from_event_table(np.array([[7.0, 0, 0, 0, 0, 0]]))


# --- Deterministic wind ------------------------------------------------------------
def test_step_is_zero_before_and_full_from_its_time():
    events = Wind(steps=(WindStep(2.0, (1.0, -2.0, 3.0)),)).event_table()
    assert deterministic_wind(events, 1.999) == (0.0, 0.0, 0.0)
    assert deterministic_wind(events, 2.0) == (1.0, -2.0, 3.0)
    assert deterministic_wind(events, 100.0) == (1.0, -2.0, 3.0)
    assert deterministic_wind(Wind().event_table(), 3.0) == (0.0, 0.0, 0.0)


def test_gust_matches_the_one_minus_cosine_shape():
    start, duration, amplitude = 1.0, 4.0, (2.0, -1.0, 0.5)
    events = Wind(gusts=(WindGust(start, duration, amplitude),)).event_table()
    for t in (0.0, start - 1e-9, start, start + duration, start + duration + 1e-9, 50.0):
        np.testing.assert_allclose(deterministic_wind(events, t), 0.0, atol=1e-15)
    # Peak A at mid-duration, A/2 at a quarter and three quarters of the duration.
    np.testing.assert_allclose(deterministic_wind(events, start + duration / 2), amplitude)
    half = tuple(a / 2 for a in amplitude)
    np.testing.assert_allclose(deterministic_wind(events, start + duration / 4), half)
    np.testing.assert_allclose(deterministic_wind(events, start + 3 * duration / 4), half)
    # Between those points, the analytic formula.
    t = start + 0.3
    factor = 0.5 * (1.0 - math.cos(2.0 * math.pi * 0.3 / duration))
    np.testing.assert_allclose(deterministic_wind(events, t), [factor * a for a in amplitude])


def test_constant_steps_and_gusts_superpose_in_compiled_code():
    constant = np.array([1.0, 0.5, -0.2])
    step = np.array([0.0, 2.0, 0.0])
    gust_a = np.array([3.0, 0.0, 1.0])
    gust_b = np.array([-1.0, 1.0, 0.0])
    wind = Wind(
        constant=tuple(constant),
        steps=(WindStep(1.5, tuple(step)),),
        gusts=(WindGust(1.0, 2.0, tuple(gust_a)), WindGust(2.0, 0.5, tuple(gust_b))),
    )
    times = np.linspace(0.0, 4.0, 401)
    got = wind_on_grid(wind.event_table(), times)

    def gust(t, t0, d, a):
        inside = (t >= t0) & (t <= t0 + d)
        return np.where(inside, 0.5 * (1 - np.cos(2 * np.pi * (t - t0) / d)), 0.0)[:, None] * a

    expected = (
        constant
        + (times >= 1.5)[:, None] * step
        + gust(times, 1.0, 2.0, gust_a)
        + gust(times, 2.0, 0.5, gust_b)
    )
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14)


# --- Linear algebra ----------------------------------------------------------------
def _expm_cases():
    rng = np.random.default_rng(3)
    skew = np.array([[0.0, -3.0, 2.0], [3.0, 0.0, -1.0], [-2.0, 1.0, 0.0]])
    return {
        "random": rng.normal(size=(4, 4)),
        "random_large_norm": 4.0 * rng.normal(size=(3, 3)),
        "rotation_generator": skew,
        "nilpotent": np.array([[0.0, 1.0, 5.0], [0.0, 0.0, 2.0], [0.0, 0.0, 0.0]]),
        "stable_filter": dryden_state_space(TURBULENCE).a[1] * 0.7,
        "zero": np.zeros((2, 2)),
    }


@pytest.mark.parametrize(("name", "matrix"), list(_expm_cases().items()))
def test_expm_matches_scipy(name, matrix):
    reference = linalg.expm(matrix)
    error = np.linalg.norm(expm(matrix) - reference) / np.linalg.norm(reference)
    assert error < 1e-12, name


def test_discretisation_is_exact():
    model = dryden_state_space(TURBULENCE)
    arrays = dryden_discretisation(TURBULENCE, DT)
    for i in range(3):
        a, b = model.a[i], model.b[i]
        np.testing.assert_allclose(arrays.phi[i], linalg.expm(a * DT), rtol=1e-13, atol=1e-16)
        # Van Loan's Q_d against direct quadrature of e^{a t} b b^T e^{a^T t}.
        q_ref, _ = integrate.quad_vec(
            lambda t, a=a, b=b: linalg.expm(a * t) @ np.outer(b, b) @ linalg.expm(a.T * t),
            0.0,
            DT,
            epsabs=0.0,
            epsrel=1e-12,
        )
        chol = arrays.chol[i]
        np.testing.assert_allclose(chol @ chol.T, q_ref, rtol=1e-9, atol=1e-18)
        assert chol[0, 1] == 0.0  # lower triangular
        # The stationary covariance solves the discrete Lyapunov equation ...
        p_inf = arrays.p_inf_chol[i] @ arrays.p_inf_chol[i].T
        p_ref = linalg.solve_discrete_lyapunov(arrays.phi[i], chol @ chol.T)
        np.testing.assert_allclose(p_inf, p_ref, rtol=1e-9)
        # ... equals the continuous one (exact discretisation) ...
        p_cont = linalg.solve_continuous_lyapunov(a, -np.outer(b, b))
        np.testing.assert_allclose(p_inf, p_cont, rtol=1e-9)
        # ... and gives the output variance sigma^2.
        c = arrays.c[i]
        assert c @ p_inf @ c == pytest.approx(TURBULENCE.sigma[i] ** 2, rel=1e-9)


def test_forming_filters_have_the_dryden_spectra():
    # With unit-intensity white noise, the one-sided PSD (rad/s) of y = c s is
    # |G(j omega)|^2 / pi, G = c (j omega - a)^-1 b: independent of the simulation.
    model = dryden_state_space(TURBULENCE)
    omega = np.geomspace(1e-3, 1e3, 25)
    psd = dryden_psd(TURBULENCE, omega)
    for i in range(3):
        gain = np.array(
            [
                model.c[i] @ np.linalg.solve(1j * w * np.eye(2) - model.a[i], model.b[i])
                for w in omega
            ]
        )
        np.testing.assert_allclose(np.abs(gain) ** 2 / np.pi, psd[i], rtol=1e-12)
        # The spectra integrate to sigma^2.
        area, _ = integrate.quad(lambda w, i=i: dryden_psd(TURBULENCE, w)[i, 0], 0.0, np.inf)
        assert area == pytest.approx(TURBULENCE.sigma[i] ** 2, rel=1e-8)


def test_zero_sigma_axis_is_silent():
    turbulence = DrydenTurbulence((0.0, 1.0, 0.0), (10.0, 10.0, 5.0), 20.0, seed=4)
    arrays = dryden_discretisation(turbulence, DT)
    for axis in (0, 2):
        assert np.all(arrays.chol[axis] == 0.0) and np.all(arrays.p_inf_chol[axis] == 0.0)
    series = dryden_series(turbulence, DT, 10_000)
    assert np.all(series[:, [0, 2]] == 0.0)
    assert series[:, 1].std() > 0.5


# --- Statistics of the series --------------------------------------------------------
def test_variance_matches_sigma_squared(long_series):
    # The relative standard error of a sample variance over a span S much longer
    # than the correlation time is sqrt(2 int rho^2 dtau / S): int rho^2 = T for
    # the u axis (rho = e^{-tau/T}) and 5 T / 8 for v and w
    # (rho = (1 - tau/(2T)) e^{-tau/T}). With S = 20 000 s that is 0.71 %, 0.56 %
    # and 0.40 %, so 5 % is at least 7 standard errors.
    variance = long_series.var(axis=0)
    relative_error = variance / np.square(TURBULENCE.sigma) - 1.0
    assert np.all(np.abs(relative_error) < 0.05), relative_error
    assert np.all(np.abs(long_series.mean(axis=0)) < 0.05 * np.array(TURBULENCE.sigma))


def _band_errors(series, model_psd, low):
    """Mean relative error of the Welch PSD against ``model_psd`` per log-spaced band."""
    # 2^14-sample segments (164 s, d omega = 0.038 rad/s) give about 240 averaged
    # segments, so a single bin has about 6.5 % standard error and a band of
    # several bins less; 10 bands from V/(10 L) to a tenth of Nyquist.
    f, s = signal.welch(series, fs=1.0 / DT, nperseg=2**14)
    omega = 2.0 * np.pi * f
    phi = s / (2.0 * np.pi)  # one-sided per Hz -> one-sided per rad/s
    edges = np.geomspace(low, 0.1 * np.pi / DT, 11)
    errors = []
    for lo, hi in itertools.pairwise(edges):
        band = (omega >= lo) & (omega < hi)
        assert band.sum() >= 3
        errors.append(np.mean(phi[band] / model_psd(omega[band])) - 1.0)
    return np.array(errors)


def test_spectrum_matches_dryden_on_every_axis(long_series):
    # Tolerance 15 % per band: over 12 seeds the worst of the 30 band errors was
    # 4-9 %. Aliasing of the exactly sampled process adds < 0.5 % below a tenth
    # of Nyquist.
    worst = []
    for axis in range(3):
        low = TURBULENCE.airspeed / (10.0 * TURBULENCE.length_scale[axis])
        errors = _band_errors(
            long_series[:, axis], lambda w, axis=axis: dryden_psd(TURBULENCE, w)[axis], low
        )
        assert np.all(np.abs(errors) < 0.15), (axis, errors)
        worst.append(np.abs(errors).max())
    # The test tells the forms apart: u's spectrum is not of the v/w form and
    # v's is not of the u form (with the same sigma and L).
    swapped = DrydenTurbulence(
        (TURBULENCE.sigma[1], TURBULENCE.sigma[0], 0.0),
        (TURBULENCE.length_scale[1], TURBULENCE.length_scale[0], 1.0),
        TURBULENCE.airspeed,
    )
    low = TURBULENCE.airspeed / (10.0 * TURBULENCE.length_scale[0])
    u_as_v = _band_errors(long_series[:, 0], lambda w: dryden_psd(swapped, w)[1], low)
    v_as_u = _band_errors(long_series[:, 1], lambda w: dryden_psd(swapped, w)[0], low)
    assert np.abs(u_as_v).max() > 0.5 and np.abs(v_as_u).max() > 0.3


def test_initial_state_is_stationary():
    # Across many seeds, sample 0 already has variance sigma^2 (standard error
    # sqrt(2 / n) = 1 % for n = 20 000; bound 5 %) and so has a later sample.
    n = 20_000
    arrays = dryden_discretisation(TURBULENCE, DT)
    keys = np.array([stream_key(seed, TURBULENCE_STREAM) for seed in range(n)], dtype=np.uint64)
    first = stationary_samples(arrays.p_inf_chol, arrays.c, keys)
    sigma2 = np.square(TURBULENCE.sigma)
    assert np.all(np.abs(first.var(axis=0) / sigma2 - 1.0) < 0.05)
    m = 2000
    later = np.array([dryden_series(replace(TURBULENCE, seed=s), DT, 30)[-1] for s in range(m)])
    assert np.all(np.abs(later.var(axis=0) / sigma2 - 1.0) < 5.0 * math.sqrt(2.0 / m))


# --- Determinism -------------------------------------------------------------------
def test_series_is_reproducible_and_seed_dependent():
    a = dryden_series(TURBULENCE, DT, 5000)
    b = dryden_series(replace(TURBULENCE), DT, 5000)
    np.testing.assert_array_equal(a, b)
    other = dryden_series(replace(TURBULENCE, seed=12), DT, 5000)
    assert not np.any(a == other)
    # Sample k does not depend on the length of the run.
    np.testing.assert_array_equal(dryden_series(TURBULENCE, DT, 10_000)[:5000], a)
    assert dryden_series(TURBULENCE, DT, 0).shape == (0, 3)


# --- Validation ----------------------------------------------------------------------
TURBULENCE_ARGS = {"sigma": (1.0, 1.0, 1.0), "length_scale": (10.0, 10.0, 5.0), "airspeed": 5.0}


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: WindGust(0.0, -1.0, (1.0, 0.0, 0.0)), "WindGust.duration"),
        (lambda: WindGust(0.0, 0.0, (1.0, 0.0, 0.0)), "WindGust.duration"),
        (lambda: WindGust(math.nan, 1.0, (1.0, 0.0, 0.0)), "WindGust.start"),
        (lambda: WindGust(0.0, 1.0, (1.0, math.inf, 0.0)), "WindGust.amplitude.y"),
        (lambda: WindStep(math.inf, (1.0, 0.0, 0.0)), "WindStep.time"),
        (lambda: WindStep(0.0, (1.0, 0.0)), "WindStep.velocity"),
        (lambda: Wind(constant=(0.0, 0.0, math.nan)), "Wind.constant.z"),
        (lambda: Wind(steps=(WindGust(0.0, 1.0, (0, 0, 0)),)), r"Wind.steps\[0\]"),
        (lambda: Wind(turbulence="strong"), "Wind.turbulence"),
        (lambda: DrydenTurbulence(**{**TURBULENCE_ARGS, "airspeed": 0.0}), "airspeed"),
        (lambda: DrydenTurbulence(**{**TURBULENCE_ARGS, "sigma": (1, -0.1, 1)}), "sigma.v"),
        (
            lambda: DrydenTurbulence(**{**TURBULENCE_ARGS, "length_scale": (1, 1, 0)}),
            "length_scale.w",
        ),
        (
            lambda: DrydenTurbulence(**{**TURBULENCE_ARGS, "sigma": (math.nan, 1, 1)}),
            "sigma.u",
        ),
        (lambda: DrydenTurbulence(**TURBULENCE_ARGS, seed=-1), "DrydenTurbulence.seed"),
        (lambda: DrydenTurbulence(**TURBULENCE_ARGS, seed=1.5), "DrydenTurbulence.seed"),
        (lambda: dryden_discretisation(DrydenTurbulence(**TURBULENCE_ARGS), 0.0), "dt"),
        (lambda: dryden_series(DrydenTurbulence(**TURBULENCE_ARGS), 0.01, -1), "n"),
    ],
)
def test_invalid_values_raise_naming_the_field(build, field):
    with pytest.raises(ValueError, match=field):
        build()
