"""Tracking controllers that follow a reference trajectory (position, velocity,
acceleration, yaw): cascaded position control and the geometric SE(3) controller.

Both read the reference row of the current sample (layout.REF_*) and the
measured state in Euler-angle form, and return U1 (N), U2..U4 (N m).
"""

from __future__ import annotations

import math

from numba import njit

from quadsim._jit import layout
from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm
from quadsim.control.config import CASCADE, GEOMETRIC
from quadsim.control.controllers import backward_difference
from quadsim.physics.dynamics import rotation_earth_to_body

#: Where the laws read their parameters in the controller array (their declarations' blocks).
_CAS = CASCADE.at(layout.CTRL_BLOCK)
_GEO = GEOMETRIC.at(layout.CTRL_BLOCK)


@njit(cache=True, inline="always")
def _clip(value, low, high):
    return min(max(value, low), high)


@compiled_once()
def cascade_control(state, previous, first, reference, memory, ctrl, par, h):
    """Cascaded position control: position -> velocity -> attitude and thrust -> attitude.

    1. Position loop (P): v_des = Kp (p_ref - p) + v_ref.
    2. Velocity loop (PI): a_des = Kv (v_des - v) + I + a_ref, the integral
       bounded by ``integral_limit`` (it holds position against steady wind).
    3. Thrust vector F = m (a_des + g e_z), its tilt from vertical limited to
       ``max_tilt_deg`` and its magnitude to [``thrust_min``, ``thrust_max``];
       roll and pitch setpoints from its direction at the reference yaw.
    4. Attitude loop: the seed's PD form, eqs. (26)-(29), with its own gains.

    Parameters
    ----------
    state, previous : tuple of float
        Measured state now and one control sample earlier.
    first : bool
        True on the first sample (derivatives are zero).
    reference : tuple of float
        Reference row (layout.REF_*): position, velocity, acceleration, yaw.
    memory : tuple of float
        Controller memory; entries 0-2 are the velocity-loop integrals.
    ctrl, par : tuple of float
        The controller array (the cascade's block from layout.CTRL_BLOCK) and the vehicle.
    h : float
        Control interval (s).

    Returns
    -------
    tuple
        (U1..U4, new memory).
    """
    inline_in_llvm()  # compiled once, on its own; LLVM inlines it into the dispatch
    kp = (ctrl[_CAS.kp_xy], ctrl[_CAS.kp_xy], ctrl[_CAS.kp_z])
    kv = (ctrl[_CAS.kv_xy], ctrl[_CAS.kv_xy], ctrl[_CAS.kv_z])
    ki = (ctrl[_CAS.ki_xy], ctrl[_CAS.ki_xy], ctrl[_CAS.ki_z])
    limit = ctrl[_CAS.integral_limit]
    mass, g = ctrl[layout.CTRL_MASS], par[layout.PAR_G]

    p = (state[layout.X], state[layout.Y], state[layout.Z])
    v = (state[layout.VX], state[layout.VY], state[layout.VZ])
    r = layout.REF_POSITION
    rv = layout.REF_VELOCITY
    ra = layout.REF_ACCELERATION
    ev = (
        kp[0] * (reference[r] - p[0]) + reference[rv] - v[0],
        kp[1] * (reference[r + 1] - p[1]) + reference[rv + 1] - v[1],
        kp[2] * (reference[r + 2] - p[2]) + reference[rv + 2] - v[2],
    )
    integral = (
        _clip(memory[0] + ki[0] * ev[0] * h, -limit, limit),
        _clip(memory[1] + ki[1] * ev[1] * h, -limit, limit),
        _clip(memory[2] + ki[2] * ev[2] * h, -limit, limit),
    )
    fx = mass * (kv[0] * ev[0] + integral[0] + reference[ra])
    fy = mass * (kv[1] * ev[1] + integral[1] + reference[ra + 1])
    fz = mass * (kv[2] * ev[2] + integral[2] + reference[ra + 2] + g)
    # Tilt limit: keep at least cos(max tilt) of the thrust vertical.
    fz = max(fz, 1e-6 * mass * g)
    horizontal = math.sqrt(fx * fx + fy * fy)
    max_horizontal = fz * math.tan(ctrl[_CAS.max_tilt_deg])
    if horizontal > max_horizontal:
        fx, fy = fx * max_horizontal / horizontal, fy * max_horizontal / horizontal
    thrust = math.sqrt(fx * fx + fy * fy + fz * fz)
    U1 = _clip(thrust, ctrl[_CAS.thrust_min], ctrl[_CAS.thrust_max])

    # Roll and pitch that point body z along F at the reference yaw (eq. (16) inverted).
    yaw = reference[layout.REF_YAW]
    forward = math.cos(yaw) * fx + math.sin(yaw) * fy
    lateral = -math.sin(yaw) * fx + math.cos(yaw) * fy
    theta_des = math.atan2(forward, fz)
    phi_des = math.asin(_clip(-lateral / thrust, -1.0, 1.0))

    kpa, kda = _CAS.kp_attitude, _CAS.kd_attitude
    desired = (phi_des, theta_des, yaw)
    angles = (layout.PHI, layout.THETA, layout.PSI)
    torques = (
        ctrl[kpa] * (desired[0] - state[angles[0]])
        - ctrl[kda] * backward_difference(state[angles[0]], previous[angles[0]], h, first),
        ctrl[kpa + 1] * (desired[1] - state[angles[1]])
        - ctrl[kda + 1] * backward_difference(state[angles[1]], previous[angles[1]], h, first),
        ctrl[kpa + 2] * (desired[2] - state[angles[2]])
        - ctrl[kda + 2] * backward_difference(state[angles[2]], previous[angles[2]], h, first),
    )
    new_memory = (integral[0], integral[1], integral[2], memory[3], memory[4], memory[5],
                  memory[6], memory[7])  # fmt: skip
    return (U1, torques[0], torques[1], torques[2]), new_memory


