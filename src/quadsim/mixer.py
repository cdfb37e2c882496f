"""Control allocation of the "+" quadcopter: eq. (7) and its inverse.

Rotors M1 and M3 sit on one arm pair and spin clockwise, M2 and M4 on the other
and spin counter-clockwise (the seed's Figure 1). The report defines the four
inputs by the rotor pairs they differentiate:

* U1 = b (w1^2 + w2^2 + w3^2 + w4^2)            eq. (3)
* U2 = l b (w4^2 - w2^2)                         eq. (4), roll
* U3 = l b (w1^2 - w3^2)                         eq. (5), pitch
* U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)            eq. (6), yaw

The report's eq. (8), which claims to be the inverse of (7), has sign errors in
its rows 1 and 3; the inverse used here is computed from (7), never typed in.
"""

from __future__ import annotations

import numpy as np


def plus_mixer(thrust_factor: float, torque_factor: float, arm_length: float) -> np.ndarray:
    """Return the allocation matrix of eq. (7): ``U = M @ w_squared``.

    Parameters
    ----------
    thrust_factor : float
        b (N s^2).
    torque_factor : float
        d (N m s^2).
    arm_length : float
        l (m).

    Returns
    -------
    numpy.ndarray
        4x4 matrix mapping squared rotor speeds (rad^2/s^2) to
        (U1 [N], U2 [N m], U3 [N m], U4 [N m]).
    """
    b, d, lb = thrust_factor, torque_factor, arm_length * thrust_factor
    return np.array(
        [
            [b, b, b, b],  # eq. (3)
            [0.0, -lb, 0.0, lb],  # eq. (4)
            [lb, 0.0, -lb, 0.0],  # eq. (5)
            [-d, d, -d, d],  # eq. (6)
        ]
    )


def mixer_inverse(mixer: np.ndarray) -> np.ndarray:
    """Return the inverse of an allocation matrix, ``w_squared = inv @ U``.

    Raises
    ------
    ValueError
        If the matrix is not square or is singular (the geometry cannot
        produce independent thrust and torques).
    """
    matrix = np.asarray(mixer, dtype=float)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1]:
        raise ValueError(f"mixer must be a square matrix, got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)) or np.linalg.cond(matrix) > 1.0 / np.finfo(float).eps:
        raise ValueError("mixer is singular: thrust and torques are not independently allocable")
    return np.linalg.inv(matrix)
