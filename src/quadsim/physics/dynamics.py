"""Rigid-body equations of motion: the seed's Euler-angle form and a quaternion form.

Each equation is written once, as a small pure function of floats that numba
compiles; the time loops, the tests and any future batched kernel call these
functions rather than a copy. Matrices are returned as nested tuples so that
compiled callers keep them in registers instead of allocating arrays.

Frames: the Earth frame has z up (gravity is -g along z); the body frame is
reached by yaw psi about z, then pitch theta about the new y, then roll phi
about the new x (eq. (12)). The quaternion (qw, qx, qy, qz), scalar first,
rotates body-frame vectors into the Earth frame; it describes the same
rotation as R_e^b transposed.

Each body's derivative takes the thrust U1 along body z, the total body torque
and any further Earth-frame acceleration (drag); :mod:`quadsim.engine.plant` adds
the loads beyond the seed's and the rotor states.
"""

from __future__ import annotations

import math

from numba import njit

from quadsim._jit import layout
from quadsim._jit.precision import real
from quadsim._jit.trig import asin, atan2, sin_cos


@njit(cache=True, inline="always")
def body_z_in_earth(sphi, cphi, stheta, ctheta, spsi, cpsi):
    """Earth-frame components of the body z axis: the third row of eq. (13).

    The thrust U1 acts along the body z axis, so m a = -m g e_z + U1 times this
    vector. (Eq. (15) writes R_e^b where its transpose, body to Earth, is
    meant; the third column of the transpose is this third row of R_e^b, and
    eq. (16) is right.)

    Parameters
    ----------
    sphi, cphi, stheta, ctheta, spsi, cpsi : float
        Sines and cosines of roll, pitch and yaw.

    Returns
    -------
    tuple of float
        (e_x, e_y, e_z), a unit vector.
    """
    return (
        stheta * cphi * cpsi + spsi * sphi,
        spsi * stheta * cphi - cpsi * sphi,
        cphi * ctheta,
    )


@njit(cache=True, inline="always")
def angle_trig(phi, theta, psi):
    """Sines and cosines (sphi, cphi, stheta, ctheta, spsi, cpsi) of the Euler angles.

    :mod:`quadsim._jit.trig` rather than the C library, so that loops over many
    vehicles vectorise.
    """
    sphi, cphi = sin_cos(phi)
    stheta, ctheta = sin_cos(theta)
    spsi, cpsi = sin_cos(psi)
    return sphi, cphi, stheta, ctheta, spsi, cpsi


@njit(cache=True, inline="always")
def rotation_earth_to_body(phi, theta, psi):
    """Rotation matrix R_e^b of eqs. (12)-(13): Earth-frame vectors to body frame.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw (rad).

    Returns
    -------
    tuple of tuple of float
        The 3x3 matrix, row by row.
    """
    sphi, cphi, stheta, ctheta, spsi, cpsi = angle_trig(phi, theta, psi)
    return rotation_earth_to_body_trig(sphi, cphi, stheta, ctheta, spsi, cpsi)


@njit(cache=True, inline="always")
def rotation_earth_to_body_trig(sphi, cphi, stheta, ctheta, spsi, cpsi):
    """R_e^b of eq. (13) from the sines and cosines of the Euler angles."""
    return (
        (ctheta * cpsi, ctheta * spsi, -stheta),
        (stheta * sphi * cpsi - spsi * cphi, spsi * stheta * sphi + cpsi * cphi, sphi * ctheta),
        body_z_in_earth(sphi, cphi, stheta, ctheta, spsi, cpsi),
    )


@njit(cache=True, inline="always")
def body_rate_matrix(phi, theta):
    """Matrix of eq. (18): body rates (p, q, r) from Euler-angle rates.

    Eq. (17) writes R_e^{e1}(phi) for the middle term where the roll rotation
    R_{e2}^b(phi) is meant; this is the expansion with the correct matrix,
    which eq. (18) prints.

    Parameters
    ----------
    phi, theta : float
        Roll and pitch (rad).

    Returns
    -------
    tuple of tuple of float
        The 3x3 matrix, row by row.
    """
    sphi, cphi = sin_cos(phi)
    stheta, ctheta = sin_cos(theta)
    one, zero = real(1.0, phi), real(0.0, phi)
    return (
        (one, zero, -stheta),
        (zero, cphi, sphi * ctheta),
        (zero, -sphi, cphi * ctheta),
    )


