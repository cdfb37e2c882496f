"""The seed report's PD controllers for altitude, roll, pitch and yaw, eqs. (25)-(29), (31).

The derivative acts on the measurement, not on the error (eq. (29)), so a step
in the setpoint gives no derivative kick. The derivative is the backward
difference of eq. (31), zero on the first sample where no previous measurement
exists (as in the author's script).
"""

from __future__ import annotations

import math

from numba import njit

from . import layout


@njit(cache=True, inline="always")
def backward_difference(current, previous, h, first):
    """Backward-difference derivative of a measurement, eq. (31) (units of y per s).

    Parameters
    ----------
    current, previous : float
        The measurement now and one sample earlier.
    h : float
        Sampling interval (s).
    first : bool
        True on the first sample, where no previous value exists: returns 0.
    """
    if first:
        return 0.0
    return (current - previous) / h


@njit(cache=True, inline="always")
def seed_pd_control(state, previous, first, setpoint, gains, par, thrust_law, h):
    """The seed's PD control inputs U1..U4 for one sample.

    Parameters
    ----------
    state, previous : tuple of float
        Measured state now and one sample earlier, 12 entries each.
    first : bool
        True on the first sample (derivatives are zero).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired.
    gains : tuple of float
        PD gains in the kernel layout, 8 entries.
    par : tuple of float
        Vehicle parameters in the kernel layout, 8 entries.
    thrust_law : int
        ``layout.THRUST_LAW_FORCE`` (eq. (25)) or ``layout.THRUST_LAW_ACCELERATION``
        (the author's script).
    h : float
        Control sampling interval (s).

    Returns
    -------
    tuple of float
        U1 (N), U2, U3, U4 (N m).
    """
    z, phi, theta = state[layout.Z], state[layout.PHI], state[layout.THETA]
    psi = state[layout.PSI]
    dz = backward_difference(z, previous[layout.Z], h, first)
    dphi = backward_difference(phi, previous[layout.PHI], h, first)
    dtheta = backward_difference(theta, previous[layout.THETA], h, first)
    dpsi = backward_difference(psi, previous[layout.PSI], h, first)

    e_z = setpoint[layout.SP_Z] - z
    tilt = math.cos(phi) * math.cos(theta)
    mass, g = par[layout.PAR_MASS], par[layout.PAR_G]
    kp_z, kd_z = gains[layout.KP_Z], gains[layout.KD_Z]
    if thrust_law == layout.THRUST_LAW_ACCELERATION:
        # The author's script: the PD output is an acceleration, scaled by m.
        U1 = mass * (g + kp_z * e_z - kd_z * dz) / tilt
    else:
        # Eq. (25) as printed: the PD output is a force added to m g.
        U1 = (e_z * kp_z + mass * g - kd_z * dz) / tilt
    # Eqs. (26)-(28).
    e_phi = setpoint[layout.SP_PHI] - phi
    e_theta = setpoint[layout.SP_THETA] - theta
    e_psi = setpoint[layout.SP_PSI] - psi
    U2 = e_phi * gains[layout.KP_PHI] - gains[layout.KD_PHI] * dphi
    U3 = e_theta * gains[layout.KP_THETA] - gains[layout.KD_THETA] * dtheta
    U4 = e_psi * gains[layout.KP_PSI] - gains[layout.KD_PSI] * dpsi
    return U1, U2, U3, U4
