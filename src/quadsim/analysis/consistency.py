"""Consistency of an estimator: the NEES and its chi-square band (Bar-Shalom et al. 2001, §5.4).

The normalised estimation error squared of an n-dimensional error e with covariance P is
ε = eᵀ P⁻¹ e. For a consistent filter it is chi-square with n degrees of freedom; the
average over M independent runs, ε̄ = Σ ε / M, is chi-square with n M degrees of freedom
over M, so a two-sided interval of probability 1 - α is
[χ²_{nM}(α/2) / M, χ²_{nM}(1 - α/2) / M] (Bar-Shalom, Li and Kirubarajan, "Estimation with
Applications to Tracking and Navigation", 2001, §5.4.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.engine.estimating import C_COVARIANCE, C_ERROR, ESTIMATE_COLUMNS, N_NAVIGATION


def nees(error, P) -> np.ndarray:
    """ε = eᵀ P⁻¹ e for each error vector and covariance, by a Cholesky solve.

    Parameters
    ----------
    error : array_like, shape (..., n)
        Estimation errors (estimate minus truth, in the units of P's square root).
    P : array_like, shape (..., n, n)
        Their covariances, symmetric positive definite; broadcast against ``error``.

    Returns
    -------
    ndarray, shape (...)
        The NEES of each error (dimensionless).
    """
    error = np.asarray(error, dtype=float)
    L = np.linalg.cholesky(np.asarray(P, dtype=float))
    # Solving L z = e gives |z|² = eᵀ (L Lᵀ)⁻¹ e without forming P⁻¹.
    z = np.linalg.solve(L, error[..., None])[..., 0]
    return np.sum(z * z, axis=-1)


def chi_square_band(dimension: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """The interval in which the average NEES of ``runs`` runs lies with ``probability``.

    Parameters
    ----------
    dimension : int
        n, the error's dimension.
    runs : int
        M, the number of independent runs averaged.
    probability : float
        1 - α, the two-sided interval's probability.

    Returns
    -------
    (float, float)
        (χ²_{nM}(α/2) / M, χ²_{nM}(1 - α/2) / M).
    """
    from scipy.stats import chi2  # scipy.stats takes 0.3 s to import: only when asked

    if dimension < 1 or runs < 1 or not 0.0 < probability < 1.0:
        raise ValueError(
            f"chi_square_band: dimension and runs must be >= 1 and probability in (0, 1), "
            f"got {dimension}, {runs}, {probability}"
        )
    alpha = 1.0 - probability
    dof = dimension * runs
    return float(chi2.ppf(alpha / 2.0, dof) / runs), float(chi2.ppf(1.0 - alpha / 2.0, dof) / runs)


#: The navigation error a flight's estimate is scored on: position, velocity, attitude.
NAVIGATION_DIMENSION = N_NAVIGATION


@dataclass(frozen=True)
class EstimationMetrics:
    """How well a flight's estimator did against the truth, and whether it knew it.

    Attributes
    ----------
    samples : int
        IMU samples scored (from ``settle`` on).
    position_rms, velocity_rms, attitude_rms : float
        RMS over the samples of the norm of the position (m), velocity (m/s) and attitude
        (rad, the rotation vector's angle) errors; NaN for what the estimator does not
        estimate (an attitude filter's position and velocity).
    position_rms_axis : tuple of float
        RMS of the position error per Earth axis (m).
    nees_dimension : int
        The errors the NEES scores: those the estimator has a covariance of (9 for the
        ESKF, the attitude's 3 for the MEKF, none for Mahony's filter).
    nees_mean : float
        Mean over the samples of the NEES of those errors (NaN if none).
    nees_band : tuple of float
        The per-sample 95 % chi-square interval of that NEES (``nees_dimension`` degrees
        of freedom).
    inside : float
        Fraction of the samples whose NEES lies inside ``nees_band`` (about 0.95 for a
        consistent filter).
    """

    samples: int
    position_rms: float
    velocity_rms: float
    attitude_rms: float
    position_rms_axis: tuple[float, float, float]
    nees_dimension: int
    nees_mean: float
    nees_band: tuple[float, float]
    inside: float


def navigation_errors(estimate: dict) -> tuple[np.ndarray, np.ndarray]:
    """The nine navigation errors (n, 9) and their covariances (n, 9, 9) of a flight's
    estimate log (:attr:`quadsim.sim.result.SimulationResult.estimate`, whose columns are
    :data:`quadsim.engine.estimating.ESTIMATE_COLUMNS`)."""
    n = NAVIGATION_DIMENSION
    names = ESTIMATE_COLUMNS[C_ERROR : C_ERROR + n]
    error = np.column_stack([estimate[name] for name in names])
    P = np.empty((error.shape[0], n, n))
    column = iter(ESTIMATE_COLUMNS[C_COVARIANCE:])
    for i in range(n):
        for j in range(i + 1):
            P[:, i, j] = P[:, j, i] = estimate[next(column)]
    return error, P


def scored_errors(P: np.ndarray) -> np.ndarray:
    """The indices of the navigation errors an estimator has a covariance of (all nine for
    the ESKF, the attitude's for the MEKF, none for Mahony's filter), from the covariances
    ``P`` (n, 9, 9) of :func:`navigation_errors`: a filter has one of an error throughout
    or never."""
    return np.flatnonzero(np.isfinite(np.diagonal(P[0]))) if len(P) else np.arange(0)


def estimation_metrics(estimate: dict, settle: float = 0.0) -> EstimationMetrics:
    """Score a flight's estimate against its truth from time ``settle`` (s) on.

    Raises
    ------
    ValueError
        If no sample lies at or after ``settle``.
    """
    keep = np.asarray(estimate["t"]) >= settle
    if not keep.any():
        raise ValueError(f"estimation_metrics: no estimate at or after t = {settle:g} s")
    error, P = navigation_errors(estimate)
    error, P = error[keep], P[keep]
    scored = scored_errors(P)
    if scored.size:
        score = nees(error[:, scored], P[:, scored[:, None], scored])
        band = chi_square_band(scored.size, 1)
        nees_mean = float(score.mean())
        inside = float(np.mean((score >= band[0]) & (score <= band[1])))
    else:
        band, nees_mean, inside = (np.nan, np.nan), np.nan, np.nan

    def rms(block: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(block * block, axis=1))))

    return EstimationMetrics(
        samples=int(keep.sum()),
        position_rms=rms(error[:, 0:3]),
        velocity_rms=rms(error[:, 3:6]),
        attitude_rms=rms(error[:, 6:9]),
        position_rms_axis=tuple(float(v) for v in np.sqrt(np.mean(error[:, 0:3] ** 2, axis=0))),
        nees_dimension=int(scored.size),
        nees_mean=nees_mean,
        nees_band=band,
        inside=inside,
    )
