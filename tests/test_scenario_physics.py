"""Scenario keys that had no test of their effect, each against a hand derivation.

Every flight here is loaded from a file (so the key's path through the loader is
what is tested), is at most 2 s long, and uses a compiled variant the examples
use already (body, integrator, controller, plain or general physics), so this
file adds no compile of its own to a warm run.

Row k of a flight's log holds the state at t_k and the inputs computed from it,
so the inputs of sample 0 are the control law evaluated at the initial state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.io.scenario_file import load_scenario

# The script preset (Table 1, the script's Iz).
M, G, B, D = 0.65, 9.81, 3.13e-5, 7.5e-7
IX, IY, IZ = 7.5e-3, 7.5e-3, 1.3e-2
H = 0.001  # the default plant and control step (s)


def fly(tmp_path, text: str, name: str = "flight"):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    spec = load_scenario(path)
    return spec, spec.simulate()


# --- [controller.cascade] ---------------------------------------------------------
CASCADE = """
[controller]
type = "cascade"
[controller.cascade]
kp_xy = 1.3
kp_z = 1.7
kv_xy = 2.2
kv_z = 3.1
ki_xy = 0.7
ki_z = 0.9
kp_attitude = [1.1, 1.2, 0.35]
kd_attitude = [0.16, 0.17, 0.21]
{extra}
[trajectory]
type = "hover"
position = [0.0, 0.0, 1.0]
yaw = 0.3
[initial]
position = [0.2, -0.1, 0.8]
velocity = [0.1, 0.05, -0.2]
[simulation]
duration = 0.01
"""
CASCADE_GAINS = {
    "kp": np.array([1.3, 1.3, 1.7]), "kv": np.array([2.2, 2.2, 3.1]),
    "ki": np.array([0.7, 0.7, 0.9]), "kpa": np.array([1.1, 1.2, 0.35]),
    "kda": np.array([0.16, 0.17, 0.21]),
}  # fmt: skip


def cascade_law(x, x_prev, integral, gains, *, limit=3.0, tmin=0.0, tmax=math.inf, yaw=0.3):
    """docs/control.md's cascade, written out: returns (U1..U4, new integral)."""
    ev = gains["kp"] * (np.array([0.0, 0.0, 1.0]) - x[0:3]) - x[3:6]
    integral = np.clip(integral + gains["ki"] * ev * H, -limit, limit)
    F = M * (gains["kv"] * ev + integral + np.array([0.0, 0.0, G]))
    # (the 30 degree tilt limit does not act in these flights: checked below)
    assert math.hypot(F[0], F[1]) < F[2] * math.tan(math.radians(30.0))
    thrust = float(np.linalg.norm(F))
    forward = math.cos(yaw) * F[0] + math.sin(yaw) * F[1]
    lateral = -math.sin(yaw) * F[0] + math.cos(yaw) * F[1]
    desired = np.array([math.asin(-lateral / thrust), math.atan2(forward, F[2]), yaw])
    angles = x[6:9]
    rates = np.zeros(3) if x_prev is None else (angles - x_prev[6:9]) / H
    torques = gains["kpa"] * (desired - angles) - gains["kda"] * rates
    return np.array([min(max(thrust, tmin), tmax), *torques]), integral


@pytest.mark.parametrize(
    ("extra", "limits"),
    [
        ("", {}),
        ("thrust_max = 6.0", {"tmax": 6.0}),  # the law asks for about 7.48 N
        ("thrust_min = 8.0", {"tmin": 8.0}),
        ("integral_limit = 1e-5", {"limit": 1e-5}),  # ki ev h is about 1e-4
    ],
    ids=["gains", "thrust_max", "thrust_min", "integral_limit"],
)
def test_cascade_keys_set_the_commands_of_the_first_samples(tmp_path, extra, limits):
    _, result = fly(tmp_path, CASCADE.format(extra=extra))
    states, inputs = result.states, result.inputs
    integral = np.zeros(3)
    for k in range(3):
        expected, integral = cascade_law(
            states[k], states[k - 1] if k else None, integral, CASCADE_GAINS, **limits
        )
        np.testing.assert_allclose(inputs[k], expected, rtol=1e-12, atol=1e-15, err_msg=str(k))
    if "tmax" in limits or "tmin" in limits:
        assert inputs[0, 0] == limits.get("tmax", limits.get("tmin"))
    # trajectory.yaw: U4 at the start is kp_attitude[2] times the heading error 0.3 rad.
    assert inputs[0, 3] == pytest.approx(0.35 * 0.3, rel=1e-15)


