"""Attitude and navigation estimators, compiled, in place on caller-owned arrays.

- :mod:`~quadsim.control.estimation.mahony`: Mahony's complementary attitude filter;
- :mod:`~quadsim.control.estimation.mekf`: the multiplicative EKF of attitude and gyroscope
  bias;
- :mod:`~quadsim.control.estimation.eskf`: the error-state EKF of position, velocity,
  attitude and IMU biases (Solà 2017);
- :mod:`~quadsim.control.estimation.kalman`: their shared Joseph-form correction;
- :mod:`~quadsim.control.estimation.parameters`: the gains and noise records (SI, checked);
- :mod:`~quadsim.control.estimation.config`: the ``[estimator]`` record (what the controllers
  fly on) and the block the flight loop reads.

Equations, conventions and sources: docs/estimation.md. The consistency checks (NEES and its
chi-square band) are :mod:`quadsim.analysis.consistency`.
"""

from quadsim.control.estimation.eskf import (
    eskf_arrays,
    eskf_correct_altitude,
    eskf_correct_attitude,
    eskf_correct_magnetometer,
    eskf_correct_position,
    eskf_correct_position_axis,
    eskf_correct_velocity,
    eskf_predict,
)
from quadsim.control.estimation.mahony import mahony_update, mahony_update_field
from quadsim.control.estimation.mekf import (
    mekf_arrays,
    mekf_correct_gravity,
    mekf_correct_magnetometer,
    mekf_predict,
)
from quadsim.control.estimation.parameters import EskfNoise, MahonyGains, MekfNoise

__all__ = [
    "EskfNoise",
    "MahonyGains",
    "MekfNoise",
    "eskf_arrays",
    "eskf_correct_altitude",
    "eskf_correct_attitude",
    "eskf_correct_magnetometer",
    "eskf_correct_position",
    "eskf_correct_position_axis",
    "eskf_correct_velocity",
    "eskf_predict",
    "mahony_update",
    "mahony_update_field",
    "mekf_arrays",
    "mekf_correct_gravity",
    "mekf_correct_magnetometer",
    "mekf_predict",
]