@njit(cache=True, inline="always")
def euler_rate_matrix(sphi, cphi, stheta, ctheta):
    """Matrix of eq. (19): Euler-angle rates from body rates (p, q, r).

    The inverse of eq. (18); singular at cos(theta) = 0 (gimbal lock).

    Parameters
    ----------
    sphi, cphi, stheta, ctheta : float
        Sines and cosines of roll and pitch.

    Returns
    -------
    tuple of tuple of float
        The 3x3 matrix, row by row.
    """
    # One division: divisions are the slowest arithmetic in the loops.
    one, zero = real(1.0, ctheta), real(0.0, ctheta)
    sec_theta = one / ctheta
    ttheta = stheta * sec_theta
    return (
        (one, sphi * ttheta, cphi * ttheta),
        (zero, cphi, -sphi),
        (zero, sphi * sec_theta, cphi * sec_theta),
    )


@njit(cache=True, inline="always")
def euler_angle_rates(sphi, cphi, stheta, ctheta, p, q, r):
    """Euler-angle rates (phi', theta', psi') from body rates, eq. (19) (rad/s)."""
    m = euler_rate_matrix(sphi, cphi, stheta, ctheta)
    # The first column (1, 0, 0) written out: LLVM may not drop 0 * p (NaN for an
    # infinite p) or 0 + y (+0 for y = -0), and for finite values the result is the same.
    return (
        p + m[0][1] * q + m[0][2] * r,
        m[1][1] * q + m[1][2] * r,
        m[2][1] * q + m[2][2] * r,
    )


@njit(cache=True, inline="always")
def thrust_acceleration(body_z, U1, inverse_mass, g):
    """Earth-frame acceleration under thrust along ``body_z`` and gravity, eq. (16) (m/s^2).

    Parameters
    ----------
    body_z : tuple of float
        The body z axis in Earth coordinates (unit vector).
    U1 : float
        Total thrust (N).
    inverse_mass : float
        1 / m, the reciprocal of the vehicle mass (1/kg).
    g : float
        Gravitational acceleration (m/s^2).
    """
    specific_thrust = U1 * inverse_mass
    return body_z[0] * specific_thrust, body_z[1] * specific_thrust, body_z[2] * specific_thrust - g


@njit(cache=True, inline="always")
def translational_acceleration(sphi, cphi, stheta, ctheta, spsi, cpsi, U1, inverse_mass, g):
    """Earth-frame acceleration (x'', y'', z'') under thrust and gravity, eq. (16) (m/s^2).

    Parameters
    ----------
    sphi, cphi, stheta, ctheta, spsi, cpsi : float
        Sines and cosines of roll, pitch and yaw.
    U1 : float
        Total thrust along the body z axis (N).
    inverse_mass : float
        1 / m (1/kg).
    g : float
        Gravitational acceleration (m/s^2).
    """
    body_z = body_z_in_earth(sphi, cphi, stheta, ctheta, spsi, cpsi)
    return thrust_acceleration(body_z, U1, inverse_mass, g)


@njit(cache=True, inline="always")
def body_angular_acceleration(p, q, r, U2, U3, U4, inertia, inverse_inertia):
    """Euler's rotation equations for a principal-axis body, eq. (24) (rad/s^2).

    Parameters
    ----------
    p, q, r : float
        Body angular rates (rad/s).
    U2, U3, U4 : float
        Body torques about x, y, z, eq. (21) (N m).
    inertia : tuple of float
        Principal moments of inertia Ix, Iy, Iz (kg m^2).
    inverse_inertia : tuple of float
        Their reciprocals 1/Ix, 1/Iy, 1/Iz (1/(kg m^2)), computed once per flight.
    """
    Ix, Iy, Iz = inertia
    return (
        (U2 + q * r * (Iy - Iz)) * inverse_inertia[0],
        (U3 + r * p * (Iz - Ix)) * inverse_inertia[1],
        (U4 + p * q * (Ix - Iy)) * inverse_inertia[2],
    )