@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _unit(a):
    norm = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return a[0] / norm, a[1] / norm, a[2] / norm


@njit(cache=True, inline="always")
def _column_dot(A, B, i):
    """Row i of A^T B for 3x3 matrices given row by row."""
    return (
        A[0][i] * B[0][0] + A[1][i] * B[1][0] + A[2][i] * B[2][0],
        A[0][i] * B[0][1] + A[1][i] * B[1][1] + A[2][i] * B[2][1],
        A[0][i] * B[0][2] + A[1][i] * B[1][2] + A[2][i] * B[2][2],
    )


@njit(cache=True, inline="always")
def attitude_error(R, Rd):
    """Attitude error vector 2 sign(q_w) q_v of the error rotation E = Rd^T R.

    For small errors it equals Lee et al.'s e_R = vee(E - E^T) / 2 (both are
    the rotation vector to first order); unlike e_R, whose size is sin(angle),
    its size 2 sin(angle / 2) does not vanish at 180 degrees, so an upside-down
    vehicle is turned back rather than left at an unstable equilibrium. The
    quaternion is extracted by Shepperd's method, exact for any angle.
    """
    e = (_column_dot(Rd, R, 0), _column_dot(Rd, R, 1), _column_dot(Rd, R, 2))
    trace = e[0][0] + e[1][1] + e[2][2]
    if trace >= e[0][0] and trace >= e[1][1] and trace >= e[2][2]:
        w = 0.5 * math.sqrt(max(1.0 + trace, 0.0))
        x = (e[2][1] - e[1][2]) / (4.0 * w)
        y = (e[0][2] - e[2][0]) / (4.0 * w)
        z = (e[1][0] - e[0][1]) / (4.0 * w)
    elif e[0][0] >= e[1][1] and e[0][0] >= e[2][2]:
        x = 0.5 * math.sqrt(max(1.0 + e[0][0] - e[1][1] - e[2][2], 0.0))
        w = (e[2][1] - e[1][2]) / (4.0 * x)
        y = (e[0][1] + e[1][0]) / (4.0 * x)
        z = (e[0][2] + e[2][0]) / (4.0 * x)
    elif e[1][1] >= e[2][2]:
        y = 0.5 * math.sqrt(max(1.0 - e[0][0] + e[1][1] - e[2][2], 0.0))
        w = (e[0][2] - e[2][0]) / (4.0 * y)
        x = (e[0][1] + e[1][0]) / (4.0 * y)
        z = (e[1][2] + e[2][1]) / (4.0 * y)
    else:
        z = 0.5 * math.sqrt(max(1.0 - e[0][0] - e[1][1] + e[2][2], 0.0))
        w = (e[1][0] - e[0][1]) / (4.0 * z)
        x = (e[0][2] + e[2][0]) / (4.0 * z)
        y = (e[1][2] + e[2][1]) / (4.0 * z)
    sign = 1.0 if w >= 0.0 else -1.0
    return 2.0 * sign * x, 2.0 * sign * y, 2.0 * sign * z


