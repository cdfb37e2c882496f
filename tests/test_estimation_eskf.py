"""The ESKF (quadsim.control.estimation.eskf) against a NumPy reference written here, step for step.

The reference is plain dense matrix algebra on SciPy's rotations, written from Solà (2017)
independently of the compiled code: F_x of eq. (269), Q_i, K = P Hᵀ (H P Hᵀ + R)⁻¹, the
Joseph form, the injection and the reset with G. A flight of random IMU samples with every
correction interleaved must agree to 1e-9; the Joseph update must hold for a suboptimal gain;
the compiled functions must not allocate.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.control.estimation import (
    EskfNoise,
    eskf_arrays,
    eskf_correct_altitude,
    eskf_correct_attitude,
    eskf_correct_magnetometer,
    eskf_correct_position,
    eskf_correct_velocity,
    eskf_predict,
)
from quadsim.control.estimation.kalman import GAIN, joseph_update, workspace

G = 9.81
NOISE = EskfNoise(accel_density=0.02, gyro_density=0.003, accel_bias_walk=0.004,
                  gyro_bias_walk=5e-4)  # fmt: skip
FIELD = np.array([0.0, 21.0, -43.0])


def rotation(q) -> Rotation:
    """SciPy's rotation of a scalar-first quaternion."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def scalar_first(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def reference_predict(x, P, accel, gyro, dt):
    """Solà 2017 eqs. (260) and (269), P ← F_x P F_xᵀ + F_i Q_i F_iᵀ, dense."""
    p, v, q, ba, bg = x[0:3], x[3:6], x[6:10], x[10:13], x[13:16]
    R = rotation(q).as_matrix()
    a, w = accel - ba, gyro - bg
    acc = R @ a + np.array([0.0, 0.0, -G])
    out = x.copy()
    out[0:3] = p + v * dt + 0.5 * acc * dt * dt
    out[3:6] = v + acc * dt
    out[6:10] = scalar_first(rotation(q) * Rotation.from_rotvec(w * dt))
    I3 = np.eye(3)
    F = np.eye(15)
    F[0:3, 3:6] = I3 * dt
    F[3:6, 6:9] = -R @ skew(a) * dt
    F[3:6, 9:12] = -R * dt
    F[6:9, 6:9] = Rotation.from_rotvec(w * dt).as_matrix().T
    F[6:9, 12:15] = -I3 * dt
    Fi = np.zeros((15, 12))
    Fi[3:15, :] = np.eye(12)
    Qi = np.diag(
        np.repeat(
            [
                NOISE.accel_density**2 * dt,
                NOISE.gyro_density**2 * dt,
                NOISE.accel_bias_walk**2 * dt,
                NOISE.gyro_bias_walk**2 * dt,
            ],
            3,
        )
    )
    return out, F @ P @ F.T + Fi @ Qi @ Fi.T


def reference_correct(x, P, H, y, variance):
    """K, δx, the Joseph form, the injection and the reset G (Solà 2017 §6.1-6.3)."""
    Rm = variance * np.eye(len(y))
    S = H @ P @ H.T + Rm
    K = P @ H.T @ np.linalg.inv(S)
    dx = K @ y
    IKH = np.eye(15) - K @ H
    P = IKH @ P @ IKH.T + K @ Rm @ K.T
    out = x.copy()
    out[0:6] += dx[0:6]
    out[6:10] = scalar_first(rotation(x[6:10]) * Rotation.from_rotvec(dx[6:9]))
    out[10:16] += dx[9:15]
    Gm = np.eye(15)
    Gm[6:9, 6:9] = np.eye(3) - skew(0.5 * dx[6:9])
    return out, Gm @ P @ Gm.T


def block_h(col, rows):
    H = np.zeros((len(rows), 15))
    H[:, col : col + 3] = rows
    return H


def reference_measurement(kind, x, z):
    """(H, innovation) of each correction for the reference."""
    R = rotation(x[6:10]).as_matrix()
    if kind == "position":
        return block_h(0, np.eye(3)), z - x[0:3]
    if kind == "velocity":
        return block_h(3, np.eye(3)), z - x[3:6]
    if kind == "altitude":
        return block_h(0, np.array([[0.0, 0.0, 1.0]])), np.array([z - x[2]])
    if kind == "magnetometer":
        h = R.T @ FIELD
        return block_h(6, skew(h)), z - h
    if kind == "attitude":
        error = (rotation(x[6:10]).inv() * rotation(z)).as_rotvec()
        return block_h(6, np.eye(3)), error
    raise AssertionError(kind)


STD = {"position": 0.05, "velocity": 0.1, "altitude": 0.3, "magnetometer": 0.8, "attitude": 0.01}


def compiled_correct(kind, nominal, P, work, z):
    if kind == "position":
        eskf_correct_position(nominal, P, work, z, STD[kind])
    elif kind == "velocity":
        eskf_correct_velocity(nominal, P, work, z, STD[kind])
    elif kind == "altitude":
        eskf_correct_altitude(nominal, P, work, z, STD[kind])
    elif kind == "magnetometer":
        eskf_correct_magnetometer(nominal, P, work, z, FIELD, STD[kind])
    else:
        eskf_correct_attitude(nominal, P, work, z, STD[kind])