@njit(cache=True, inline="always")
def rates_derivative(p, q, r, torque, par):
    """Eq. (24) for a torque 3-tuple, inertias from the parameter tuple (rad/s^2)."""
    return body_angular_acceleration(
        p, q, r, torque[0], torque[1], torque[2],
        (par[layout.PAR_IX], par[layout.PAR_IY], par[layout.PAR_IZ]),
        (par[layout.PAR_INV_IX], par[layout.PAR_INV_IY], par[layout.PAR_INV_IZ]),
    )  # fmt: skip


@njit(cache=True, inline="always")
def euler_body_derivative_loads(state, trig, U1, torque, acceleration, par):
    """Derivative of the 12-element Euler-angle state under given loads.

    Assembles eqs. (16), (19) and (24): positions advance with the velocity,
    velocities with eq. (16) plus ``acceleration``, angles with eq. (19),
    body rates with eq. (24) under ``torque``.

    Parameters
    ----------
    state : tuple of float
        The state (at least its first 12 entries, layout of :mod:`quadsim._jit.layout`).
    trig : tuple of float
        :func:`angle_trig` of the state's angles.
    U1 : float
        Thrust along body z (N).
    torque : tuple of float
        Total body torque about x, y, z (N m); the seed's is (U2, U3, U4).
    acceleration : tuple of float
        Further Earth-frame acceleration (m/s^2), e.g. drag over mass; zeros
        leave eq. (16) exactly as printed.
    par : tuple of float
        Vehicle parameters in the kernel layout.

    Returns
    -------
    tuple of float
        The 12 derivatives in the state's layout.
    """
    sphi, cphi, stheta, ctheta, spsi, cpsi = trig
    p, q, r = state[layout.P], state[layout.Q], state[layout.R]
    ax, ay, az = translational_acceleration(
        sphi, cphi, stheta, ctheta, spsi, cpsi, U1, par[layout.PAR_INV_MASS], par[layout.PAR_G]
    )
    dphi, dtheta, dpsi = euler_angle_rates(sphi, cphi, stheta, ctheta, p, q, r)
    dp, dq, dr = rates_derivative(p, q, r, torque, par)
    # Order of layout.STATE_NAMES: x, y, z, vx, vy, vz, phi, theta, psi, p, q, r.
    return (
        state[layout.VX], state[layout.VY], state[layout.VZ],
        ax + acceleration[0], ay + acceleration[1], az + acceleration[2],
        dphi, dtheta, dpsi,
        dp, dq, dr,
    )  # fmt: skip


@njit(cache=True, inline="always")
def euler_body_derivative(state, u, par):
    """Derivative of the seed's 12-element Euler-angle state, eqs. (16), (19), (24).

    Parameters
    ----------
    state : tuple of float
        Current state, 12 entries (layout of :mod:`quadsim._jit.layout`).
    u : tuple of float
        Inputs U1 (N), U2, U3, U4 (N m).
    par : tuple of float
        Vehicle parameters in the kernel layout (layout.PAR_*).

    Returns
    -------
    tuple of float
        The derivative, 12 entries in the state's layout.
    """
    trig = angle_trig(state[layout.PHI], state[layout.THETA], state[layout.PSI])
    zero = real(0.0, state[0])
    return euler_body_derivative_loads(
        state, trig, u[layout.U1], (u[layout.U2], u[layout.U3], u[layout.U4]), (zero, zero, zero),
        par,
    )  # fmt: skip


# --- Quaternion body -------------------------------------------------------------


@njit(cache=True, inline="always")
def quaternion_to_rotation(qw, qx, qy, qz):
    """Body-to-Earth rotation matrix of a unit quaternion (scalar first), row by row.

    Its transpose is R_e^b of eq. (13) for the same attitude.
    """
    one, two = real(1.0, qw), real(2.0, qw)
    return (
        (one - two * (qy * qy + qz * qz), two * (qx * qy - qw * qz), two * (qx * qz + qw * qy)),
        (two * (qx * qy + qw * qz), one - two * (qx * qx + qz * qz), two * (qy * qz - qw * qx)),
        (two * (qx * qz - qw * qy), two * (qy * qz + qw * qx), one - two * (qx * qx + qy * qy)),
    )


