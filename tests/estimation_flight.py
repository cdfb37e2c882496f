"""A known smooth flight and its simulated sensors, for the estimators' tests and docs figure.

The truth is analytic: position p(t) and yaw, pitch, roll ψ, θ, φ(t) are sums of sines, so
the velocity, acceleration and the body rates (eq. (18) of the seed report) are exact. The
IMU reports each period's increments, as a delta-angle, delta-velocity IMU does: the gyro
sample k is the rotation vector Log(q_kᵀ ⊗ q_k+1) / Δt and the accelerometer sample
R_kᵀ ((v_k+1 - v_k) / Δt - g_vec), so that the ESKF's discrete model (Solà 2017 eq. (260))
is exact for the noise-free samples and a consistency check measures the noise model, not
the discretisation; the increments agree with the analytic rates and specific force to
O(Δt) (tests/test_estimation_consistency.py checks it). Each sensor adds white noise of the
filter's declared density and the biases walk as the filter assumes.

Used by tests/test_estimation_consistency.py and docs/estimation_figure.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from quadsim.control.estimation import EskfNoise
from quadsim.control.estimation.eskf import eskf_arrays
from quadsim.control.estimation.replay import eskf_replay, no_aiding

G = 9.81  # m/s^2
IMU_RATE = 500.0  # Hz
DURATION = 5.0  # s
FIELD = np.array([0.0, 20.0, -45.0])  # µT, Earth frame (x east, y north, z up): mid-latitude

#: A MEMS IMU with its noise inflated by vibration: densities in (m/s^2)/sqrt(Hz) and
#: (rad/s)/sqrt(Hz), random walks in (m/s^2)/sqrt(s) and (rad/s)/sqrt(s).
NOISE = EskfNoise(accel_density=2.0e-3, gyro_density=2.0e-4, accel_bias_walk=1.0e-3,
                  gyro_bias_walk=2.0e-5)  # fmt: skip
#: Standard deviations of the initial error: position (m), velocity (m/s), attitude (rad),
#: accelerometer bias (m/s^2), gyroscope bias (rad/s).
INITIAL_STD = (0.05, 0.05, 0.02, 0.03, 2.0e-3)


@dataclass(frozen=True)
class Configuration:
    """Aiding sensors: each rate in Hz (0 leaves it out) and standard deviation (SI)."""

    name: str
    position_rate: float = 0.0
    position_std: float = 1.0
    velocity_rate: float = 0.0
    velocity_std: float = 1.0
    altitude_rate: float = 0.0
    altitude_std: float = 1.0
    field_rate: float = 0.0
    field_std: float = 1.0


MOCAP = Configuration("mocap", position_rate=100.0, position_std=1.0e-3)
GPS_BARO_MAG = Configuration(
    "gps+baro+mag", position_rate=10.0, position_std=0.5, velocity_rate=10.0,
    velocity_std=0.1, altitude_rate=50.0, altitude_std=0.3, field_rate=50.0, field_std=0.5,
)  # fmt: skip


def euler(t):
    """Yaw, pitch, roll (rad) and their rates (rad/s) at times t, each shape (n,)."""
    psi, dpsi = 0.5 * np.sin(0.3 * t), 0.15 * np.cos(0.3 * t)
    theta, dtheta = 0.1 * np.sin(0.7 * t + 0.5), 0.07 * np.cos(0.7 * t + 0.5)
    phi, dphi = 0.15 * np.sin(0.9 * t), 0.135 * np.cos(0.9 * t)
    return (psi, theta, phi), (dpsi, dtheta, dphi)


def position(t):
    """Position (m), velocity (m/s) and acceleration (m/s^2), each shape (n, 3)."""
    w = np.array([0.8, 0.6, 0.5])
    amp = np.array([1.0, 1.0, 0.5])
    phase = np.array([0.0, 0.3, np.pi / 2.0])
    arg = np.outer(t, w) + phase
    return amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)


def rotations(t) -> Rotation:
    """Body-to-Earth attitude at times t: yaw, then pitch, then roll (intrinsic z-y-x)."""
    (psi, theta, phi), _ = euler(t)
    return Rotation.from_euler("ZYX", np.column_stack([psi, theta, phi]))


def body_rates(t):
    """Analytic body rates (p, q, r) (rad/s), eq. (18) of the seed report, shape (n, 3)."""
    (_, theta, phi), (dpsi, dtheta, dphi) = euler(t)
    return np.column_stack([
        dphi - np.sin(theta) * dpsi,
        np.cos(phi) * dtheta + np.sin(phi) * np.cos(theta) * dpsi,
        -np.sin(phi) * dtheta + np.cos(phi) * np.cos(theta) * dpsi,
    ])  # fmt: skip


@dataclass
class Truth:
    """The true flight at the IMU's samples and its noise-free IMU increments."""

    t: np.ndarray  # (n,) s
    p: np.ndarray  # (n, 3) m
    v: np.ndarray  # (n, 3) m/s
    rotation: Rotation  # n attitudes, body to Earth
    gyro: np.ndarray  # (n, 3) rad/s, sample k over [t_k, t_k+1) (the last repeats)
    accel: np.ndarray  # (n, 3) m/s^2

    @property
    def q(self) -> np.ndarray:
        """Quaternions (qw, qx, qy, qz), shape (n, 4)."""
        return np.roll(self.rotation.as_quat(), 1, axis=1)


