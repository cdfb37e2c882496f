"""Control allocation: the mixer of eq. (7), its inverse, and other frames.

The seed report defines the four inputs by the rotor pairs they differentiate:

* U1 = b (w1^2 + w2^2 + w3^2 + w4^2)            eq. (3)
* U2 = l b (w4^2 - w2^2)                         eq. (4), roll
* U3 = l b (w1^2 - w3^2)                         eq. (5), pitch
* U4 = d (-w1^2 + w2^2 - w3^2 + w4^2)            eq. (6), yaw

With the body z axis up (eq. (16)), a rotor at body position (x_i, y_i) that
lifts F_i gives the torque (y_i F_i, -x_i F_i) about x and y; eq. (7) is then
the geometry M1 at (-l, 0), M2 at (0, -l), M3 at (l, 0), M4 at (0, l), with
yaw-torque signs (-1, +1, -1, +1). :func:`mixer_from_geometry` builds the
matrix of any such frame; the "+" frame gives eq. (7) and the "x" frame is the
"+" frame turned by 45 degrees about z.

The report's eq. (8), which claims to be the inverse of (7), has sign errors in
its rows 1 and 3; the inverse used here is computed, never typed in.
"""

from __future__ import annotations

import math

import numpy as np

#: Frames :func:`frame_mixer` knows.
FRAMES = ("+", "x")
#: How :func:`mixer_inverse`'s refusal of a singular matrix starts (the scenario loader
#: recognises it and names the vehicle keys the matrix is built from).
SINGULAR = "mixer is singular"
#: Sign of each rotor's reaction (yaw) torque per unit d w^2, eq. (6).
YAW_SIGNS = (-1.0, 1.0, -1.0, 1.0)


def rotor_positions(frame: str, arm_length: float) -> np.ndarray:
    """Body-frame (x, y) positions of rotors M1..M4 (m), shape (4, 2).

    Parameters
    ----------
    frame : {"+", "x"}
        "+" places the rotors on the body axes as eq. (7) implies; "x" turns
        them by +45 degrees about z, so M1 is at (-l, -l)/sqrt(2).
    arm_length : float
        Distance from the centre of gravity to each rotor axis (m).
    """
    if frame not in FRAMES:
        raise ValueError(f"frame must be one of {', '.join(FRAMES)}; got {frame!r}")
    plus = arm_length * np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
    if frame == "+":
        return plus
    c = s = math.sqrt(0.5)
    return plus @ np.array([[c, s], [-s, c]])


def mixer_from_geometry(
    positions: np.ndarray, yaw_signs, thrust_factor: float, torque_factor: float
) -> np.ndarray:
    """Allocation matrix ``U = M @ w_squared`` of rotors at ``positions``.

    Parameters
    ----------
    positions : numpy.ndarray
        Rotor (x, y) positions in the body frame (m), shape (n_rotors, 2).
    yaw_signs : sequence of float
        +1 or -1 per rotor: the sign of its reaction torque about body z.
    thrust_factor, torque_factor : float
        b (N s^2) and d (N m s^2) of eqs. (1) and (2).

    Returns
    -------
    numpy.ndarray
        Shape (4, n_rotors): rows U1 (N), U2, U3, U4 (N m) per unit w_i^2.
    """
    xy = np.asarray(positions, dtype=float)
    b = thrust_factor
    return np.array(
        [
            [b for _ in xy],  # eq. (3): every rotor lifts
            [y * b for _, y in xy],  # eq. (4): torque about x is y F
            [-x * b for x, _ in xy],  # eq. (5): torque about y is -x F
            [sign * torque_factor for sign in yaw_signs],  # eq. (6)
        ]
    )


def frame_mixer(frame: str, thrust_factor: float, torque_factor: float, arm_length: float):
    """The allocation matrix of a named frame ("+" is eq. (7))."""
    return mixer_from_geometry(
        rotor_positions(frame, arm_length), YAW_SIGNS, thrust_factor, torque_factor
    )


def plus_mixer(thrust_factor: float, torque_factor: float, arm_length: float) -> np.ndarray:
    """The allocation matrix of eq. (7): ``U = M @ w_squared``.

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
    return frame_mixer("+", thrust_factor, torque_factor, arm_length)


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
        raise ValueError(f"{SINGULAR}: thrust and torques are not independently allocable")
    return np.linalg.inv(matrix)
