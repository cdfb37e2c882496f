"""The ESKF's consistency over a Monte Carlo, and the NEES helpers (quadsim.analysis.consistency).

200 runs of the analytic flight of tests/estimation_flight.py for each configuration
(motion capture at 100 Hz; GPS position and velocity at 10 Hz, barometer and magnetometer at
50 Hz), the IMU at 500 Hz, seeded. A consistent filter's average NEES over the runs lies in
its 95 % chi-square band at each checked time, and its error's spread over the runs matches
the standard deviations it reports.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

import estimation_flight as flight_data
from quadsim.analysis.consistency import chi_square_band, nees

RUNS = 200
#: Times checked (s): the prior, then four points of the 5 s flight.
CHECK_TIMES = (0.0, 1.25, 2.5, 3.75, 5.0)
#: Sample standard deviation over 200 runs against sqrt(diag P): its own relative spread is
#: about 1 / sqrt(2 x 200) = 5 %, so 20 % is four of them.
STD_TOLERANCE = 0.20


def test_the_imu_increments_match_the_analytic_rates_and_specific_force():
    """The flight's IMU (each period's increments) against the analytic derivatives."""
    truth = flight_data.truth()
    dt = 1.0 / flight_data.IMU_RATE
    middle = truth.t[:-1] + 0.5 * dt
    # Midpoint values: the increments are second-order accurate there.
    assert np.max(np.abs(truth.gyro[:-1] - flight_data.body_rates(middle))) < 1e-6
    _, _, acceleration = flight_data.position(middle)
    earth = truth.rotation[:-1].apply(truth.accel[:-1]) + np.array([0.0, 0.0, -flight_data.G])
    assert np.max(np.abs(earth - acceleration)) < 1e-6
    assert np.allclose(truth.rotation.as_matrix()[:, :, 2] @ [0.0, 0.0, 1.0],
                       np.cos(flight_data.euler(truth.t)[0][1]) *
                       np.cos(flight_data.euler(truth.t)[0][2]))  # fmt: skip


@pytest.mark.parametrize("config", [flight_data.MOCAP, flight_data.GPS_BARO_MAG],
                         ids=lambda c: c.name)  # fmt: skip
def test_eskf_nees_lies_in_its_chi_square_band_and_its_std_matches_p(config):
    truth = flight_data.truth()
    rng = np.random.default_rng(2026)
    n = truth.t.size
    rows = [round(t * flight_data.IMU_RATE) for t in CHECK_TIMES]
    buffers = (np.empty((n, 16)), np.empty((n, 15, 15)))
    values = np.empty((RUNS, len(rows)))
    final_errors = np.empty((RUNS, 15))
    final_variances = np.empty((RUNS, 15))
    for run in range(RUNS):
        errors, covariances = flight_data.simulate_run(truth, config, rng, buffers)
        values[run] = nees(errors[rows], covariances[rows])
        final_errors[run] = errors[-1]
        final_variances[run] = np.diag(covariances[-1])
    low, high = chi_square_band(15, RUNS)
    average = values.mean(axis=0)
    assert np.all((low < average) & (average < high)), (average, (low, high))
    # The errors' spread against the filter's own: the mean of the runs' variances (P
    # depends on the run only through the linearisation point, a little).
    ratio = final_errors.std(axis=0) / np.sqrt(final_variances.mean(axis=0))
    assert np.all(np.abs(ratio - 1.0) < STD_TOLERANCE), ratio
    # And the errors are unbiased: each mean within four standard errors of zero.
    assert np.all(np.abs(final_errors.mean(axis=0)) < 4.0 * np.sqrt(final_variances.mean(0) / RUNS))


def test_an_overconfident_filter_fails_the_band():
    """The check has power: the same runs scored against P / 2 leave the band."""
    truth = flight_data.truth()
    rng = np.random.default_rng(1)
    values = []
    for _ in range(50):
        errors, covariances = flight_data.simulate_run(truth, flight_data.MOCAP, rng)
        values.append(nees(errors[-1], covariances[-1] / 2.0))
    _low, high = chi_square_band(15, 50)
    assert np.mean(values) > high


def test_nees_is_the_quadratic_form_of_the_inverse():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 6, 6))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(6)
    e = rng.standard_normal((4, 6))
    expected = [e[i] @ np.linalg.inv(P[i]) @ e[i] for i in range(4)]
    assert np.allclose(nees(e, P), expected, rtol=1e-12)
    # A rotation-vector error of one standard deviation on one axis of an isotropic P is 1.
    assert nees(Rotation.from_rotvec([0.01, 0, 0]).as_rotvec(), 1e-4 * np.eye(3)) == pytest.approx(
        1.0
    )


def test_chi_square_band_is_the_tables_interval():
    # chi-square table, 15 degrees of freedom: 6.262 and 27.488 at 2.5 % and 97.5 %.
    low, high = chi_square_band(15, 1)
    assert low == pytest.approx(6.262, abs=5e-4)
    assert high == pytest.approx(27.488, abs=5e-4)
    low, high = chi_square_band(15, 200)
    assert (low, high) == (pytest.approx(chi2.ppf(0.025, 3000) / 200),
                           pytest.approx(chi2.ppf(0.975, 3000) / 200))  # fmt: skip
    with pytest.raises(ValueError, match="chi_square_band"):
        chi_square_band(15, 0)
