"""The environments' observations, rewards and terminations, compiled: :func:`observe_fleet`.

One parallel loop over the vehicles after each step, writing into the
caller's arrays: no Python per vehicle.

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

import math

import numpy as np
from numba import njit, prange

from quadsim._jit import layout
from quadsim.control.estimation import mekf
from quadsim.control.estimation.eskf import NOMINAL_SIZE, P_AT, Q_AT, V_AT
from quadsim.engine.env_onboard import OBSERVATIONS
from quadsim.physics.dynamics import quaternion_from_euler, quaternion_to_rotation
from quadsim.physics.sensors import L_ACCEL, L_GYRO

#: Observation entries before the attitude, and after it.
N_BEFORE_ATTITUDE = 6
N_AFTER_ATTITUDE = 7
#: Bounds of the observation's position error (m), velocity error (m/s) and body rates
#: (rad/s): a vehicle beyond them is terminated (the tasks' boxes are within 6 m).
MAX_DISTANCE = 10.0
MAX_SPEED = 20.0
MAX_SPIN = 50.0
#: Bound of the observed specific force (m/s², about 10 g), per axis.
MAX_SPECIFIC_FORCE = 100.0
#: Attitude entries of each observation kind.
ATTITUDE_SIZES = {"matrix": 9, "quaternion": 4}
#: Entries of the onboard sensors' observation ("imu").
N_IMU_OBSERVATION = 13
_IMU, _ESTIMATE = OBSERVATIONS["imu"], OBSERVATIONS["estimate"]


@njit(cache=True, inline="always")
def _attitude(x, euler):
    """The quaternion body -> Earth and the body rates of a plant state row."""
    if euler:
        q = quaternion_from_euler(x[layout.PHI], x[layout.THETA], x[layout.PSI])
        return q, (x[layout.P], x[layout.Q], x[layout.R])
    q = (x[layout.QP_QW], x[layout.QP_QX], x[layout.QP_QY], x[layout.QP_QZ])
    return q, (x[layout.QP_P], x[layout.QP_Q], x[layout.QP_R])


@njit(cache=True, inline="always")
def _clipped(value, bound):
    return min(max(value, -bound), bound)


@njit(cache=True, inline="always")
def _observe_imu(obs, v, readings, position, target, previous_action):
    """Vehicle v's observation of its onboard sensors (the module docstring's layout)."""
    for i in range(3):
        obs[v, i] = _clipped(position[v, i] - target[v, i], MAX_DISTANCE)
        obs[v, 3 + i] = _clipped(readings[v, 0, L_ACCEL + i], MAX_SPECIFIC_FORCE)
        obs[v, 6 + i] = _clipped(readings[v, 0, L_GYRO + i], MAX_SPIN)
    for i in range(4):
        obs[v, 9 + i] = previous_action[v, i]


@njit(cache=True, parallel=True, error_model="numpy")
def observe_fleet(x, euler, matrix, observing, readings, position, nominal, flown, target,
                  target_velocity, previous_action, status, box_low, box_high, scales, obs,
                  reward, terminated):  # fmt: skip
    """Observations, rewards and terminations of every vehicle (see the module docstring).

    Parameters
    ----------
    x : numpy.ndarray
        (N, 16 or 17) plant states.
    euler, matrix : bool
        The Euler-angle body (else quaternion); observe the rotation matrix (else
        the quaternion).
    observing : int
        What is observed: a code of :data:`quadsim.engine.env_onboard.OBSERVATIONS`.
    readings, position, nominal, flown : numpy.ndarray
        The fields of the vehicles' :class:`quadsim.engine.env_onboard.Onboard` they are
        observed from (its ``readings``, ``position``, ``nominal`` and ``flown_on``; read
        observing the sensors): arrays, not the bundle, which a call would type field by
        field.
    target, target_velocity : numpy.ndarray
        (N, 3) where each vehicle should be (m) and how fast it should move (m/s).
    previous_action : numpy.ndarray
        (N, 4) the action just applied.
    status : numpy.ndarray
        (N,) int64 layout.STATUS_*.
    box_low, box_high : numpy.ndarray
        (3,) the box the vehicles must stay in (m).
    scales : numpy.ndarray
        (3,) s_p (m), s_v (m/s), s_w (rad/s) of the reward.
    obs, reward, terminated : numpy.ndarray
        (N, size) float32, (N,) float64 and (N,) bool, written.
    """
    for v in prange(x.shape[0]):
        row = x[v]
        q, rates = _attitude(row, euler)
        ep = (row[0] - target[v, 0], row[1] - target[v, 1], row[2] - target[v, 2])
        ev = (row[3] - target_velocity[v, 0], row[4] - target_velocity[v, 1],
              row[5] - target_velocity[v, 2])  # fmt: skip
        # The flags are combined with | and &, not or and and: without a branch per
        # entry the loop took 0.9 of the time (at 4096 vehicles).
        fast = False
        for i in range(3):
            fast |= (abs(ep[i]) > MAX_DISTANCE) | (abs(ev[i]) > MAX_SPEED)
            fast |= abs(rates[i]) > MAX_SPIN
        if observing == _IMU:
            _observe_imu(obs, v, readings, position, target, previous_action)
        else:
            # The truth's quaternion is observed only: the estimate's may take its place.
            seen_p, seen_v, seen_rates = ep, ev, rates
            if observing == _ESTIMATE and nominal.shape[1] != NOMINAL_SIZE:
                # An attitude filter's (mekf.Q_AT ...): its attitude and rates, the true
                # position and velocity, which it does not estimate.
                q = (nominal[v, mekf.Q_AT], nominal[v, mekf.Q_AT + 1], nominal[v, mekf.Q_AT + 2],
                     nominal[v, mekf.Q_AT + 3])  # fmt: skip
                seen_rates = (flown[v, layout.P], flown[v, layout.Q], flown[v, layout.R])
            elif observing == _ESTIMATE:
                seen_p = (nominal[v, P_AT] - target[v, 0], nominal[v, P_AT + 1] - target[v, 1],
                          nominal[v, P_AT + 2] - target[v, 2])  # fmt: skip
                seen_v = (nominal[v, V_AT] - target_velocity[v, 0],
                          nominal[v, V_AT + 1] - target_velocity[v, 1],
                          nominal[v, V_AT + 2] - target_velocity[v, 2])  # fmt: skip
                q = (nominal[v, Q_AT], nominal[v, Q_AT + 1], nominal[v, Q_AT + 2],
                     nominal[v, Q_AT + 3])  # fmt: skip
                seen_rates = (flown[v, layout.P], flown[v, layout.Q], flown[v, layout.R])
            for i in range(3):
                obs[v, i] = _clipped(seen_p[i], MAX_DISTANCE)
                obs[v, 3 + i] = _clipped(seen_v[i], MAX_SPEED)
            j = N_BEFORE_ATTITUDE
            if matrix:
                rotation = quaternion_to_rotation(q[0], q[1], q[2], q[3])
                for r in range(3):
                    for c in range(3):
                        obs[v, j] = rotation[r][c]
                        j += 1
            else:
                for i in range(4):
                    obs[v, j + i] = q[i]
                j += 4
            for i in range(3):
                obs[v, j + i] = _clipped(seen_rates[i], MAX_SPIN)
            for i in range(4):
                obs[v, j + 3 + i] = previous_action[v, i]
        outside = False
        finite = True
        for i in range(3):
            outside |= (row[i] < box_low[i]) | (row[i] > box_high[i])
        for i in range(x.shape[1]):
            finite &= math.isfinite(row[i])
        done = (status[v] != layout.STATUS_OK) | outside | fast | (not finite)
        terminated[v] = done
        distance = math.sqrt(ep[0] ** 2 + ep[1] ** 2 + ep[2] ** 2)
        speed = math.sqrt(ev[0] ** 2 + ev[1] ** 2 + ev[2] ** 2)
        spin = math.sqrt(rates[0] ** 2 + rates[1] ** 2 + rates[2] ** 2)
        cost = distance / scales[0] + speed / scales[1] + spin / scales[2]
        reward[v] = 0.0 if done else math.exp(-cost)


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