@njit(cache=True, inline="always")
def quaternion_rate(qw, qx, qy, qz, p, q, r):
    """Quaternion kinematics q' = q (x) (0, p, q, r) / 2 for body rates p, q, r (1/s)."""
    half = real(0.5, qw)
    return (
        half * (-qx * p - qy * q - qz * r),
        half * (qw * p + qy * r - qz * q),
        half * (qw * q + qz * p - qx * r),
        half * (qw * r + qx * q - qy * p),
    )


@njit(cache=True, inline="always")
def quaternion_from_euler(phi, theta, psi):
    """Unit quaternion (qw, qx, qy, qz) of yaw psi, then pitch theta, then roll phi (rad)."""
    sr, cr = sin_cos(0.5 * phi)
    sp, cp = sin_cos(0.5 * theta)
    sy, cy = sin_cos(0.5 * psi)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@njit(cache=True, inline="always")
def euler_from_quaternion(qw, qx, qy, qz):
    """Roll, pitch, yaw (rad) of a unit quaternion; roll and yaw in (-pi, pi]."""
    one, two = real(1.0, qw), real(2.0, qw)
    phi = atan2(two * (qw * qx + qy * qz), one - two * (qx * qx + qy * qy))
    sin_theta = two * (qw * qy - qz * qx)
    # Clipped by selects: numba's min() and max() stop a loop around them from vectorising.
    sin_theta = one if sin_theta > one else (-one if sin_theta < -one else sin_theta)
    psi = atan2(two * (qw * qz + qx * qy), one - two * (qy * qy + qz * qz))
    return phi, asin(sin_theta), psi


@njit(cache=True, inline="always")
def quaternion_body_derivative_loads(state, rotation, U1, torque, acceleration, par):
    """Derivative of the 13-element quaternion state under given loads.

    The same physics as :func:`euler_body_derivative_loads`: eq. (16) with the
    body z axis taken from the quaternion's rotation, eq. (24) for the rates,
    and quaternion kinematics in place of eq. (19), which has no singularity.

    Parameters
    ----------
    state : tuple of float
        The state (at least its first 13 entries: layout.QP_* indices).
    rotation : tuple of tuple of float
        :func:`quaternion_to_rotation` of the state's quaternion.
    U1, torque, acceleration, par
        As for :func:`euler_body_derivative_loads`.
    """
    qw, qx, qy, qz = (
        state[layout.QP_QW], state[layout.QP_QX], state[layout.QP_QY], state[layout.QP_QZ]
    )  # fmt: skip
    p, q, r = state[layout.QP_P], state[layout.QP_Q], state[layout.QP_R]
    body_z = (rotation[0][2], rotation[1][2], rotation[2][2])
    ax, ay, az = thrust_acceleration(body_z, U1, par[layout.PAR_INV_MASS], par[layout.PAR_G])
    dqw, dqx, dqy, dqz = quaternion_rate(qw, qx, qy, qz, p, q, r)
    dp, dq, dr = rates_derivative(p, q, r, torque, par)
    return (
        state[layout.VX], state[layout.VY], state[layout.VZ],
        ax + acceleration[0], ay + acceleration[1], az + acceleration[2],
        dqw, dqx, dqy, dqz,
        dp, dq, dr,
    )  # fmt: skip


#: Below this angle (rad) Exp and Log use their Taylor series: sin(x)/x and its inverse
#: lose digits near zero; at 1e-4 rad the dropped terms are below 1e-17 relative.
SMALL_ANGLE = 1.0e-4


@njit(cache=True, inline="always")
def quaternion_product(a, b):
    """Hamilton product a ⊗ b of two quaternions (scalar first), Solà 2017 §1.2."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@njit(cache=True, inline="always")
def rotation_vector_quaternion(vx, vy, vz):
    """Exp of a rotation vector (rad): the unit quaternion of angle |v| about v/|v|.

    q = (cos(|v|/2), sin(|v|/2) v/|v|), Solà 2017 §2.4; below :data:`SMALL_ANGLE` its
    Taylor series to the fourth order.
    """
    angle2 = vx * vx + vy * vy + vz * vz
    if angle2 < SMALL_ANGLE * SMALL_ANGLE:
        scale = 0.5 - angle2 / 48.0
        return 1.0 - angle2 / 8.0, scale * vx, scale * vy, scale * vz
    angle = math.sqrt(angle2)
    scale = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), scale * vx, scale * vy, scale * vz
