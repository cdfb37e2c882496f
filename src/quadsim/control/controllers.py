"""The seed report's PD controllers for altitude, roll, pitch and yaw, eqs. (25)-(29), (31).

The derivative acts on the measurement, not on the error (eq. (29)), so a step
in the setpoint gives no derivative kick. The derivative is the backward
difference of eq. (31), zero on the first sample where no previous measurement
exists (as in the author's script).
"""

from __future__ import annotations

from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim._jit.precision import real
from quadsim._jit.trig import cos
from quadsim.control.config import PID, PID_CHANNEL

#: Where the PID law reads its parameters: each channel's block in the controller array,
#: and the offsets within a channel's block (their declarations, quadsim.control.config).
_PID = PID.at(layout.CTRL_BLOCK)
_CH = PID_CHANNEL.at(0)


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
        return real(0.0, current)
    # Times the reciprocal, which compilers hoist out of the loop (a division is slow).
    return (current - previous) * (real(1.0, h) / h)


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
        Vehicle parameters in the kernel layout, the first 8 (layout.PARAM_FIELDS).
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
    tilt = cos(phi) * cos(theta)
    mass, g = par[layout.PAR_MASS], par[layout.PAR_G]
    kp_z, kd_z = gains[layout.KP_Z], gains[layout.KD_Z]
    if thrust_law == layout.THRUST_LAW_ACCELERATION:
        # The author's script: the PD output is an acceleration, scaled by m.
        U1 = mass * (g + kp_z * e_z - kd_z * dz) / tilt
    else:
        # Eq. (25) as printed: the PD output is a force added to m g.
        U1 = (e_z * kp_z + mass * g - kd_z * dz) / tilt
    U2, U3, U4 = _attitude_pd(
        (phi, theta, psi), (dphi, dtheta, dpsi),
        (setpoint[layout.SP_PHI], setpoint[layout.SP_THETA], setpoint[layout.SP_PSI]), gains,
    )  # fmt: skip
    return U1, U2, U3, U4


@njit(cache=True, inline="always")
def _attitude_pd(angles, rates, desired, gains):
    """Eqs. (26)-(28): U2..U4 (N m) from the angles, their rates and the desired angles."""
    U2 = (desired[0] - angles[0]) * gains[layout.KP_PHI] - gains[layout.KD_PHI] * rates[0]
    U3 = (desired[1] - angles[1]) * gains[layout.KP_THETA] - gains[layout.KD_THETA] * rates[1]
    U4 = (desired[2] - angles[2]) * gains[layout.KP_PSI] - gains[layout.KD_PSI] * rates[2]
    return U2, U3, U4


@njit(cache=True, inline="always")
def attitude_thrust_control(state, previous, first, command, gains, h):
    """U1..U4 for a commanded thrust and attitude: the seed's attitude PD, eqs. (26)-(28).

    Parameters
    ----------
    state, previous : tuple of float
        Measured state now and one control sample earlier, 12 entries each.
    first : bool
        True on the first sample (derivatives are zero).
    command : tuple of float
        U1 (N), then phi, theta, psi desired (rad).
    gains : tuple of float
        PD gains in the kernel layout (the attitude ones are used).
    h : float
        Control interval (s).
    """
    phi, theta, psi = state[layout.PHI], state[layout.THETA], state[layout.PSI]
    rates = (
        backward_difference(phi, previous[layout.PHI], h, first),
        backward_difference(theta, previous[layout.THETA], h, first),
        backward_difference(psi, previous[layout.PSI], h, first),
    )
    torques = _attitude_pd((phi, theta, psi), rates, (command[1], command[2], command[3]), gains)
    return command[0], torques[0], torques[1], torques[2]


@njit(cache=True, inline="always")
def thrust_rates_control(state, command, gains):
    """U1..U4 for a commanded thrust and body rates: a proportional rate loop.

    U2..U4 = K_D (omega_d - omega) with the seed's derivative gains
    (N m s/rad), which is the damping part of eqs. (26)-(28) acting on the
    body rates p, q, r instead of the angles' backward differences. Without
    coupling (the other two rates zero) each rate then follows
    I_i d(omega_i)/dt = K_D,i (omega_d,i - omega_i): a first-order lag of time
    constant I_i / K_D,i.

    Parameters
    ----------
    state : tuple of float
        Measured state, 12 entries (rates p, q, r at layout.P, Q, R).
    command : tuple of float
        U1 (N), then p, q, r desired (rad/s).
    gains : tuple of float
        PD gains in the kernel layout (the attitude derivative gains are used).
    """
    return (
        command[0],
        gains[layout.KD_PHI] * (command[1] - state[layout.P]),
        gains[layout.KD_THETA] * (command[2] - state[layout.Q]),
        gains[layout.KD_PSI] * (command[3] - state[layout.R]),
    )