@compiled_once()
def geometric_control(state, reference, ctrl, par):
    """The geometric tracking controller on SE(3) of Lee, Leok and McClamroch (2010).

    With the body-to-Earth rotation R, position and velocity errors e_x, e_v:

    * F = -k_x e_x - k_v e_v + m g e_3 + m a_ref (z up), thrust f = F . R e_3;
    * desired attitude R_d = [b1d, b2d, b3d] with b3d = F / |F| and b1d in the
      plane of b3d and the reference heading (cos psi, sin psi, 0);
    * moment M = -k_R e_R - k_W W + W x J W with the attitude error of
      :func:`attitude_error` and the desired angular velocity taken as zero
      (the reference carries no jerk), a simplification of the paper's law.

    Returns
    -------
    tuple of float
        U1 = f (>= 0: rotors only push) (N), U2..U4 = M (N m).
    """
    inline_in_llvm()  # compiled once, on its own; LLVM inlines it into the dispatch
    kx, kv = ctrl[_GEO.kx], ctrl[_GEO.kv]
    kr, kw = ctrl[_GEO.kr], ctrl[_GEO.kw]
    mass, g = ctrl[layout.CTRL_MASS], par[layout.PAR_G]
    to_body = rotation_earth_to_body(state[layout.PHI], state[layout.THETA], state[layout.PSI])
    R = (
        (to_body[0][0], to_body[1][0], to_body[2][0]),
        (to_body[0][1], to_body[1][1], to_body[2][1]),
        (to_body[0][2], to_body[1][2], to_body[2][2]),
    )
    rp, rv, ra = layout.REF_POSITION, layout.REF_VELOCITY, layout.REF_ACCELERATION
    F = (
        -kx * (state[layout.X] - reference[rp]) - kv * (state[layout.VX] - reference[rv])
        + mass * reference[ra],
        -kx * (state[layout.Y] - reference[rp + 1]) - kv * (state[layout.VY] - reference[rv + 1])
        + mass * reference[ra + 1],
        -kx * (state[layout.Z] - reference[rp + 2]) - kv * (state[layout.VZ] - reference[rv + 2])
        + mass * (reference[ra + 2] + g),
    )  # fmt: skip
    f = F[0] * R[0][2] + F[1] * R[1][2] + F[2] * R[2][2]
    f = _clip(f, 0.0, ctrl[_GEO.thrust_max])
    b3 = _unit(F)
    yaw = reference[layout.REF_YAW]
    b2 = _unit(_cross(b3, (math.cos(yaw), math.sin(yaw), 0.0)))
    b1 = _cross(b2, b3)
    Rd = ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))
    e_r = attitude_error(R, Rd)
    p, q, r = state[layout.P], state[layout.Q], state[layout.R]
    ix, iy, iz = par[layout.PAR_IX], par[layout.PAR_IY], par[layout.PAR_IZ]
    # W x J W with J = diag(Ix, Iy, Iz).
    gyro = (q * iz * r - r * iy * q, r * ix * p - p * iz * r, p * iy * q - q * ix * p)
    return (
        f,
        -kr * e_r[0] - kw * p + gyro[0],
        -kr * e_r[1] - kw * q + gyro[1],
        -kr * e_r[2] - kw * r + gyro[2],
    )