def truth(duration: float = DURATION, rate: float = IMU_RATE) -> Truth:
    """The analytic flight sampled at the IMU's rate, with the exact increments as IMU."""
    dt = 1.0 / rate
    t = np.arange(round(duration * rate) + 1) * dt
    p, v, _ = position(t)
    rot = rotations(t)
    step = rot[:-1].inv() * rot[1:]
    gyro = step.as_rotvec() / dt
    gravity = np.array([0.0, 0.0, -G])
    accel = rot[:-1].inv().apply(np.diff(v, axis=0) / dt - gravity)
    return Truth(t, p, v, rot, np.vstack([gyro, gyro[-1:]]), np.vstack([accel, accel[-1:]]))


def initial_covariance() -> np.ndarray:
    """P_0: the diagonal of :data:`INITIAL_STD` squared, each block of three."""
    return np.diag(np.repeat(np.square(INITIAL_STD), 3))


def every(rate: float, n: int) -> np.ndarray:
    """Rows (of n IMU samples) at which a sensor of ``rate`` Hz samples; none for 0 Hz."""
    mask = np.zeros(n, dtype=bool)
    if rate > 0.0:
        mask[:: round(IMU_RATE / rate)] = True
        mask[0] = False  # the first estimate is the prior, to check P_0 too
    return mask


def random_walk(density: float, dt: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """n samples (n, 3) of a random walk from 0 with increments of std density * sqrt(dt)."""
    steps = density * np.sqrt(dt) * rng.standard_normal((n, 3))
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)


def simulate_run(flight: Truth, config: Configuration, rng: np.random.Generator, buffers=None):
    """One run: noisy sensors drawn from ``rng``, the ESKF replayed on them.

    Returns
    -------
    (errors, covariances)
        errors (n, 15): truth minus estimate (δp, δv, δθ with q_true = q̂ ⊗ Exp(δθ), δb_a,
        δb_g); covariances (n, 15, 15), the filter's P (a view of ``buffers`` if given).
    """
    n = flight.t.size
    dt = 1.0 / IMU_RATE
    P0 = initial_covariance()
    initial_error = rng.multivariate_normal(np.zeros(15), P0)
    accel_bias = initial_error[9:12] + random_walk(NOISE.accel_bias_walk, dt, n, rng)
    gyro_bias = initial_error[12:15] + random_walk(NOISE.gyro_bias_walk, dt, n, rng)
    accel = (
        flight.accel + accel_bias + NOISE.accel_density / np.sqrt(dt) * rng.standard_normal((n, 3))
    )
    gyro = flight.gyro + gyro_bias + NOISE.gyro_density / np.sqrt(dt) * rng.standard_normal((n, 3))
    aiding = no_aiding(n)
    fields = {}
    for name, truth_values, rate, std in (
        ("position", flight.p, config.position_rate, config.position_std),
        ("velocity", flight.v, config.velocity_rate, config.velocity_std),
        ("altitude", flight.p[:, 2], config.altitude_rate, config.altitude_std),
        ("field", flight.rotation.inv().apply(FIELD), config.field_rate, config.field_std),
    ):
        rows = every(rate, n)
        record = np.full(truth_values.shape, np.nan)
        record[rows] = truth_values[rows] + std * rng.standard_normal(truth_values[rows].shape)
        fields[name] = record
        fields[f"{name}_std"] = std
    aiding = aiding._replace(**fields, field_reference=FIELD.copy())
    # The filter starts from the truth minus the initial error (the error is truth - estimate).
    nominal0 = np.concatenate([
        flight.p[0] - initial_error[0:3],
        flight.v[0] - initial_error[3:6],
        np.roll((flight.rotation[0] * Rotation.from_rotvec(-initial_error[6:9])).as_quat(), 1),
        np.zeros(3),
        np.zeros(3),
    ])  # fmt: skip
    nominal, P, work = eskf_arrays(nominal0, P0)
    if buffers is None:
        buffers = (np.empty((n, 16)), np.empty((n, 15, 15)))
    estimates, covariances = buffers
    eskf_replay(nominal, P, work, accel, gyro, dt, NOISE, G, aiding, estimates, covariances)
    q_est = Rotation.from_quat(np.roll(estimates[:, 6:10], -1, axis=1))
    errors = np.column_stack([
        flight.p - estimates[:, 0:3],
        flight.v - estimates[:, 3:6],
        (q_est.inv() * flight.rotation).as_rotvec(),
        accel_bias - estimates[:, 10:13],
        gyro_bias - estimates[:, 13:16],
    ])  # fmt: skip
    return errors, covariances
