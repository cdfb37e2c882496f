"""The estimators' parameter records: named tuples of floats in SI units, checked on construction.

numba passes a named tuple to compiled code as a struct of floats read by field name, so a
flight loop keeps one record per vehicle and the compiled filters read ``noise.gyro_density``
rather than a slot of a positional list. Each record refuses a negative, infinite or NaN
value with one ``ValueError`` naming the field.

Noise densities are the datasheet's (two-sided) white-noise densities N; the filters turn
them into the variance of one sample of period Δt as N² / Δt, or, for a quantity integrated
over the period, N² Δt (docs/estimation.md, "Noise parameters").
"""

from __future__ import annotations

from collections import namedtuple

from quadsim._util.validation import require_float


def _checked(cls, values):
    """``values`` (field name to value) as floats, each finite and >= 0, or ``ValueError``."""
    return {
        name: require_float(f"{cls.__name__}.{name}", value, nonnegative=True)
        for name, value in values.items()
    }


class MahonyGains(namedtuple("MahonyGains", ["kp", "ki"])):
    """Gains of the Mahony filter (Mahony, Hamel and Pflimlin 2008, eq. (32)).

    Parameters
    ----------
    kp : float
        Proportional gain k_P on the attitude error (1/s).
    ki : float
        Integral gain k_I of the gyroscope bias estimate (1/s²).
    """

    __slots__ = ()

    def __new__(cls, kp: float, ki: float):
        return super().__new__(cls, **_checked(cls, {"kp": kp, "ki": ki}))


class MekfNoise(namedtuple("MekfNoise", ["gyro_density", "gyro_bias_walk"])):
    """Process noise of the multiplicative EKF (Markley 2003; Solà 2017 §5.4).

    Parameters
    ----------
    gyro_density : float
        White-noise density of the gyroscope, N_g ((rad/s)/√Hz = rad/√s).
    gyro_bias_walk : float
        Rate random walk of the gyroscope bias, K_g ((rad/s)·/√s = rad/s^(3/2)).
    """

    __slots__ = ()

    def __new__(cls, gyro_density: float, gyro_bias_walk: float):
        fields = {"gyro_density": gyro_density, "gyro_bias_walk": gyro_bias_walk}
        return super().__new__(cls, **_checked(cls, fields))


class EskfNoise(
    namedtuple("EskfNoise", ["accel_density", "gyro_density", "accel_bias_walk", "gyro_bias_walk"])
):
    """Process noise of the error-state EKF, from the IMU's datasheet (Solà 2017 §5.4.3).

    Parameters
    ----------
    accel_density : float
        White-noise density of the accelerometer, N_a ((m/s²)/√Hz = m/s^(3/2)).
    gyro_density : float
        White-noise density of the gyroscope, N_g ((rad/s)/√Hz = rad/√s).
    accel_bias_walk : float
        Random walk of the accelerometer bias, K_a ((m/s²)/√s = m/s^(5/2)).
    gyro_bias_walk : float
        Random walk of the gyroscope bias, K_g ((rad/s)/√s = rad/s^(3/2)).
    """

    __slots__ = ()

    def __new__(
        cls,
        accel_density: float,
        gyro_density: float,
        accel_bias_walk: float,
        gyro_bias_walk: float,
    ):
        fields = {
            "accel_density": accel_density,
            "gyro_density": gyro_density,
            "accel_bias_walk": accel_bias_walk,
            "gyro_bias_walk": gyro_bias_walk,
        }
        return super().__new__(cls, **_checked(cls, fields))
