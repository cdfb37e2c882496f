"""The environments' observations, rewards and terminations: what they are.

They are computed in compiled code, into the caller's arrays with no Python per vehicle,
by :func:`quadsim.engine.env_observe.observe_vehicle`: within the step for each block of
vehicles after its plant steps, and by :func:`~quadsim.engine.env_observe.observe_fleet`
after a reset or a restart.

Observation of a vehicle (float32) of the truth (``observation="truth"``) and of the
ESKF's estimate (``"estimate"``, the same entries of the estimated state), in this order:

* position error p - p_target (m, Earth frame, z up), 3;
* velocity error v - v_target (m/s, Earth frame), 3;
* attitude: the rotation matrix body -> Earth row by row (9) or the unit
  quaternion body -> Earth, scalar first (4);
* body rates p, q, r (rad/s), 3 (estimated: the gyroscope less its estimated bias);
* the previous action (normalised, [-1, 1]), 4.

Of the onboard sensors (``"imu"``), :data:`N_IMU_OBSERVATION` entries:

* the position fix's error p_fix - p_target (m, Earth frame; GPS if fitted, else motion
  capture, held between fixes and over dropouts; the start's position until the first
  fix, and throughout without a position sensor), 3;
* the accelerometer's specific force (m/s², body frame; +g up at rest), 3;
* the gyroscope's rates (rad/s, body frame), 3;
* the previous action, 4.

An estimated or sensed entry beyond its bound is clipped into the observation space.

Reward: ``exp(-(|e_p| / s_p + |e_v| / s_v + |omega| / s_w))``, in (0, 1], 1
exactly at the target at rest and level in rate; 0 on the step that ends in a
termination.

Reward and termination are the truth's whatever is observed. Terminated: the vehicle
stopped (touchdown, landed or crashed; a non-finite state; gimbal lock of the
Euler-angle body), left the box, or moved or spun faster than the observation's bounds
(:data:`MAX_SPEED`, :data:`MAX_SPIN`): the observation of that last step is clipped to
its space.
"""

from __future__ import annotations

import numpy as np

# The observation's bounds and sizes, which the compiled observation (one implementation,
# in the engine, where the step calls it) uses.
from quadsim.engine.env_observe import (
    MAX_DISTANCE,
    MAX_SPECIFIC_FORCE,
    MAX_SPEED,
    MAX_SPIN,
    N_AFTER_ATTITUDE,
    N_BEFORE_ATTITUDE,
    N_IMU_OBSERVATION,
)

#: Attitude entries of each observation kind.
ATTITUDE_SIZES = {"matrix": 9, "quaternion": 4}


def observation_bounds(attitude: str, observation: str = "truth") -> np.ndarray:
    """The upper bounds of an observation's entries (the lower ones are their negatives)."""
    if observation == "imu":
        return np.array([MAX_DISTANCE] * 3 + [MAX_SPECIFIC_FORCE] * 3 + [MAX_SPIN] * 3
                        + [1.0] * 4, dtype=np.float32)  # fmt: skip
    attitude_size = ATTITUDE_SIZES[attitude]
    return np.array([MAX_DISTANCE] * 3 + [MAX_SPEED] * 3 + [1.0] * attitude_size
                    + [MAX_SPIN] * 3 + [1.0] * 4, dtype=np.float32)  # fmt: skip


def observation_size(attitude: str, observation: str = "truth") -> int:
    """Entries of an observation with ``attitude`` "matrix" or "quaternion" of
    ``observation`` (the IMU's has no attitude)."""
    if observation == "imu":
        return N_IMU_OBSERVATION
    return N_BEFORE_ATTITUDE + ATTITUDE_SIZES[attitude] + N_AFTER_ATTITUDE


def empty_outputs(size: int, attitude: str, observation: str = "truth"):
    """(obs, reward, terminated) arrays for ``size`` vehicles."""
    return (
        np.zeros((size, observation_size(attitude, observation)), dtype=np.float32),
        np.zeros(size),
        np.zeros(size, dtype=bool),
    )
