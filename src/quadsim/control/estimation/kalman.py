"""The Kalman correction shared by the MEKF and the ESKF, in place and without allocating.

Both filters observe measurements whose Jacobian H (m x n, m <= 3) is zero but in one
block of three columns starting at ``col``: the position, the velocity, the attitude error.
The correction therefore takes that block, ``H_block`` (m rows of 3 floats), and works in
O(n² m) on the caller's arrays:

- K = P Hᵀ (H P Hᵀ + R)⁻¹, with R = σ² I, by a Cholesky solve of the m x m innovation
  covariance (Solà 2017 §6.1);
- δx = K y for the innovation y;
- the covariance in the Joseph form, P ← (I - K H) P (I - K H)ᵀ + K R Kᵀ (Bucy and Joseph
  1968; Solà 2017 §6.1), which keeps P symmetric and positive definite for any gain, not
  only the optimal one, and under round-off.

The work array has n + :data:`WORK_EXTRA` rows of n floats (:func:`workspace`):

========================  ===============================================================
rows 0 .. n-1             the n x n product (I - K H) P (and the predictions' F P)
row n + ``GAIN`` + k      column k of the gain K (n floats)
row n + ``SIDE`` + k      column k of P Hᵀ, then of (I - K H) P Hᵀ
row n + ``INNOVATION``    the first m columns: the m x m Cholesky factor of H P Hᵀ + R
row n + ``CORRECTION``    the correction δx (n floats)
========================  ===============================================================
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Row offsets (after the first n rows) of the work array's parts, and how many rows they take.
GAIN = 0
SIDE = 3
INNOVATION = 6
CORRECTION = 9
WORK_EXTRA = 10


def workspace(n: int) -> np.ndarray:
    """A zeroed work array for a filter of ``n`` error states, shape (n + WORK_EXTRA, n)."""
    return np.zeros((n + WORK_EXTRA, n))


def filter_arrays(state_size: int, error_size: int, quaternion_at: int, state0=None, P0=None):
    """Fresh (state, P, work) arrays of one vehicle's filter: the state ``state0`` (default
    zeros with the unit quaternion at ``quaternion_at``: at rest, level, no biases), the
    covariance ``P0`` (default zeros) and its :func:`workspace`."""
    state = np.zeros(state_size)
    state[quaternion_at] = 1.0
    if state0 is not None:
        state[:] = state0
    P = np.zeros((error_size, error_size))
    if P0 is not None:
        P[:] = P0
    return state, P, workspace(error_size)


@njit(cache=True)
def kalman_correct(P, work, col, H_block, innovation, variance):
    """Gain, correction and Joseph-form covariance of one measurement, in place.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        The error-state covariance; overwritten by the posterior.
    work : ndarray, shape (n + WORK_EXTRA, n)
        Scratch (module docstring); on return, row n + CORRECTION holds δx = K y and rows
        n + GAIN + k the gain's columns.
    col : int
        First column of the block of three error states the measurement depends on.
    H_block : tuple of tuple of float
        The m rows (m <= 3) of H restricted to columns col .. col + 2.
    innovation : tuple of float
        y = z - h(x̂), m entries, in the measurement's unit.
    variance : float
        σ², the variance of each measurement component (unit squared); R = σ² I.
    """
    n = P.shape[0]
    m = len(H_block)
    side = n + SIDE
    chol = n + INNOVATION
    gain = n + GAIN
    # P Hᵀ, column k in row side + k.
    for k in range(m):
        for i in range(n):
            work[side + k, i] = (
                P[i, col] * H_block[k][0]
                + P[i, col + 1] * H_block[k][1]
                + P[i, col + 2] * H_block[k][2]
            )
    # S = H P Hᵀ + R (lower triangle), then its Cholesky factor L in place.
    for k in range(m):
        for j in range(k + 1):
            s = (
                H_block[k][0] * work[side + j, col]
                + H_block[k][1] * work[side + j, col + 1]
                + H_block[k][2] * work[side + j, col + 2]
            )
            work[chol + k, j] = s + variance if j == k else s
    for k in range(m):
        for j in range(k + 1):
            s = work[chol + k, j]
            for i in range(j):
                s -= work[chol + k, i] * work[chol + j, i]
            work[chol + k, j] = math.sqrt(s) if j == k else s / work[chol + j, j]
    # K = P Hᵀ S⁻¹: each row of K solves S kᵢ = (P Hᵀ)ᵢ by forward and back substitution.
    for i in range(n):
        for k in range(m):
            s = work[side + k, i]
            for j in range(k):
                s -= work[chol + k, j] * work[gain + j, i]
            work[gain + k, i] = s / work[chol + k, k]
        for k in range(m - 1, -1, -1):
            s = work[gain + k, i]
            for j in range(k + 1, m):
                s -= work[chol + j, k] * work[gain + j, i]
            work[gain + k, i] = s / work[chol + k, k]
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += work[gain + k, i] * innovation[k]
        work[n + CORRECTION, i] = s
    joseph_update(P, work, col, H_block, variance)


@njit(cache=True)
def joseph_update(P, work, col, H_block, variance):
    """P ← (I - K H) P (I - K H)ᵀ + K R Kᵀ for the gain in ``work``, in place.

    Valid for any gain K (the optimal one of :func:`kalman_correct` or not), which is why it
    is written this way: with the optimal gain it equals (I - K H) P, but only that form
    stays symmetric and positive definite under round-off and for a suboptimal gain.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        Symmetric covariance; overwritten.
    work : ndarray, shape (n + WORK_EXTRA, n)
        Rows n + GAIN + k hold column k of K; rows 0 .. n-1 and n + SIDE + k are scratch.
    col, H_block, variance
        As for :func:`kalman_correct`.
    """
    n = P.shape[0]
    m = len(H_block)
    side = n + SIDE
    gain = n + GAIN
    # H P (row k of it in row side + k), then T = (I - K H) P in rows 0 .. n-1.
    for k in range(m):
        for j in range(n):
            work[side + k, j] = (
                H_block[k][0] * P[col, j]
                + H_block[k][1] * P[col + 1, j]
                + H_block[k][2] * P[col + 2, j]
            )
    for i in range(n):
        for j in range(n):
            s = P[i, j]
            for k in range(m):
                s -= work[gain + k, i] * work[side + k, j]
            work[i, j] = s
    # W = T Hᵀ (column k in row side + k); then P = T - W Kᵀ + σ² K Kᵀ, upper triangle
    # computed and mirrored so that P stays exactly symmetric.
    for k in range(m):
        for i in range(n):
            work[side + k, i] = (
                work[i, col] * H_block[k][0]
                + work[i, col + 1] * H_block[k][1]
                + work[i, col + 2] * H_block[k][2]
            )
    for i in range(n):
        for j in range(i, n):
            s = work[i, j]
            for k in range(m):
                s += (variance * work[gain + k, i] - work[side + k, i]) * work[gain + k, j]
            P[i, j] = s
            P[j, i] = s


@njit(cache=True)
def reset_attitude(P, col, dtheta):
    """The error reset's covariance P ← G P Gᵀ after injecting an attitude error δθ.

    G is the identity but for its attitude block I - [δθ/2]× (Solà 2017 §6.3, local error):
    the new error is measured from the corrected nominal attitude. In place.

    Parameters
    ----------
    P : ndarray, shape (n, n)
        The covariance after the correction; overwritten.
    col : int
        First column of the attitude error block.
    dtheta : tuple of float
        The injected attitude error δθ (rad).
    """
    n = P.shape[0]
    hx, hy, hz = 0.5 * dtheta[0], 0.5 * dtheta[1], 0.5 * dtheta[2]
    # (I - [h]×) x = x - h × x, applied to the columns of the attitude rows, then the rows
    # of the attitude columns.
    for j in range(n):
        x, y, z = P[col, j], P[col + 1, j], P[col + 2, j]
        P[col, j] = x - (hy * z - hz * y)
        P[col + 1, j] = y - (hz * x - hx * z)
        P[col + 2, j] = z - (hx * y - hy * x)
    for i in range(n):
        x, y, z = P[i, col], P[i, col + 1], P[i, col + 2]
        P[i, col] = x - (hy * z - hz * y)
        P[i, col + 1] = y - (hz * x - hx * z)
        P[i, col + 2] = z - (hx * y - hy * x)
