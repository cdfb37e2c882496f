"""PX4's frames to quadsim's, derived once.

PX4 writes the Earth frame north-east-down (NED) and the body frame forward-right-down (FRD);
quadsim's Earth frame is north-west-up and its body frame forward-left-up (docs/model.md: z
up, and with x taken north, y points west). Both changes are the same reflection
T = diag(1, -1, -1), a rotation by π about x (det T = 1):

- an Earth vector (position, velocity): v_quadsim = T v_NED;
- a body vector (specific force, body rates, the magnetometer's field): w_quadsim = T w_FRD;
- the attitude: the rotation body to Earth R_quadsim = T R_PX4 Tᵀ (a body vector w goes to
  T R w_FRD = (T R Tᵀ)(T w_FRD)). T is the rotation by π about x, whose quaternion is
  (0, 1, 0, 0); conjugating by it keeps w and x and negates y and z:
  q_quadsim = (qw, qx, -qy, -qz) for PX4's q = (qw, qx, qy, qz) (Hamilton, body to Earth,
  scalar first, as PX4 writes ``vehicle_attitude.q``).

The Euler angles follow from the quaternion by quadsim's own convention
(:func:`quadsim.physics.dynamics.euler_from_quaternion`): roll keeps its sign, pitch and yaw
change theirs (PX4's yaw is clockwise from north seen from above, quadsim's anticlockwise).
"""

from __future__ import annotations

import numpy as np

from quadsim.physics.dynamics import euler_from_quaternion, quaternion_from_euler

#: The reflection T = diag(1, -1, -1) as the factors of each axis.
FLIP = np.array([1.0, -1.0, -1.0])
#: What it does to a quaternion (qw, qx, qy, qz).
QUATERNION_FLIP = np.array([1.0, 1.0, -1.0, -1.0])


def earth_vectors(values: np.ndarray) -> np.ndarray:
    """NED vectors (n, 3) in quadsim's Earth frame (north, west, up)."""
    return np.asarray(values, dtype=float) * FLIP


def body_vectors(values: np.ndarray) -> np.ndarray:
    """FRD body vectors (n, 3) in quadsim's body frame (forward, left, up)."""
    return np.asarray(values, dtype=float) * FLIP


def attitudes(quaternions: np.ndarray) -> np.ndarray:
    """PX4's attitude quaternions (n, 4), FRD body to NED, as quadsim's, body to Earth."""
    return np.asarray(quaternions, dtype=float) * QUATERNION_FLIP


def euler_angles(qw, qx, qy, qz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch and yaw (rad) of quadsim's quaternions, given as arrays of their
    components: the flight's own function element by element (NaN rows stay NaN)."""
    with np.errstate(invalid="ignore"):  # the NaN rows (before a first sample, in a gap)
        return np.vectorize(euler_from_quaternion, otypes=[float] * 3)(qw, qx, qy, qz)


def quaternions(euler: np.ndarray) -> np.ndarray:
    """Quadsim's quaternions (n, 4) of its Euler angles (n, 3): the flight's own function, row
    by row."""
    return np.array([quaternion_from_euler(*row) for row in np.asarray(euler, dtype=float)])


def rotation_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """The angle (deg) of the rotation between unit quaternions (n, 4), row by row."""
    dot = np.abs(np.sum(q1 * q2, axis=1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))
