"""Rigid-body equations of motion of the seed report, Euler-angle form.

Each equation is written once, as a small pure function of floats that numba
compiles; the time loops, the tests and any future batched kernel call these
functions rather than a copy. Matrices are returned as nested tuples so that
compiled callers keep them in registers instead of allocating arrays.

Frames: the Earth frame has z up (gravity is -g along z); the body frame is
reached by yaw psi about z, then pitch theta about the new y, then roll phi
about the new x (eq. (12)).
"""

from __future__ import annotations

import math

from numba import njit

from . import layout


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
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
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
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    return (
        (1.0, 0.0, -stheta),
        (0.0, cphi, sphi * ctheta),
        (0.0, -sphi, cphi * ctheta),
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
    ttheta = stheta / ctheta
    sec_theta = 1.0 / ctheta
    return (
        (1.0, sphi * ttheta, cphi * ttheta),
        (0.0, cphi, -sphi),
        (0.0, sphi * sec_theta, cphi * sec_theta),
    )


@njit(cache=True, inline="always")
def euler_angle_rates(sphi, cphi, stheta, ctheta, p, q, r):
    """Euler-angle rates (phi', theta', psi') from body rates, eq. (19) (rad/s)."""
    m = euler_rate_matrix(sphi, cphi, stheta, ctheta)
    return (
        m[0][0] * p + m[0][1] * q + m[0][2] * r,
        m[1][0] * p + m[1][1] * q + m[1][2] * r,
        m[2][0] * p + m[2][1] * q + m[2][2] * r,
    )


@njit(cache=True, inline="always")
def translational_acceleration(sphi, cphi, stheta, ctheta, spsi, cpsi, U1, mass, g):
    """Earth-frame acceleration (x'', y'', z'') under thrust and gravity, eq. (16) (m/s^2).

    Parameters
    ----------
    sphi, cphi, stheta, ctheta, spsi, cpsi : float
        Sines and cosines of roll, pitch and yaw.
    U1 : float
        Total thrust along the body z axis (N).
    mass : float
        Vehicle mass (kg).
    g : float
        Gravitational acceleration (m/s^2).
    """
    ex, ey, ez = body_z_in_earth(sphi, cphi, stheta, ctheta, spsi, cpsi)
    return ex * U1 / mass, ey * U1 / mass, ez * U1 / mass - g


@njit(cache=True, inline="always")
def body_angular_acceleration(p, q, r, U2, U3, U4, Ix, Iy, Iz):
    """Euler's rotation equations for a principal-axis body, eq. (24) (rad/s^2).

    Parameters
    ----------
    p, q, r : float
        Body angular rates (rad/s).
    U2, U3, U4 : float
        Body torques about x, y, z, eq. (21) (N m).
    Ix, Iy, Iz : float
        Principal moments of inertia (kg m^2).
    """
    return (
        U2 / Ix + q * r * (Iy - Iz) / Ix,
        U3 / Iy + r * p * (Iz - Ix) / Iy,
        U4 / Iz + p * q * (Ix - Iy) / Iz,
    )


@njit(cache=True, inline="always")
def euler_body_derivative(state, u, par):
    """Time derivative of the 12-element Euler-angle state (layout in :mod:`quadsim.layout`).

    Assembles eqs. (16), (19) and (24): positions advance with the velocity,
    velocities with eq. (16), angles with eq. (19), body rates with eq. (24).

    Parameters
    ----------
    state : tuple of float
        Current state, 12 entries.
    u : tuple of float
        Inputs U1 (N), U2, U3, U4 (N m).
    par : tuple of float
        Vehicle parameters in the kernel layout, 8 entries.

    Returns
    -------
    tuple of float
        The derivative, 12 entries in the state's layout.
    """
    phi, theta, psi = state[layout.PHI], state[layout.THETA], state[layout.PSI]
    p, q, r = state[layout.P], state[layout.Q], state[layout.R]
    sphi, cphi = math.sin(phi), math.cos(phi)
    stheta, ctheta = math.sin(theta), math.cos(theta)
    spsi, cpsi = math.sin(psi), math.cos(psi)
    ax, ay, az = translational_acceleration(
        sphi,
        cphi,
        stheta,
        ctheta,
        spsi,
        cpsi,
        u[layout.U1],
        par[layout.PAR_MASS],
        par[layout.PAR_G],
    )
    dphi, dtheta, dpsi = euler_angle_rates(sphi, cphi, stheta, ctheta, p, q, r)
    dp, dq, dr = body_angular_acceleration(
        p,
        q,
        r,
        u[layout.U2],
        u[layout.U3],
        u[layout.U4],
        par[layout.PAR_IX],
        par[layout.PAR_IY],
        par[layout.PAR_IZ],
    )
    # Order of layout.STATE_NAMES: x, y, z, vx, vy, vz, phi, theta, psi, p, q, r.
    return (
        state[layout.VX],
        state[layout.VY],
        state[layout.VZ],
        ax,
        ay,
        az,
        dphi,
        dtheta,
        dpsi,
        dp,
        dq,
        dr,
    )