def random_measurement(kind, x, rng):
    """A measurement near the estimate (so that the innovations are of a usual size)."""
    if kind == "position":
        return x[0:3] + 0.1 * rng.standard_normal(3)
    if kind == "velocity":
        return x[3:6] + 0.2 * rng.standard_normal(3)
    if kind == "altitude":
        return float(x[2] + 0.3 * rng.standard_normal())
    if kind == "magnetometer":
        return rotation(x[6:10]).inv().apply(FIELD) + rng.standard_normal(3)
    return scalar_first(rotation(x[6:10]) * Rotation.from_rotvec(0.02 * rng.standard_normal(3)))


def initial(rng):
    x = np.zeros(16)
    x[0:6] = rng.standard_normal(6)
    x[6:10] = scalar_first(Rotation.from_rotvec(rng.standard_normal(3)))
    x[10:13] = 0.1 * rng.standard_normal(3)
    x[13:16] = 0.01 * rng.standard_normal(3)
    A = rng.standard_normal((15, 15))
    P = 0.01 * (A @ A.T / 15.0 + np.eye(15))
    return x, P


def assert_close(compiled, reference, what):
    scale = max(1.0, float(np.max(np.abs(reference))))
    assert np.max(np.abs(compiled - reference)) <= 1e-9 * scale, what


def test_eskf_matches_the_numpy_reference_step_for_step():
    rng = np.random.default_rng(27)
    x, P_ref = initial(rng)
    nominal, P, work = eskf_arrays(x, P_ref)
    kinds = ("position", "velocity", "altitude", "magnetometer", "attitude")
    dt = 0.002
    for step in range(300):
        accel = np.array([0.3, -0.2, G]) + rng.standard_normal(3)
        gyro = 0.5 * rng.standard_normal(3)
        x, P_ref = reference_predict(x, P_ref, accel, gyro, dt)
        eskf_predict(nominal, P, work, accel, gyro, dt, NOISE, G)
        assert_close(nominal, x, f"nominal after predict {step}")
        assert_close(P, P_ref, f"P after predict {step}")
        if step % 3 == 0:
            kind = kinds[(step // 3) % len(kinds)]
            z = random_measurement(kind, x, rng)
            H, y = reference_measurement(kind, x, z)
            x, P_ref = reference_correct(x, P_ref, H, y, STD[kind] ** 2)
            compiled_correct(kind, nominal, P, work, np.asarray(z) if kind != "altitude" else z)
            # q and -q are one attitude; the reference's sign follows SciPy's.
            if np.dot(nominal[6:10], x[6:10]) < 0.0:
                x[6:10] = -x[6:10]
            assert_close(nominal, x, f"nominal after {kind} {step}")
            assert_close(P, P_ref, f"P after {kind} {step}")
    assert np.array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0.0


def test_joseph_update_holds_for_a_suboptimal_gain():
    """(I - K H) P (I - K H)ᵀ + K R Kᵀ for any K, not the (I - K H) P of the optimal gain."""
    rng = np.random.default_rng(5)
    _, P0 = initial(rng)
    H_rows = ((0.0, 0.0, 1.0), (1.0, 0.5, 0.0))
    H = block_h(6, np.array(H_rows))
    variance = 0.04
    K = 0.3 * rng.standard_normal((15, 2))
    P = P0.copy()
    work = workspace(15)
    work[15 + GAIN : 15 + GAIN + 2] = K.T
    joseph_update(P, work, 6, H_rows, variance)
    IKH = np.eye(15) - K @ H
    expected = IKH @ P0 @ IKH.T + variance * K @ K.T
    assert np.max(np.abs(P - expected)) < 1e-12
    assert np.array_equal(P, P.T)


def test_predict_and_corrections_do_not_allocate(tmp_path: Path):
    """Called from compiled code (as the flight loop will), no NRT allocation per call.

    A fresh interpreter with NUMBA_NRT_STATS=1 counts the allocations of a compiled driver
    that calls every function once and ten times: the difference must be zero (what the
    driver's own arguments cost is the same in both).
    """
    script = textwrap.dedent(
        """
        import numpy as np
        from numba import njit
        from numba.core.runtime import rtsys
        from quadsim.control.estimation import *

        @njit
        def drive(nominal, P, work, a, w, z, q, field, noise, times):
            for _ in range(times):
                eskf_predict(nominal, P, work, a, w, 0.002, noise, 9.81)
                eskf_correct_position(nominal, P, work, z, 0.01)
                eskf_correct_velocity(nominal, P, work, z, 0.1)
                eskf_correct_altitude(nominal, P, work, 0.1, 0.3)
                eskf_correct_magnetometer(nominal, P, work, field, field, 0.5)
                eskf_correct_attitude(nominal, P, work, q, 0.01)

        nominal, P, work = eskf_arrays(P0=np.eye(15) * 1e-2)
        args = (np.array([0.1, 0.2, 9.8]), np.array([0.1, -0.2, 0.3]), np.zeros(3),
                np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 20.0, -40.0]),
                EskfNoise(0.01, 0.001, 1e-4, 1e-5))
        drive(nominal, P, work, *args, 1)
        counts = []
        for times in (1, 10):
            before = rtsys.get_allocation_stats().alloc
            drive(nominal, P, work, *args, times)
            counts.append(rtsys.get_allocation_stats().alloc - before)
        print(counts[1] - counts[0])
        """
    )
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, NUMBA_NRT_STATS="1", PYTHONPATH=str(root / "src"))
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == "0"


@pytest.mark.parametrize("field", EskfNoise._fields)
@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_a_bad_noise_value_is_one_error_naming_it(field, value):
    values = dict.fromkeys(EskfNoise._fields, 1e-3)
    values[field] = value
    with pytest.raises(ValueError, match=rf"^EskfNoise\.{field} must be"):
        EskfNoise(**values)
