"""Consistency of an estimator: the NEES and its chi-square band (Bar-Shalom et al. 2001, §5.4).

The normalised estimation error squared of an n-dimensional error e with covariance P is
ε = eᵀ P⁻¹ e. For a consistent filter it is chi-square with n degrees of freedom; the
average over M independent runs, ε̄ = Σ ε / M, is chi-square with n M degrees of freedom
over M, so a two-sided interval of probability 1 - α is
[χ²_{nM}(α/2) / M, χ²_{nM}(1 - α/2) / M] (Bar-Shalom, Li and Kirubarajan, "Estimation with
Applications to Tracking and Navigation", 2001, §5.4.2).
"""

from __future__ import annotations

import numpy as np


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
