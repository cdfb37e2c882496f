"""quadsim's ESKF replayed on a log's own readings, against the autopilot's estimate
(docs/flight-logs.md, "The estimator on a log's readings").

The autopilot (PX4's EKF2) and quadsim's ESKF are independent implementations fed the same
IMU, GPS, barometer and magnetometer samples with the same tuning: where both are right they
agree to a fraction of a degree; a frame, a unit or a time turned wrong in the import or the
replay would part them by degrees.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadsim.logs.estimate_replay import noise_from_parameters, replay_eskf
from quadsim.logs.ulog import read_ulog

DATA = Path(__file__).parent / "data" / "ulog"


def test_the_autopilots_tuning_as_densities_by_hand():
    noise = noise_from_parameters({"EKF2_GYR_NOISE": 0.02, "EKF2_PREDICT_US": 4000,
                                   "EKF2_MAG_NOISE": 0.04})  # fmt: skip
    # σ (rad/s) over the prediction's 4 ms: N = σ √Δt.
    assert noise.imu.gyro_density == pytest.approx(0.02 * math.sqrt(0.004))
    # Absent: PX4's defaults (EKF2_ACC_NOISE 0.35 m/s², EKF2_ACC_B_NOISE 0.003 m/s³).
    assert noise.imu.accel_density == pytest.approx(0.35 * math.sqrt(0.004))
    assert noise.imu.accel_bias_walk == pytest.approx(0.003 * math.sqrt(0.004))
    assert noise.magnetometer == pytest.approx(4.0)  # 0.04 Gauss in µT
    assert noise.gps_position == 0.5 and noise.barometer == 3.5


def test_the_eskf_on_the_logs_readings_agrees_with_the_autopilots_estimate():
    replay = replay_eskf(read_ulog(DATA / "sample_px4_events.ulg"))
    summary = replay.summary()
    assert summary["samples"] > 1000  # airborne at 250 Hz
    assert summary["attitude_error_median"] < 0.3, summary
    assert summary["attitude_error_max"] < 1.0, summary
    assert max(summary["position_error_rms"]) < 0.15, summary
    # Over the whole log too, on the ground as in the air.
    assert np.nanmedian(replay.attitude_error) < 0.3
    # The replay estimated something: its gyroscope bias moved from zero.
    assert np.abs(replay.estimate[-1, 13:16]).max() > 1e-5


def test_a_log_without_gps_is_refused_naming_it():
    with pytest.raises(ValueError, match="needs gps"):
        replay_eskf(read_ulog(DATA / "sample_appended_multiple.ulg"))
