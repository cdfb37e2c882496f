"""Mahony's filter (quadsim.control.estimation.mahony) against the ``ahrs`` package's.

Both run on the same IMU record, synthesised from the analytic flight of
tests/estimation_flight.py with noise and a gyro bias. Conventions: ahrs's quaternions are
scalar first and its ``Quaternion.to_DCM()`` is the body-to-Earth rotation, and its
accelerometer reference is Rᵀ (0, 0, 1), the specific force of a z-up Earth frame: quadsim's
conventions, so no mapping is needed. ahrs integrates q ← normalise(q + ½ q ⊗ (0, Ω) Δt),
quadsim the exact q ⊗ Exp(Ω Δt); the two differ by about |Ω Δt|³ / 12 per step (1e-10 rad
here), which bounds the agreement the reference allows.
"""

from __future__ import annotations

import ahrs.filters
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimation_flight as flight_data
from quadsim.control.estimation import MahonyGains, mahony_update, mahony_update_field

KP, KI = 1.0, 0.3  # the paper's experimental gains (Mahony et al. 2008, §VI)


def record(seed=7):
    """The flight's gyro (with a bias and noise) and accelerometer (with noise) samples."""
    truth = flight_data.truth()
    rng = np.random.default_rng(seed)
    dt = 1.0 / flight_data.IMU_RATE
    gyro = (
        truth.gyro
        + np.array([0.02, -0.01, 0.015])
        + 2e-4 / np.sqrt(dt) * rng.standard_normal(truth.gyro.shape)
    )
    accel = truth.accel + 2e-3 / np.sqrt(dt) * rng.standard_normal(truth.accel.shape)
    field = truth.rotation.inv().apply(flight_data.FIELD) + 0.3 * rng.standard_normal(
        truth.accel.shape
    )
    return truth, gyro, accel, field


def angle_between(q1, q2) -> np.ndarray:
    """Rotation angle (rad) between scalar-first quaternions, row by row."""
    r1 = Rotation.from_quat(np.roll(q1, -1, axis=-1))
    r2 = Rotation.from_quat(np.roll(q2, -1, axis=-1))
    return (r1.inv() * r2).magnitude()


def quadsim_run(truth, gyro, accel, field=None, q0=None):
    dt = 1.0 / flight_data.IMU_RATE
    gains = MahonyGains(kp=KP, ki=KI)
    q = np.array(truth.q[0] if q0 is None else q0)
    bias = np.zeros(3)
    out = np.empty((truth.t.size, 4))
    out[0] = q
    for k in range(1, truth.t.size):
        # ahrs's sample k updates Q[k-1] to Q[k]: the same pairing here.
        if field is None:
            mahony_update(q, bias, gyro[k], accel[k], dt, gains)
        else:
            mahony_update_field(q, bias, gyro[k], accel[k], field[k], flight_data.FIELD, dt,
                                gains)  # fmt: skip
        out[k] = q
    return out, bias


def test_mahony_equals_ahrs_on_the_same_imu_record():
    truth, gyro, accel, _ = record()
    reference = ahrs.filters.Mahony(gyr=gyro, acc=accel, frequency=flight_data.IMU_RATE,
                                    k_P=KP, k_I=KI, q0=truth.q[0])  # fmt: skip
    ours, bias = quadsim_run(truth, gyro, accel)
    assert np.max(angle_between(ours, reference.Q)) < 1e-6
    assert np.max(np.abs(bias - reference.b)) < 1e-8


def test_mahony_corrects_a_tilt_error_as_ahrs_does():
    """From 0.3 rad of roll error, both filters converge along the same path, and the tilt
    (the body z axis; yaw is not observed) to within the flight's accelerations over g."""
    truth, gyro, accel, _ = record(seed=8)
    q0 = np.roll((truth.rotation[0] * Rotation.from_rotvec([0.3, 0.0, 0.0])).as_quat(), 1)
    reference = ahrs.filters.Mahony(gyr=gyro, acc=accel, frequency=flight_data.IMU_RATE,
                                    k_P=KP, k_I=KI, q0=q0)  # fmt: skip
    ours, _ = quadsim_run(truth, gyro, accel, q0=q0)
    assert np.max(angle_between(ours, reference.Q)) < 1e-6
    z_ours = Rotation.from_quat(np.roll(ours[-1], -1)).apply([0.0, 0.0, 1.0])
    z_true = truth.rotation[-1].apply([0.0, 0.0, 1.0])
    assert np.arccos(np.clip(z_ours @ z_true, -1.0, 1.0)) < 0.05


def test_mahony_with_the_magnetometer_tracks_the_truth_and_ahrs_marg():
    """With the field, yaw is observed too. ahrs's MARG form takes the field's reference from
    the measurement itself (north along y, its inclination from the estimate), quadsim the
    known field, so they agree only as closely as both track the truth: within 0.05 rad of it
    after 2 s (the unknown gyro bias of 0.02 rad/s is integrated out at k_I = 0.3), and
    within 0.02 rad of each other."""
    truth, gyro, accel, field = record(seed=9)
    reference = ahrs.filters.Mahony(gyr=gyro, acc=accel, mag=field,
                                    frequency=flight_data.IMU_RATE, k_P=KP, k_I=KI,
                                    q0=truth.q[0])  # fmt: skip
    ours, _ = quadsim_run(truth, gyro, accel, field=field)
    late = truth.t > 2.0
    assert np.max(angle_between(ours[late], truth.q[late])) < 0.05
    assert np.max(angle_between(ours[late], reference.Q[late])) < 0.02


@pytest.mark.parametrize("field", MahonyGains._fields)
def test_a_negative_gain_is_one_error_naming_it(field):
    values = dict.fromkeys(MahonyGains._fields, 1.0)
    values[field] = -0.5
    with pytest.raises(ValueError, match=rf"^MahonyGains\.{field} must be non-negative"):
        MahonyGains(**values)
