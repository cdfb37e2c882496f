"""Linearisation and closed-loop channels against derivations done here, by hand.

The references are worked out in this file from the printed equations, not taken from quadsim:
the hover Jacobians from eq. (16), (19) and (24), a few non-hover entries likewise, plain
central differences written here, characteristic polynomials of the PD loops from the gains,
and python-control's step_info on the continuous loops.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import quadsim
from cli_helpers import run_cli, stderr_lines
from quadsim._jit import layout
from quadsim.analysis.linearisation import channel_loops, linearize, seed_pd_feedback
from quadsim.physics.dynamics import euler_body_derivative
from quadsim.physics.params import preset

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
S = {name: i for i, name in enumerate(layout.STATE_NAMES)}
U = {name: i for i, name in enumerate(layout.INPUT_NAMES)}
# Operating points away from hover: tilted, moving and rotating, thrust above and below m g.
NON_HOVER = (
    (
        (0.3, -0.2, 1.0, 0.5, -0.4, 0.2, 0.3, -0.4, 0.8, 0.7, -0.5, 1.2),
        (7.0, 0.01, -0.02, 0.005),
    ),
    (
        (5.0, 2.0, -1.0, -3.0, 1.0, 0.5, -1.1, 0.9, -2.5, -2.0, 3.0, -0.4),
        (4.0, -0.1, 0.05, 0.2),
    ),
    ((0.0,) * 6 + (0.0, 1.3, 0.0) + (0.0, 0.0, 5.0), (6.3765, 0.0, 0.0, 0.0)),
)


def central_jacobian(config: str, state, inputs, h: float = 1e-6) -> np.ndarray:
    """Plain central differences of the compiled eq. (16)/(19)/(24), 12 x 16."""
    par = tuple(float(v) for v in preset(config).vehicle.to_array())
    point = np.array((*state, *inputs), dtype=float)
    columns = []
    for j in range(16):
        step = h * max(1.0, abs(point[j]))
        up, down = point.copy(), point.copy()
        up[j] += step
        down[j] -= step
        f_up = np.array(euler_body_derivative(tuple(up[:12]), tuple(up[12:]), par))
        f_down = np.array(euler_body_derivative(tuple(down[:12]), tuple(down[12:]), par))
        columns.append((f_up - f_down) / (up[j] - down[j]))
    return np.column_stack(columns)


# --- linearize -----------------------------------------------------------------------
@pytest.mark.parametrize("config", ["script", "report"])
def test_hover_jacobians_equal_the_hand_derivation(config):
    vehicle = preset(config).vehicle
    m, g = vehicle.mass, vehicle.g
    # Eq. (16): x'' = (cφ sθ cψ + sφ sψ) U1/m, y'' = (cφ sθ sψ - sφ cψ) U1/m,
    # z'' = cφ cθ U1/m - g. At hover (angles 0, U1 = m g): d x''/dθ = cφ cθ cψ U1/m = g,
    # d y''/dφ = (-sφ sθ sψ - cφ cψ) U1/m = -g, d z''/dU1 = 1/m; every other partial of
    # eq. (16) holds a sine of a zero angle. Eq. (19) is the identity at φ = θ = 0, and its
    # angle partials multiply rates that are 0. Eq. (24): p' = U2/Ix + (Iy - Iz) q r / Ix,
    # so dp'/dU2 = 1/Ix, and dp'/dq = (Iy - Iz) r / Ix = 0 at r = 0; likewise q', r'.
    A = np.zeros((12, 12))
    for position, velocity in (("x", "vx"), ("y", "vy"), ("z", "vz")):
        A[S[position], S[velocity]] = 1.0
    for angle, rate in (("phi", "p"), ("theta", "q"), ("psi", "r")):
        A[S[angle], S[rate]] = 1.0
    A[S["vx"], S["theta"]] = g
    A[S["vy"], S["phi"]] = -g
    B = np.zeros((12, 4))
    B[S["vz"], U["U1"]] = 1.0 / m
    B[S["p"], U["U2"]] = 1.0 / vehicle.Ix
    B[S["q"], U["U3"]] = 1.0 / vehicle.Iy
    B[S["r"], U["U4"]] = 1.0 / vehicle.Iz

    lin = linearize(config)
    np.testing.assert_allclose(lin.A, A, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lin.B, B, rtol=1e-12, atol=1e-10)
    # The default operating point is hover, an equilibrium.
    assert np.all(lin.state == 0.0)
    assert lin.inputs.tolist() == [m * g, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(lin.derivative, 0.0, atol=1e-15)
    assert lin.state_names == tuple(
        ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
    )
    assert lin.input_names == ("U1", "U2", "U3", "U4")
    assert np.allclose(lin.eigenvalues(), 0.0)


@pytest.mark.parametrize("config", ["script", "report"])
@pytest.mark.parametrize("point", [((0.0,) * 12, None), *NON_HOVER])
def test_richardson_agrees_with_central_differences(config, point):
    state, inputs = point
    lin = linearize(config, state, inputs)
    inputs = lin.inputs if inputs is None else inputs
    reference = central_jacobian(config, state, inputs)
    np.testing.assert_allclose(lin.A, reference[:, :12], rtol=0, atol=1e-6)
    np.testing.assert_allclose(lin.B, reference[:, 12:], rtol=0, atol=1e-6)
    # The Richardson estimate of its own error is far below the central differences'.
    assert np.max(lin.A_error) < 1e-9 and np.max(lin.B_error) < 1e-9
    par = tuple(float(v) for v in preset(config).vehicle.to_array())
    drift = euler_body_derivative(tuple(state), tuple(float(v) for v in inputs), par)
    np.testing.assert_array_equal(lin.derivative, drift)


def test_non_hover_entries_equal_the_hand_derivation():
    state, inputs = NON_HOVER[0]
    vehicle = preset("script").vehicle
    Ix, Iy, Iz, m = vehicle.Ix, vehicle.Iy, vehicle.Iz, vehicle.mass
    phi, theta, psi = state[6:9]
    p, q, r = state[9:12]
    U1 = inputs[0]
    lin = linearize("script", state, inputs)
    # Eq. (16): x'' = (cφ sθ cψ + sφ sψ) U1/m.
    assert lin.B[S["vx"], U["U1"]] == pytest.approx(
        (math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)) / m,
        abs=1e-12,
    )
    assert lin.A[S["vx"], S["psi"]] == pytest.approx(
        (-math.cos(phi) * math.sin(theta) * math.sin(psi) + math.sin(phi) * math.cos(psi)) * U1 / m,
        abs=1e-10,
    )
    # z'' = cφ cθ U1/m - g: d/dθ = -cφ sθ U1/m.
    assert lin.A[S["vz"], S["theta"]] == pytest.approx(
        -math.cos(phi) * math.sin(theta) * U1 / m, abs=1e-10
    )
    # Eq. (24): p' = U2/Ix + (Iy - Iz) q r/Ix; q' = U3/Iy + (Iz - Ix) r p/Iy;
    # r' = U4/Iz + (Ix - Iy) p q/Iz.
    assert lin.A[S["p"], S["q"]] == pytest.approx((Iy - Iz) * r / Ix, abs=1e-10)
    assert lin.A[S["p"], S["r"]] == pytest.approx((Iy - Iz) * q / Ix, abs=1e-10)
    assert lin.A[S["q"], S["p"]] == pytest.approx((Iz - Ix) * r / Iy, abs=1e-10)
    assert lin.A[S["q"], S["r"]] == pytest.approx((Iz - Ix) * p / Iy, abs=1e-10)
    assert lin.A[S["r"], S["p"]] == pytest.approx((Ix - Iy) * q / Iz, abs=1e-10)
    # Eq. (19): ψ' = (sφ q + cφ r)/cθ, so dψ'/dr = cφ/cθ and dψ'/dθ = (sφ q + cφ r) sθ/cθ².
    assert lin.A[S["psi"], S["r"]] == pytest.approx(math.cos(phi) / math.cos(theta), abs=1e-12)
    assert lin.A[S["psi"], S["theta"]] == pytest.approx(
        (math.sin(phi) * q + math.cos(phi) * r) * math.sin(theta) / math.cos(theta) ** 2,
        abs=1e-10,
    )
    # φ' = p + (sφ q + cφ r) tanθ: dφ'/dφ = (cφ q - sφ r) tanθ.
    assert lin.A[S["phi"], S["phi"]] == pytest.approx(
        (math.cos(phi) * q - math.sin(phi) * r) * math.tan(theta), abs=1e-10
    )


def test_central_method_and_bad_operating_points():
    state, inputs = NON_HOVER[1]
    rich = linearize("report", state, inputs)
    plain = linearize("report", state, inputs, method="central")
    assert plain.method == "central" and np.isnan(plain.A_error).all()
    np.testing.assert_allclose(plain.A, rich.A, atol=1e-6)
    with pytest.raises(ValueError, match=r"state must have 12 entries"):
        linearize("script", (0.0,) * 11)
    with pytest.raises(ValueError, match=r"state\.phi must be finite"):
        linearize("script", (0.0,) * 6 + (math.nan,) + (0.0,) * 5)
    with pytest.raises(ValueError, match=r"inputs\.U3 must be a number"):
        linearize("script", None, (1.0, 0.0, "x", 0.0))
    with pytest.raises(ValueError, match="method must be one of"):
        linearize("script", method="complex-step")
    with pytest.raises(ValueError, match="gimbal lock"):
        linearize("script", (0.0,) * 7 + (math.pi / 2,) + (0.0,) * 4)
    with pytest.raises(ValueError, match="preset must be one of"):
        linearize("nonesuch")


def test_to_statespace():
    lin = linearize("script")
    full = lin.to_statespace()
    assert isinstance(full, control.StateSpace)
    assert full.nstates == 12 and full.ninputs == 4 and full.noutputs == 12
    assert full.input_labels == list(layout.INPUT_NAMES)
    attitude = lin.to_statespace(outputs=("phi", "theta"))
    assert attitude.output_labels == ["phi", "theta"]
    np.testing.assert_array_equal(attitude.C[0], np.eye(12)[S["phi"]])
    with pytest.raises(ValueError, match="unknown state 'roll'"):
        lin.to_statespace(outputs=("roll",))
    loop = channel_loops("script")["roll"].to_statespace()
    assert loop.input_labels == ["phi_des"] and loop.output_labels == ["phi"]
    assert control.dcgain(loop) == pytest.approx(1.0)


def test_to_statespace_without_python_control(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control now fails
    with pytest.raises(ImportError, match="needs python-control: pip install control"):
        linearize("script").to_statespace()
    with pytest.raises(ImportError, match="needs python-control"):
        channel_loops("script")["yaw"].to_statespace()


# --- channel_loops -------------------------------------------------------------------
def expected_polynomials(config: str) -> dict[str, tuple[float, float, float]]:
    """s^2 + a1 s + a0 of each seed loop, from the gains, the thrust law and Table 1."""
    chosen = preset(config)
    gains, vehicle = chosen.gains, chosen.vehicle
    # Script: z'' = Kp e - Kd z'. Eq. (25): z'' = (Kp e - Kd z')/m. Attitude: I y'' = Kp e - Kd y'.
    b_z = 1.0 if chosen.thrust_law is quadsim.ThrustLaw.ACCELERATION else 1.0 / vehicle.mass
    return {
        "altitude": (1.0, b_z * gains.kd_z, b_z * gains.kp_z),
        "roll": (1.0, gains.kd_phi / vehicle.Ix, gains.kp_phi / vehicle.Ix),
        "pitch": (1.0, gains.kd_theta / vehicle.Iy, gains.kp_theta / vehicle.Iy),
        "yaw": (1.0, gains.kd_psi / vehicle.Iz, gains.kp_psi / vehicle.Iz),
    }


def test_altitude_damping_ratios_from_the_gains():
    kp, kd, m = 1.8, 2.0, 0.65
    script = channel_loops("script")["altitude"]
    report = channel_loops("report")["altitude"]
    # s^2 + Kd s + Kp and s^2 + (Kd/m) s + Kp/m.
    assert script.damping_ratio == pytest.approx(kd / (2.0 * math.sqrt(kp)), rel=1e-12)
    assert script.damping_ratio == pytest.approx(0.745, abs=5e-4)
    assert script.natural_frequency == pytest.approx(math.sqrt(kp), rel=1e-12)
    assert report.damping_ratio == pytest.approx(kd / (2.0 * math.sqrt(kp * m)), rel=1e-12)
    assert report.damping_ratio == pytest.approx(0.925, abs=5e-4)
    assert report.natural_frequency == pytest.approx(math.sqrt(kp / m), rel=1e-12)


@pytest.mark.parametrize("config", ["script", "report"])
def test_loop_poles_are_the_roots_of_the_characteristic_polynomial(config):
    loops = channel_loops(config)
    assert tuple(loops) == quadsim.CHANNELS
    for channel, polynomial in expected_polynomials(config).items():
        loop = loops[channel]
        roots = np.roots(polynomial)
        np.testing.assert_allclose(np.sort_complex(loop.poles), np.sort_complex(roots), rtol=1e-10)
        np.testing.assert_allclose(loop.characteristic_polynomial, polynomial, rtol=1e-10)
        _, a1, a0 = polynomial
        np.testing.assert_allclose(loop.A, [[0.0, 1.0], [-a0, -a1]], rtol=1e-10, atol=1e-12)
        # wn^2 = p1 p2 = a0 and 2 zeta wn = -(p1 + p2) = a1, for real and complex pairs alike.
        assert loop.natural_frequency == pytest.approx(math.sqrt(a0), rel=1e-10)
        assert loop.damping_ratio == pytest.approx(a1 / (2.0 * math.sqrt(a0)), rel=1e-10)
        if channel != "altitude":
            # Both attitude loops are overdamped: two real poles, zeta >= 1.
            assert np.all(loop.poles.imag == 0.0) and loop.damping_ratio >= 1.0


def test_closed_loop_decouples_into_the_four_channels_at_hover():
    lin = linearize("report")
    K, K_r = seed_pd_feedback("report", lin)
    A_cl = lin.A + lin.B @ K
    blocks = (("z", "vz"), ("phi", "p"), ("theta", "q"), ("psi", "r"))
    for block in blocks:
        rows = [S[name] for name in block]
        others = [i for i in range(12) if i not in rows]
        assert np.all(A_cl[np.ix_(rows, others)] == 0.0), block
    assert np.count_nonzero(lin.B @ K_r) == 4


@pytest.mark.parametrize("config", ["script", "report"])
def test_simulated_single_channel_steps_overshoot_as_the_continuous_loops_predict(config):
    loops = channel_loops(config)
    # The whole record after the step (9 s): python-control's default horizon stops before
    # the report's altitude peak at 4.95 s.
    T = np.arange(0.0, 9.0 + 5e-4, 1e-3)
    for channel, index in zip(
        quadsim.CHANNELS, (S["z"], S["phi"], S["theta"], S["psi"]), strict=True
    ):
        loop = loops[channel]
        info = control.step_info(control.ss(loop.A, loop.B, loop.C, loop.D), T=T)
        assert loop.overshoot == pytest.approx(info["Overshoot"], rel=1e-4, abs=1e-9)
        scenario = quadsim.StepScenario.single_channel(channel)
        result = quadsim.simulate(config, scenario)
        simulated = quadsim.step_metrics(result.t, result.states[:, index], step_time=0.999)
        # Percentage points of the step: the sampled loop (explicit Euler, backward
        # difference, 1 ms) against its continuous idealisation.
        assert simulated.overshoot == pytest.approx(info["Overshoot"], abs=0.01), channel
        assert simulated.settling_time == pytest.approx(info["SettlingTime"], abs=0.01), channel
    if config == "script":
        # The one loop with a sizeable overshoot agrees within 1 % of itself.
        altitude = quadsim.simulate(config, quadsim.StepScenario.single_channel("altitude"))
        os_sim = quadsim.step_metrics(altitude.t, altitude["z"], step_time=0.999).overshoot
        assert os_sim == pytest.approx(loops["altitude"].overshoot, rel=0.01)


# --- quadsim linearize -----------------------------------------------------------------
def test_cli_linearize_prints_a_b_and_the_loops():
    completed = run_cli("linearize", str(SCENARIOS / "report.toml"))
    assert completed.returncode == 0, completed.stderr
    out = completed.stdout
    assert "A = df/dx:" in out and "B = df/du:" in out
    lines = out.splitlines()
    header = next(line for line in lines if line.split()[:3] == ["x", "y", "z"])
    assert header.split() == ["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
    vx_row = next(line for line in lines if line.startswith("vx ")).split()
    assert vx_row[1 + S["theta"]] == "9.81"
    p_row = [line for line in lines if line.startswith("p ")]
    assert p_row[-1].split()[1:] == ["0", "133.3", "0", "0"]  # B's row p: 1/Ix
    assert "open-loop eigenvalues (1/s): " + ", ".join(["0"] * 12) in out
    altitude = next(line for line in lines if line.startswith("altitude "))
    assert "0.9245" in altitude and "-1.538+0.6343j" in altitude
    assert any(line.startswith("yaw ") and "2.108" in line for line in lines)
    assert stderr_lines(completed) == []


def test_cli_linearize_refuses_a_bad_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass = -1\n")
    completed = run_cli("linearize", str(bad))
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1
    assert "vehicle.mass: must be positive" in completed.stderr
    assert list(tmp_path.iterdir()) == [bad]