def test_the_integral_limit_binds(tmp_path):
    # Without the limit the first integral is ki ev h, about 2e-4 m/s^2 in z; with it, 1e-5.
    _, free = fly(tmp_path, CASCADE.format(extra=""), "free")
    _, bound = fly(tmp_path, CASCADE.format(extra="integral_limit = 1e-5"), "bound")
    assert not np.array_equal(free.inputs[:3], bound.inputs[:3])


# --- [controller.geometric] --------------------------------------------------------
GEOMETRIC = """
[controller]
type = "geometric"
[controller.geometric]
kx = 4.0
kv = 2.5
kr = 0.9
kw = 0.12
{extra}
[trajectory]
type = "hover"
position = [0.0, 0.0, 1.0]
yaw = 0.4
[initial]
position = [0.3, -0.2, 0.7]
velocity = [0.1, 0.2, -0.1]
body_rates = [0.3, -0.2, 0.5]
[simulation]
duration = 0.01
attitude = "quaternion"
integrator = "rk4"
"""


def geometric_first_sample(kx, kv, kr, kw, thrust_max=math.inf, yaw=0.4):
    """Lee, Leok and McClamroch's law at the initial state (R = I), docs/control.md's form."""
    ex = np.array([0.3, -0.2, 0.7 - 1.0])
    ev = np.array([0.1, 0.2, -0.1])
    W = np.array([0.3, -0.2, 0.5])
    F = -kx * ex - kv * ev + np.array([0.0, 0.0, M * G])
    f = min(max(F[2], 0.0), thrust_max)  # F . R e3 with R = I
    b3 = F / np.linalg.norm(F)
    b2 = np.cross(b3, [math.cos(yaw), math.sin(yaw), 0.0])
    b2 /= np.linalg.norm(b2)
    Rd = np.column_stack([np.cross(b2, b3), b2, b3])
    x, y, z, w = Rotation.from_matrix(Rd.T).as_quat()  # E = Rd^T R, scalar last
    e_r = 2.0 * math.copysign(1.0, w) * np.array([x, y, z])
    J = np.diag([IX, IY, IZ])
    return np.array([f, *(-kr * e_r - kw * W + np.cross(W, J @ W))])


@pytest.mark.parametrize("thrust_max", [None, 5.0])
def test_geometric_keys_set_the_first_commands(tmp_path, thrust_max):
    extra = "" if thrust_max is None else f"thrust_max = {thrust_max}"
    _, result = fly(tmp_path, GEOMETRIC.format(extra=extra))
    expected = geometric_first_sample(4.0, 2.5, 0.9, 0.12, thrust_max or math.inf)
    np.testing.assert_allclose(result.inputs[0], expected, rtol=1e-12, atol=1e-15)
    if thrust_max is not None:
        assert result.inputs[0, 0] == 5.0  # the law asks for 0.65 g + 4 (0.3) + 2.5 (0.1) = 7.83
    else:
        assert result.inputs[0, 0] == pytest.approx(M * G + 4.0 * 0.3 + 2.5 * 0.1, rel=1e-15)


# --- PID from a file: derivative filter, back-calculation, tracking time ---------------
PID = """
[controller]
type = "pid"
[controller.pid.roll]
kp = 0.4
ki = 0.6
kd = 0.2
derivative_filter = 0.05
output_min = -0.02
output_max = 0.02
anti_windup = "{anti_windup}"
tracking_time = 0.2
[setpoints]
step_time = 0.0
phi = 0.5
[simulation]
duration = 1.0
"""


