"""quadsim's ESKF run on a log's own sensor readings, against the autopilot's estimate.

:func:`replay_eskf` feeds the error-state EKF (:mod:`quadsim.control.estimation.eskf`, the
replay of :func:`~quadsim.control.estimation.replay.eskf_replay`) with a log's IMU samples,
one prediction per sample held over the period, and corrects it with the log's GPS fixes and
velocity, barometric altitude and magnetometer, each at the first IMU sample at or after its
own time. What the filter assumes is the autopilot's own tuning where the log has it
(PX4's EKF2 parameters, :func:`noise_from_parameters`). It starts at the autopilot's estimate
at the first IMU sample after the first GPS fix, its biases at zero, and is compared with
that estimate at every IMU sample:

- the attitude error, the angle of q_autopilot* ⊗ q_quadsim (deg);
- the position error, with the two estimates' origins made to agree at the start (the
  autopilot's local frame starts where its EKF did, the replay's at the first GPS fix).

Frames: the replay runs in the GPS's local frame of the import (north, west, up from the
first fix, :func:`quadsim.logs.importing.local_fixes`); the barometer measures its height
from its reading at the start; the magnetometer's reference field (the log does not give the
location's) is the mean over the flight of R_autopilot m_measured, the field the autopilot's
attitude and the magnetometer agree on on average.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.control.estimation.eskf import BA_AT, BG_AT, P_AT, Q_AT, V_AT, eskf_arrays
from quadsim.control.estimation.parameters import EskfNoise
from quadsim.control.estimation.replay import Aiding, eskf_replay
from quadsim.logs import frames, ulog
from quadsim.logs.importing import first_fix, local_fixes
from quadsim.logs.resample import GAP_PERIODS, median_period, resample, resample_attitude
from quadsim.physics.dynamics import quaternion_to_rotation

#: Standard gravity (m/s²).
GRAVITY = 9.80665
#: The autopilot's tuning where a log lacks it: PX4's EKF2 defaults (v1.14), and its
#: prediction period EKF2_PREDICT_US (µs).
PX4_DEFAULTS = {
    "EKF2_GYR_NOISE": 0.015, "EKF2_ACC_NOISE": 0.35, "EKF2_GYR_B_NOISE": 0.001,
    "EKF2_ACC_B_NOISE": 0.003, "EKF2_GPS_P_NOISE": 0.5, "EKF2_GPS_V_NOISE": 0.3,
    "EKF2_BARO_NOISE": 3.5, "EKF2_MAG_NOISE": 0.05, "EKF2_PREDICT_US": 10000,
}  # fmt: skip
#: A sample is airborne from this height above the autopilot's first altitude (m).
AIRBORNE_HEIGHT = 0.3
#: The initial covariance's standard deviations: position (m), velocity (m/s), attitude
#: (rad), accelerometer bias (m/s²), gyroscope bias (rad/s).
INITIAL_STD = (0.5, 0.3, 0.05, 0.1, 0.01)


@dataclass(frozen=True)
class ReplayNoise:
    """What the replayed filter assumes, in quadsim's units (SI, the field in µT)."""

    imu: EskfNoise
    gps_position: float
    gps_velocity: float
    barometer: float
    magnetometer: float


def noise_from_parameters(parameters: dict) -> ReplayNoise:
    """The filter's noise from PX4's EKF2 parameters (:data:`PX4_DEFAULTS` where absent).

    EKF2 takes EKF2_GYR_NOISE σ_g (rad/s) and EKF2_ACC_NOISE σ_a (m/s²) as the standard
    deviations of the rates it integrates over its prediction period Δt (EKF2_PREDICT_US), a
    variance (σ Δt)² per prediction: a density N = σ √Δt. Its bias noises σ_b (rad/s², m/s³)
    add (σ_b Δt)² per prediction: a random walk K = σ_b √Δt. The magnetometer's Gauss are
    100 µT.
    """
    value = {name: float(parameters.get(name, default)) for name, default in PX4_DEFAULTS.items()}
    root = math.sqrt(value["EKF2_PREDICT_US"] * 1e-6)
    imu = EskfNoise(
        accel_density=value["EKF2_ACC_NOISE"] * root,
        gyro_density=value["EKF2_GYR_NOISE"] * root,
        accel_bias_walk=value["EKF2_ACC_B_NOISE"] * root,
        gyro_bias_walk=value["EKF2_GYR_B_NOISE"] * root,
    )
    return ReplayNoise(
        imu=imu, gps_position=value["EKF2_GPS_P_NOISE"], gps_velocity=value["EKF2_GPS_V_NOISE"],
        barometer=value["EKF2_BARO_NOISE"], magnetometer=100.0 * value["EKF2_MAG_NOISE"],
    )  # fmt: skip


@dataclass(frozen=True)
class EstimateReplay:
    """The replay's estimate and its comparison with the autopilot's, per IMU sample."""

    t: np.ndarray  #: (n,) s from the log's start
    estimate: np.ndarray  #: (n, 16) the ESKF's nominal state (eskf.P_AT ...)
    autopilot_quaternion: np.ndarray  #: (n, 4) the autopilot's attitude, quadsim's frames
    attitude_error: np.ndarray  #: (n,) deg, NaN where the autopilot's attitude is missing
    position_error: np.ndarray  #: (n, 3) m, quadsim's frames
    #: (n,) bool: the autopilot's altitude at least AIRBORNE_HEIGHT above its start
    airborne: np.ndarray
    noise: ReplayNoise

    def summary(self) -> dict:
        """Over the airborne samples: the attitude error's median, RMS and maximum (deg), the
        position error's RMS per axis (m), the samples counted."""
        attitude = self.attitude_error[self.airborne]
        attitude = attitude[np.isfinite(attitude)]
        position = self.position_error[self.airborne]
        position = position[np.all(np.isfinite(position), axis=1)]
        return {
            "samples": int(attitude.size),
            "attitude_error_median": float(np.median(attitude)),
            "attitude_error_rms": float(np.sqrt(np.mean(attitude**2))),
            "attitude_error_max": float(attitude.max()),
            "position_error_rms": [float(v) for v in np.sqrt(np.mean(position**2, axis=0))],
        }


