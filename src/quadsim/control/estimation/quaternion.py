"""Small compiled quaternion helpers the estimators need beyond :mod:`quadsim.physics.dynamics`.

Conventions are those of the plant (:mod:`quadsim.physics.dynamics`): a quaternion is
(qw, qx, qy, qz), scalar first, Hamilton product, and rotates body-frame vectors into the
Earth frame (z up). The rotation matrix of a quaternion is
:func:`quadsim.physics.dynamics.quaternion_to_rotation`. Attitude errors are *local*
(right, body-frame) rotation vectors: q_true = q_est ⊗ Exp(δθ) (Solà 2017, §4.1 and §5,
his default).

Everything takes and returns floats or tuples of floats, so compiled callers keep them in
registers; nothing allocates.
"""

from __future__ import annotations

import math

from numba import njit

# The product and Exp are the plant's too (its sensors turn a quaternion by a small random
# rotation): one implementation each, in quadsim.physics.dynamics.
from quadsim.physics.dynamics import (  # noqa: F401  (part of this module's helpers)
    SMALL_ANGLE,
    quaternion_product,
    rotation_vector_quaternion,
)


@njit(cache=True, inline="always")
def quaternion_rotation_vector(qw, qx, qy, qz):
    """Log of a unit quaternion: its rotation vector (rad), the shorter way round.

    The inverse of :func:`rotation_vector_quaternion` (Solà 2017 §2.4); q and -q give
    the same rotation vector, of angle at most pi.
    """
    if qw < 0.0:
        qw, qx, qy, qz = -qw, -qx, -qy, -qz
    sin_half = math.sqrt(qx * qx + qy * qy + qz * qz)
    scale = 2.0 / qw if sin_half < 0.5 * SMALL_ANGLE else 2.0 * math.atan2(sin_half, qw) / sin_half
    return scale * qx, scale * qy, scale * qz


@njit(cache=True, inline="always")
def local_error(estimate, q):
    """The local attitude error of ``estimate`` against ``q`` (both scalar first): the
    rotation vector δθ = Log(q̂* ⊗ q) with q = q̂ ⊗ Exp(δθ) (rad, body axes)."""
    qw, qx, qy, qz = estimate[0], estimate[1], estimate[2], estimate[3]
    e = quaternion_product((qw, -qx, -qy, -qz), (q[0], q[1], q[2], q[3]))
    return quaternion_rotation_vector(e[0], e[1], e[2], e[3])


@njit(cache=True, inline="always")
def normalised(q):
    """The quaternion divided by its norm (integration drifts off the unit sphere)."""
    inverse = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q[0] * inverse, q[1] * inverse, q[2] * inverse, q[3] * inverse


@njit(cache=True, inline="always")
def skew(vx, vy, vz):
    """The cross-product matrix [v]×, with [v]× w = v × w (Solà 2017 §1.2), row by row."""
    return ((0.0, -vz, vy), (vz, 0.0, -vx), (-vy, vx, 0.0))


@njit(cache=True, inline="always")
def matrix_vector(m, x, y, z):
    """The product of a 3x3 matrix (tuple of rows) and the vector (x, y, z)."""
    return (
        m[0][0] * x + m[0][1] * y + m[0][2] * z,
        m[1][0] * x + m[1][1] * y + m[1][2] * z,
        m[2][0] * x + m[2][1] * y + m[2][2] * z,
    )


@njit(cache=True, inline="always")
def transposed_matrix_vector(m, x, y, z):
    """The product of the transpose of a 3x3 matrix (tuple of rows) and (x, y, z)."""
    return (
        m[0][0] * x + m[1][0] * y + m[2][0] * z,
        m[0][1] * x + m[1][1] * y + m[2][1] * z,
        m[0][2] * x + m[1][2] * y + m[2][2] * z,
    )