def pid_roll(phi, anti_windup: str):
    """docs/scenarios.md's PID on the logged roll angles: u = kp e + I - kd y'_f, clipped."""
    kp, ki, kd, tf, low, high, tt = 0.4, 0.6, 0.2, 0.05, -0.02, 0.02, 0.2
    integral = filtered = 0.0
    out = np.empty(phi.size)
    for k in range(phi.size):
        rate = 0.0 if k == 0 else (phi[k] - phi[k - 1]) * (1.0 / H)
        filtered += H / (tf + H) * (rate - filtered)
        error = 0.5 - phi[k]
        unclipped = kp * error + integral - kd * filtered
        out[k] = min(max(unclipped, low), high)
        if anti_windup == "back-calculation":
            integral += H * (ki * error + (out[k] - unclipped) / tt)
        elif not ((unclipped > high and error > 0) or (unclipped < low and error < 0)):
            integral += ki * error * H  # clamping: hold while pushing further out
    return out


@pytest.mark.parametrize("anti_windup", ["back-calculation", "clamping"])
def test_pid_filter_and_anti_windup_from_a_file(tmp_path, anti_windup):
    _, result = fly(tmp_path, PID.format(anti_windup=anti_windup))
    u2 = result.inputs[:, 1]
    np.testing.assert_allclose(u2, pid_roll(result["phi"], anti_windup), rtol=1e-10, atol=1e-15)
    # The limits act: the 0.5 rad step asks for 0.2 N m at first.
    assert u2[0] == 0.02 and u2.max() == 0.02
    # Back-calculation unwinds the integral while clipped; clamping holds it: they differ.
    other = "clamping" if anti_windup == "back-calculation" else "back-calculation"
    assert np.max(np.abs(pid_roll(result["phi"], other) - u2)) > 1e-3


# --- trajectory.yaw --------------------------------------------------------------------
def test_the_tracking_controllers_turn_to_trajectory_yaw(tmp_path):
    """The cascade's yaw loop is the seed's PD (kp 0.35, kd 0.21) on Iz psi'' = U4: for a
    step of 0.3 rad from rest the error is 0.3 (s2 e^(s1 t) - s1 e^(s2 t)) / (s2 - s1), with
    s1, s2 the roots of Iz s^2 + kd s + kp (-1.89 and -14.3 1/s: no overshoot)."""
    text = CASCADE.format(extra="").replace("duration = 0.01", "duration = 2.0")
    _, result = fly(tmp_path, text)
    assert result.success
    s1, s2 = sorted(np.roots([IZ, 0.21, 0.35]).real, reverse=True)
    t = result.t
    error = 0.3 * (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)
    psi = result["psi"]
    # Within the Euler method's O(h) and the backward-difference derivative's delay.
    np.testing.assert_allclose(0.3 - psi, error, atol=2e-3)
    assert 0.0 < psi[-1] < 0.3


# --- aerodynamics.rotational_damping ---------------------------------------------------
DAMPED = """
[controller.gains]
kp_phi = 0.0
kd_phi = 0.0
kp_theta = 0.0
kd_theta = 0.0
kp_psi = 0.0
kd_psi = 0.0
[setpoints]
z = 0.0
[aerodynamics]
rotational_damping = {damping}
[initial]
body_rates = {rates}
[simulation]
duration = 1.0
"""


@pytest.mark.parametrize(
    ("axis", "inertia", "c"), [(0, IX, 0.01), (1, IY, 0.02), (2, IZ, 0.015)], ids=["p", "q", "r"]
)
def test_rotational_damping_decays_the_body_rate(tmp_path, axis, inertia, c):
    """No control torque, one rate: I w' = -c w, so w = w0 exp(-c t / I) and, by explicit
    Euler, w_k = w0 (1 - c h / I)^k. The other rates stay 0, so Euler's coupling terms
    (I_j - I_k) w_j w_k vanish."""
    damping, rates = [0.0] * 3, [0.0] * 3
    damping[axis], rates[axis] = c, 2.0
    _, result = fly(tmp_path, DAMPED.format(damping=damping, rates=rates))
    w = result.states[:, 9 + axis]
    k = np.arange(w.size)
    np.testing.assert_allclose(w, 2.0 * (1.0 - c * H / inertia) ** k, rtol=1e-12)
    # The continuous solution, to the Euler method's O(h): ln(1 - a) = -a - a^2/2 - ... with
    # a = c h / I, so the relative error after k steps is about k a^2 / 2 = t c^2 h / (2 I^2).
    bound = 1.0 * c**2 * H / inertia**2  # twice that at t = 1 s
    np.testing.assert_allclose(w, 2.0 * np.exp(-c * result.t / inertia), rtol=bound)
    others = [i for i in range(3) if i != axis]
    assert np.all(result.states[:, [9 + i for i in others]] == 0.0)