def _aligned(t_imu: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """An aiding sensor's samples on the IMU's rows: each at the first IMU sample at or after
    its time (the filter corrects there), NaN rows elsewhere."""
    values = np.asarray(values, dtype=float)
    rows = np.full((t_imu.size, *values.shape[1:]), np.nan)
    at = np.searchsorted(t_imu, t, side="left")
    kept = at < t_imu.size
    rows[at[kept]] = values[kept]
    return rows


def replay_eskf(log: ulog.FlightLog) -> EstimateReplay:
    """Run quadsim's ESKF over ``log``'s readings (module docstring).

    Raises
    ------
    ValueError
        If the log lacks the IMU, the attitude, the local position or the GPS.
    """
    needed = ("accelerometer", "gyroscope", "attitude", "position", "velocity", "gps")
    lacking = [name for name in needed if name not in log.series]
    if lacking:
        raise ValueError(f"{log.path}: replaying the ESKF needs {', '.join(lacking)}, "
                         "which the log lacks")  # fmt: skip
    series = log.series
    accel, gyro = series["accelerometer"], series["gyroscope"]
    fixes = series["gps"]
    local = local_fixes(fixes.values)
    start = max(accel.t[0], fixes.t[first_fix(fixes.values)])
    keep = accel.t >= start
    t = accel.t[keep]
    dt = median_period(t)
    gyro_values = resample(gyro.t, gyro.values, t, GAP_PERIODS * median_period(gyro.t))

    def at_imu(name: str) -> np.ndarray:
        s = series[name]
        gap = GAP_PERIODS * median_period(s.t)
        if name == "attitude":
            return resample_attitude(s.t, s.values, t, gap)
        return resample(s.t, s.values, t, gap)

    q_autopilot, p_autopilot = at_imu("attitude"), at_imu("position")
    v_autopilot = at_imu("velocity")
    noise = noise_from_parameters(log.parameters)
    field = np.full((t.size, 3), np.nan)
    reference = np.zeros(3)
    if "magnetometer" in series:
        mag = series["magnetometer"]
        field = _aligned(t, mag.t, mag.values)
        both = np.all(np.isfinite(field), axis=1) & np.all(np.isfinite(q_autopilot), axis=1)
        R = np.moveaxis(np.array(quaternion_to_rotation.py_func(*q_autopilot[both].T)), -1, 0)
        # The Earth's field the autopilot's attitude and the magnetometer agree on, on average.
        reference = np.mean(np.einsum("nij,nj->ni", R, field[both]), axis=0)
    altitude = np.full(t.size, np.nan)
    if "barometer" in series:
        baro = series["barometer"]
        heights = baro.values[:, 0] - np.interp(start, baro.t, baro.values[:, 0])
        altitude = _aligned(t, baro.t, heights)
    gps_velocity = np.full((t.size, 3), np.nan)
    if "gps_velocity" in series:
        gps_velocity = _aligned(t, series["gps_velocity"].t, series["gps_velocity"].values)
    aiding = Aiding(
        position=_aligned(t, fixes.t, local), position_std=noise.gps_position,
        velocity=gps_velocity, velocity_std=noise.gps_velocity,
        altitude=altitude, altitude_std=noise.barometer,
        field=field, field_reference=reference, field_std=noise.magnetometer,
    )  # fmt: skip
    nominal, P, work = eskf_arrays()
    nominal[P_AT : P_AT + 3] = [np.interp(start, fixes.t, local[:, i]) for i in range(3)]
    nominal[V_AT : V_AT + 3] = v_autopilot[0]
    nominal[Q_AT : Q_AT + 4] = q_autopilot[0]
    nominal[BA_AT : BA_AT + 3] = 0.0
    nominal[BG_AT : BG_AT + 3] = 0.0
    P[:] = np.diag(np.repeat(np.square(INITIAL_STD), 3))
    estimates = np.empty((t.size, nominal.size))
    covariances = np.empty((t.size, *P.shape))
    eskf_replay(nominal, P, work, accel.values[keep], gyro_values, dt, noise.imu, GRAVITY,
                aiding, estimates, covariances)  # fmt: skip
    q = estimates[:, Q_AT : Q_AT + 4]
    # The origins agree at the start: both estimates' displacements from there.
    moved = estimates[:, P_AT : P_AT + 3] - estimates[0, P_AT : P_AT + 3]
    return EstimateReplay(
        t=t, estimate=estimates, autopilot_quaternion=q_autopilot,
        attitude_error=frames.rotation_angle(q, q_autopilot),
        position_error=moved - (p_autopilot - p_autopilot[0]),
        airborne=p_autopilot[:, 2] - p_autopilot[0, 2] >= AIRBORNE_HEIGHT, noise=noise,
    )  # fmt: skip
