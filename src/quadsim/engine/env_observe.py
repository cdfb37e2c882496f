"""The environments' observation, reward and termination of a vehicle, compiled.

What is observed, and how the reward and the terminations are defined, is documented
with the environments (:mod:`quadsim.envs.observe`, docs/rl.md). This module holds the
one implementation of it, :func:`observe_vehicle` and :func:`rewards` (the reward's
exponential in a loop of its own), for both of its callers: the step
(:func:`quadsim.engine.env_kernel.step_envs` observes each thread's part of the vehicles
right after their plant steps, and ends their episodes' step, :func:`end_step`: a step is
one compiled call fewer) and :func:`observe_fleet`, one parallel pass over every vehicle
after a reset or a restart.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from quadsim._jit import layout
from quadsim._jit.exponential import exp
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
#: Entries of the onboard sensors' observation ("imu").
N_IMU_OBSERVATION = 13
_IMU, _ESTIMATE = OBSERVATIONS["imu"], OBSERVATIONS["estimate"]


class Seen(NamedTuple):
    """What the vehicles observe and where their observations go: the arrays of
    :func:`observe_vehicle`, which the step reads when ``on``."""

    on: bool  #: the step observes (False: a fleet no environment observes)
    euler: bool  #: the Euler-angle body (else quaternion)
    matrix: bool  #: observe the rotation matrix (else the quaternion)
    observing: int  #: a code of quadsim.engine.env_onboard.OBSERVATIONS
    #: the fields of the vehicles' quadsim.engine.env_onboard.Onboard observed from (its
    #: readings, position, nominal and flown_on; read observing the sensors)
    readings: np.ndarray
    position: np.ndarray
    nominal: np.ndarray
    flown: np.ndarray
    #: (samples, layout.N_REFERENCE) the task's reference trajectory, whose row at each
    #: vehicle's sample is its target; (0, N_REFERENCE): the targets are the caller's
    reference: np.ndarray
    target: np.ndarray  #: (N, 3) where each vehicle should be (m)
    target_velocity: np.ndarray  #: (N, 3) how fast it should move (m/s)
    previous_action: np.ndarray  #: (N, 4) the action just applied (normalised)
    box_low: np.ndarray  #: (3,) the box the vehicles must stay in (m)
    box_high: np.ndarray
    scales: np.ndarray  #: (3,) s_p (m), s_v (m/s), s_w (rad/s) of the reward
    obs: np.ndarray  #: (N, size) float32, written
    reward: np.ndarray  #: (N,) float64, written
    terminated: np.ndarray  #: (N,) bool, written
    truncated: np.ndarray  #: (N,) bool, written by the step (:func:`end_step`)
    steps: np.ndarray  #: (N,) int64 steps since each vehicle's reset, advanced by the step
    max_steps: int  #: the steps of an episode: it is truncated at the last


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
    """Vehicle v's observation of its onboard sensors (quadsim.envs.observe's layout)."""
    for i in range(3):
        obs[v, i] = _clipped(position[v, i] - target[v, i], MAX_DISTANCE)
        obs[v, 3 + i] = _clipped(readings[v, 0, L_ACCEL + i], MAX_SPECIFIC_FORCE)
        obs[v, 6 + i] = _clipped(readings[v, 0, L_GYRO + i], MAX_SPIN)
    for i in range(4):
        obs[v, 9 + i] = previous_action[v, i]


@njit(cache=True, inline="always")
def reference_target(v, sample, reference, target, target_velocity):
    """Vehicle v's target at its sample: the reference's row there (its last past the end);
    with no reference (no rows) the target stays as it is."""
    if reference.shape[0] > 0:
        k = min(sample[v], reference.shape[0] - 1)
        for i in range(3):
            target[v, i] = reference[k, layout.REF_POSITION + i]
            target_velocity[v, i] = reference[k, layout.REF_VELOCITY + i]


@njit(cache=True)
def reference_targets(sample, reference, target, target_velocity):
    """:func:`reference_target` of every vehicle."""
    for v in range(sample.shape[0]):
        reference_target(v, sample, reference, target, target_velocity)


@njit(cache=True, inline="always")
def observe_vehicle(v, x, euler, matrix, observing, readings, position, nominal, flown, target,
                    target_velocity, previous_action, status, box_low, box_high, scales, obs,
                    reward, terminated):  # fmt: skip
    """Vehicle v's observation, cost and termination (the layout and the definitions of
    :mod:`quadsim.envs.observe`), written into ``obs``, ``reward`` and ``terminated``: the
    cost, which :func:`rewards` then turns into the reward.

    Parameters
    ----------
    v : int
        The vehicle.
    x : numpy.ndarray
        (N, 16 or 17) plant states.
    euler, matrix, observing, readings, position, nominal, flown, target, target_velocity,
    previous_action, box_low, box_high, scales, obs, reward, terminated
        As :class:`Seen` holds them.
    status : numpy.ndarray
        (N,) int64 layout.STATUS_*.
    """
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
    # The cost, which rewards() turns into the reward in a loop of its own.
    reward[v] = cost


@njit(cache=True, inline="always")
def rewards(lo, hi, reward, terminated):
    """The rewards of vehicles lo .. hi - 1 from the costs :func:`observe_vehicle` left in
    ``reward``: exp(-cost), 0 for a terminated vehicle.

    A loop of its own, so that LLVM computes several exponentials per vector instruction
    (:func:`quadsim._jit.exponential.exp`): in the loop of the observation, one vehicle at a
    time, the C library's exp took a tenth of the fleet's step at 4096 vehicles, and the same
    arithmetic inlined there as long (benchmarks/ab_env_kernel.py --observe).
    """
    for v in range(lo, hi):
        # Taken for every vehicle, then chosen: with the exponential under the condition the
        # loop did not vectorise.
        value = exp(-reward[v])
        reward[v] = 0.0 if terminated[v] else value


@njit(cache=True)
def start_episodes(rows, start_actions, steps, waypoint, action):
    """The episodes' bookkeeping of vehicles ``rows`` at their start: step 0, the first
    waypoint, and their start action (``start_actions[v]``, normalised:
    ``Fleet.start_actions``) as their last action. One compiled call where numpy's took
    four (a start of a few vehicles at most steps of training)."""
    for i in range(rows.size):
        v = rows[i]
        steps[v] = 0
        waypoint[v] = 0
        for c in range(4):
            action[v, c] = start_actions[v, c]


@njit(cache=True, inline="always")
def end_step(v, held, steps, max_steps, reward, terminated, truncated):
    """Vehicle v's episode after a step that observed it: one step longer, truncated at
    ``max_steps`` unless terminated; a vehicle ``held`` (it started a new episode instead,
    Gymnasium's next-step autoreset) at step 0, with reward 0 and neither flag."""
    if held[v]:
        steps[v] = 0
        reward[v] = 0.0
        terminated[v] = False
        truncated[v] = False
    else:
        steps[v] += 1
        truncated[v] = (steps[v] >= max_steps) & (not terminated[v])


@njit(cache=True, parallel=True, error_model="numpy")
def observe_fleet(x, euler, matrix, observing, readings, position, nominal, flown, target,
                  target_velocity, previous_action, status, box_low, box_high, scales, obs,
                  reward, terminated):  # fmt: skip
    """:func:`observe_vehicle` of every vehicle, in parallel (after a reset or a restart).

    The arguments are :class:`Seen`'s fields as arrays, not the bundle, which a call would
    type field by field; ``status`` as :func:`observe_vehicle` takes it.
    """
    for v in prange(x.shape[0]):
        observe_vehicle(v, x, euler, matrix, observing, readings, position, nominal, flown,
                        target, target_velocity, previous_action, status, box_low, box_high,
                        scales, obs, reward, terminated)  # fmt: skip
    rewards(0, x.shape[0], reward, terminated)


def unobserved() -> Seen:
    """The :class:`Seen` of a fleet that no environment observes: the step observes
    nothing (arrays of no vehicle, of the types an environment's have, so that the
    step compiles once for both)."""
    none2, none3 = np.zeros((0, 0)), np.zeros((0, 0, 0))
    return Seen(
        on=False, euler=False, matrix=False, observing=0, readings=none3, position=none2,
        nominal=none2, flown=none2, reference=np.zeros((0, layout.N_REFERENCE)), target=none2,
        target_velocity=none2, previous_action=none2, box_low=np.zeros(3), box_high=np.zeros(3),
        scales=np.ones(3), obs=np.zeros((0, 0), dtype=np.float32), reward=np.zeros(0),
        terminated=np.zeros(0, dtype=bool), truncated=np.zeros(0, dtype=bool),
        steps=np.zeros(0, dtype=np.int64), max_steps=0,
    )  # fmt: skip