# --- simulation.gimbal_limit_deg -------------------------------------------------------
TUMBLE = """
[controller]
type = "none"
[open_loop]
kind = "inputs"
values = [0.0, 0.0, 0.0, 0.0]
[initial]
body_rates = [0.0, 1.0, 0.0]
[simulation]
duration = 2.0
{limit}
"""


@pytest.mark.parametrize("limit_deg", [30.0, None])
def test_the_euler_body_stops_at_the_gimbal_limit(tmp_path, limit_deg):
    """No torque: q stays 1 rad/s and theta' = q cos(phi) - r sin(phi) = 1, so by Euler
    theta_k = k h. The flight stops at the first sample with |theta| >= the limit."""
    limit = "" if limit_deg is None else f"gimbal_limit_deg = {limit_deg}"
    _, result = fly(tmp_path, TUMBLE.format(limit=limit))
    assert result.status == "gimbal_lock"
    limit_rad = math.radians(89.0 if limit_deg is None else limit_deg)
    first_over = math.ceil(limit_rad / H)  # 524 for 30 deg, 1554 for 89 deg
    theta = result["theta"]
    np.testing.assert_allclose(theta, np.arange(theta.size) * H, rtol=1e-12, atol=1e-15)
    assert theta.size in (first_over, first_over + 1)
    assert theta[:first_over].max() < limit_rad


# --- actuator.rotor_inertia ------------------------------------------------------------
GYRO = """
[controller.gains]
kp_phi = 0.0
kd_phi = 0.0
kp_theta = 0.0
kd_theta = 0.0
kp_psi = 0.3
kd_psi = 0.2
[setpoints]
step_time = 0.0
z = 0.0
[actuator]
gyroscopic = true
rotor_inertia = {inertia}
[initial]
euler = [0.0, 0.0, 0.5]
body_rates = [0.4, -0.3, 0.0]
[simulation]
duration = 0.01
"""


@pytest.mark.parametrize("inertia", [6.5e-5, 2e-4])
def test_the_gyroscopic_torque_is_the_rotor_momentum_formula(tmp_path, inertia):
    """At sample 0: U1 = m g, U2 = U3 = 0, U4 = -0.3 (0.5) = -0.15 N m. The + frame's
    mixer inverse gives w_i^2 = U1/(4b) + s_i U4/(4d) with s = (-1, 1, -1, 1) (eq. (6)), the
    rotors' momentum along body z is h = -J_R sum s_i w_i (docs/model.md), and the torque
    -w x h e_z = (-q h, p h, 0). With r = 0 and no control torque about x and y, Euler's
    equations give p' = -q h / Ix and q' = p h / Iy."""
    _, result = fly(tmp_path, GYRO.format(inertia=inertia))
    signs = np.array([-1.0, 1.0, -1.0, 1.0])
    w = np.sqrt(M * G / (4 * B) + signs * -0.15 / (4 * D))
    np.testing.assert_allclose(result.motor_speeds[0], w, rtol=1e-12)
    h_rotors = -inertia * np.sum(signs * w)  # about 5.7e2 J_R kg m^2/s
    p0, q0 = 0.4, -0.3
    s0, s1 = result.states[0], result.states[1]
    torque_x = (s1[9] - s0[9]) / H * IX
    torque_y = (s1[10] - s0[10]) / H * IY
    assert torque_x == pytest.approx(-q0 * h_rotors, rel=1e-9)
    assert torque_y == pytest.approx(p0 * h_rotors, rel=1e-9)