# --- PID with anti-windup --------------------------------------------------------------


@njit(cache=True, inline="always")
def pid_channel(error, rate, integral, filtered_rate, ctrl, block, h):
    """One PID channel: derivative on the measurement, optional filter, limits, anti-windup.

    u = Kp e + I - Kd y'_f, clipped to [min, max]. The derivative acts on the
    measurement's rate (eq. (29): no kick on setpoint steps), through a
    first-order filter y'_f += h / (T_f + h) (y' - y'_f) when T_f > 0. The
    integral I (in output units) then advances for the next sample:

    * no anti-windup: I += Ki e h;
    * clamping: the same, except while the output is clipped and the error
      would drive it further out (conditional integration);
    * back-calculation: I += h (Ki e + (u_clipped - u) / T_t).

    Parameters
    ----------
    error, rate : float
        Setpoint minus measurement, and the measurement's backward difference.
    integral, filtered_rate : float
        The channel's memory from the previous sample.
    ctrl : tuple of float
        The controller array (its block from layout.CTRL_BLOCK).
    block : int
        Start of this channel's block in ``ctrl`` (:data:`quadsim.control.config.PID`).
    h : float
        Control interval (s).

    Returns
    -------
    tuple of float
        (u, new integral, new filtered rate).
    """
    kp, ki, kd = (
        ctrl[block + _CH.kp],
        ctrl[block + _CH.ki],
        ctrl[block + _CH.kd],
    )
    time_constant = ctrl[block + _CH.derivative_filter]
    low, high = ctrl[block + _CH.output_min], ctrl[block + _CH.output_max]
    mode = ctrl[block + _CH.anti_windup]
    if time_constant > 0.0:
        filtered_rate = filtered_rate + h / (time_constant + h) * (rate - filtered_rate)
    else:
        filtered_rate = rate
    unclipped = kp * error + integral - kd * filtered_rate
    u = min(max(unclipped, low), high)
    if mode == layout.ANTI_WINDUP_BACK_CALCULATION:
        integral += h * (ki * error + (u - unclipped) / ctrl[block + _CH.tracking_time])
    elif mode == layout.ANTI_WINDUP_CLAMPING:
        pushing_out = (unclipped > high and error > 0.0) or (unclipped < low and error < 0.0)
        if not pushing_out:
            integral += ki * error * h
    else:
        integral += ki * error * h
    return u, integral, filtered_rate


@compiled_once()
def pid_control(state, previous, first, setpoint, memory, ctrl, h):
    """PID loops for altitude, roll, pitch and yaw; the altitude integral replaces m g.

    The altitude channel's output is the vertical force, divided by
    cos(phi) cos(theta) into the thrust as in eq. (25); its integral starts at
    the weight the controller assumes (its block's ``integral0``), so the flight
    starts in hover and any mass error is integrated away.

    Parameters
    ----------
    state, previous : tuple of float
        Measured state now and one control sample earlier.
    first : bool
        True on the first sample (derivatives are zero).
    setpoint : tuple of float
        z (m), phi, theta, psi (rad) desired.
    memory : tuple of float
        8 entries: the four integrals, then the four filtered rates.
    ctrl : tuple of float
        The controller array (its block from layout.CTRL_BLOCK).
    h : float
        Control interval (s).

    Returns
    -------
    tuple
        (U1..U4, new memory).
    """
    inline_in_llvm()  # compiled once, on its own; LLVM inlines it into the dispatch
    z, phi, theta, psi = layout.Z, layout.PHI, layout.THETA, layout.PSI
    u_z, i_z, r_z = pid_channel(
        setpoint[0] - state[z], backward_difference(state[z], previous[z], h, first),
        memory[0], memory[4], ctrl, _PID.altitude, h,
    )  # fmt: skip
    u_phi, i_phi, r_phi = pid_channel(
        setpoint[1] - state[phi], backward_difference(state[phi], previous[phi], h, first),
        memory[1], memory[5], ctrl, _PID.roll, h,
    )  # fmt: skip
    u_theta, i_theta, r_theta = pid_channel(
        setpoint[2] - state[theta], backward_difference(state[theta], previous[theta], h, first),
        memory[2], memory[6], ctrl, _PID.pitch, h,
    )  # fmt: skip
    u_psi, i_psi, r_psi = pid_channel(
        setpoint[3] - state[psi], backward_difference(state[psi], previous[psi], h, first),
        memory[3], memory[7], ctrl, _PID.yaw, h,
    )  # fmt: skip
    tilt = cos(state[phi]) * cos(state[theta])
    u = (u_z / tilt, u_phi, u_theta, u_psi)
    new_memory = (i_z, i_phi, i_theta, i_psi, r_z, r_phi, r_theta, r_psi)
    return u, new_memory
