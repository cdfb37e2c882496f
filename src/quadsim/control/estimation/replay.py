"""An ESKF run over recorded samples: the IMU at every step, the aiding sensors where they sampled.

For tests, figures and logs: the flight loop calls the filter's functions itself. A record
is aligned on the IMU's samples; each aiding sensor's array has one row per IMU sample,
NaN where that sensor gave nothing (its rate is lower, a dropout). Row k of an aiding array
is a measurement at t_k = k Δt, applied after the prediction to t_k with the IMU sample
k - 1, in the order position, velocity, altitude, magnetometer.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from quadsim.control.estimation.eskf import (
    eskf_correct_altitude,
    eskf_correct_magnetometer,
    eskf_correct_position,
    eskf_correct_velocity,
    eskf_predict,
)


class Aiding(NamedTuple):
    """The aiding sensors' records, one row per IMU sample, NaN rows where absent.

    Attributes
    ----------
    position : ndarray, shape (n, 3)
        Position fixes, Earth frame (m).
    position_std : float
        Their standard deviation per component (m).
    velocity : ndarray, shape (n, 3)
        Velocity fixes, Earth frame (m/s).
    velocity_std : float
        Their standard deviation per component (m/s).
    altitude : ndarray, shape (n,)
        Barometric altitude z (m).
    altitude_std : float
        Its standard deviation (m).
    field : ndarray, shape (n, 3)
        Magnetometer samples, body frame (the unit of ``field_reference``).
    field_reference : ndarray, shape (3,)
        The Earth's field, Earth frame.
    field_std : float
        The magnetometer's standard deviation per component.
    """

    position: np.ndarray
    position_std: float
    velocity: np.ndarray
    velocity_std: float
    altitude: np.ndarray
    altitude_std: float
    field: np.ndarray
    field_reference: np.ndarray
    field_std: float


def no_aiding(n: int) -> Aiding:
    """An :class:`Aiding` of ``n`` rows with every sensor absent (NaN), standard deviations 1."""
    nan3 = np.full((n, 3), np.nan)
    return Aiding(
        position=nan3, position_std=1.0, velocity=nan3, velocity_std=1.0,
        altitude=np.full(n, np.nan), altitude_std=1.0,
        field=nan3, field_reference=np.zeros(3), field_std=1.0,
    )  # fmt: skip


@njit(cache=True)
def eskf_replay(nominal, P, work, accel, gyro, dt, noise, g, aiding, estimates, covariances):
    """Run the ESKF over a record, writing the estimate and covariance at each sample.

    Parameters
    ----------
    nominal, P, work : ndarray
        The filter's arrays (:func:`quadsim.control.estimation.eskf.eskf_arrays`), holding
        the estimate at t_0; overwritten (they end at the last sample).
    accel, gyro : ndarray, shape (n, 3)
        IMU samples (m/s², rad/s, body), sample k held over [t_k, t_k+1).
    dt : float
        IMU period (s).
    noise : EskfNoise
        The IMU's noise (SI).
    g : float
        Gravitational acceleration (m/s²).
    aiding : Aiding
        The aiding sensors' records (n rows each).
    estimates : ndarray, shape (n, 16)
        Written: the nominal state after the corrections at each t_k.
    covariances : ndarray, shape (n, 15, 15)
        Written: P at each t_k.
    """
    n = accel.shape[0]
    for k in range(n):
        if k > 0:
            eskf_predict(nominal, P, work, accel[k - 1], gyro[k - 1], dt, noise, g)
        if not math.isnan(aiding.position[k, 0]):
            eskf_correct_position(nominal, P, work, aiding.position[k], aiding.position_std)
        if not math.isnan(aiding.velocity[k, 0]):
            eskf_correct_velocity(nominal, P, work, aiding.velocity[k], aiding.velocity_std)
        if not math.isnan(aiding.altitude[k]):
            eskf_correct_altitude(nominal, P, work, aiding.altitude[k], aiding.altitude_std)
        if not math.isnan(aiding.field[k, 0]):
            eskf_correct_magnetometer(
                nominal, P, work, aiding.field[k], aiding.field_reference, aiding.field_std
            )
        estimates[k] = nominal
        covariances[k] = P
