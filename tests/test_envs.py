"""The Gymnasium environments (quadsim.envs): compliance, seeding, the vector env, physics."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadsim.envs
from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv
from quadsim.sim.fleet import ACTION_MODES, Fleet
from scenario_helpers import run_of, scenario_data

TASKS = ("Hover", "Waypoints", "Track")


def vector_env(task: str = "Hover", num_envs: int = 8, **keywords):
    return gymnasium.make_vec(
        f"quadsim/{task}-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
        **keywords,
    )  # fmt: skip


@pytest.mark.parametrize("mode", sorted(ACTION_MODES))
@pytest.mark.parametrize("task", TASKS)
def test_check_env_passes_without_a_warning(task, mode):
    env = gymnasium.make(f"quadsim/{task}-v0", action_mode=mode)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_check_env_passes_with_the_quaternion_observation():
    env = gymnasium.make("quadsim/Hover-v0", attitude="quaternion")
    check_env(env.unwrapped)
    assert env.observation_space.shape == (17,)


def test_a_short_episode_is_truncated_at_its_length():
    env = QuadsimEnv("Hover", max_episode_steps=3)
    env.reset(seed=0)
    env.fleet.place(np.array([0]), np.array([[0.0, 0.0, 1.0] + [0.0] * 9]))
    flags = [env.step(env.hover_action)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_the_ids_are_registered():
    assert quadsim.envs.ids() == [f"quadsim/{task}-v0" for task in TASKS]
    for env_id in quadsim.envs.ids():
        assert env_id in gymnasium.registry


def rollout(env, seed: int, steps: int, actions: np.ndarray):
    """Observations and rewards of ``steps`` steps from reset(seed), resetting after an end."""
    obs, _ = env.reset(seed=seed)
    seen, rewards = [obs], []
    for k in range(steps):
        obs, reward, terminated, truncated, _ = env.step(actions[k])
        seen.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            seen.append(env.reset()[0])
    return np.array(seen), np.array(rewards)


def test_a_seed_gives_the_same_episodes_bit_for_bit_and_another_seed_others():
    actions = np.random.default_rng(1).uniform(-0.3, 0.3, (300, 4)).astype(np.float32)
    env = QuadsimEnv("Hover")
    first, rewards = rollout(env, 7, 300, actions)
    again, rewards_again = rollout(env, 7, 300, actions)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(rewards, rewards_again)
    other, _ = rollout(env, 8, 300, actions)
    assert not np.array_equal(first[0], other[0])


def test_the_vector_env_equals_single_envs_of_seeds_s_plus_i_through_autoresets():
    n, steps = 6, 400
    envs = vector_env(num_envs=n)
    singles = [QuadsimEnv("Hover") for _ in range(n)]
    obs = envs.reset(seed=10)[0]
    np.testing.assert_array_equal(obs, [s.reset(seed=10 + i)[0] for i, s in enumerate(singles)])
    rng = np.random.default_rng(0)
    ended = [False] * n
    ends = 0
    for _ in range(steps):
        actions = rng.uniform(-0.6, 0.6, (n, 4)).astype(np.float32)
        obs, rewards, terminated, truncated, _ = envs.step(actions)
        for i, single in enumerate(singles):
            if ended[i]:  # next-step autoreset: the vector env ignored this action
                expected, reward, done, cut = single.reset()[0], 0.0, False, False
            else:
                expected, reward, done, cut, _ = single.step(actions[i])
            ended[i] = done or cut
            ends += ended[i]
            np.testing.assert_array_equal(obs[i], expected)
            assert (rewards[i], terminated[i], truncated[i]) == (reward, done, cut)
    assert ends > 3  # the comparison went through episode ends


def test_observations_stay_in_their_space_over_random_rollouts():
    for task in TASKS:
        envs = vector_env(task, num_envs=64, action_mode="rotor_speeds")
        envs.action_space.seed(3)
        obs, _ = envs.reset(seed=3)
        space = envs.single_observation_space
        ended = 0
        for _ in range(200):
            obs, _, terminated, _, _ = envs.step(envs.action_space.sample())
            assert obs.dtype == np.float32
            assert np.all(obs >= space.low) and np.all(obs <= space.high)
            ended += int(terminated.sum())
        assert ended > 0  # random rotor speeds do end episodes, at their bounds


@pytest.mark.parametrize("mode", sorted(ACTION_MODES))
def test_the_hover_action_holds_a_level_vehicle_at_the_target(mode):
    env = QuadsimEnv("Hover", action_mode=mode)
    env.reset(seed=0)
    target = np.array([[0.0, 0.0, 1.0] + [0.0] * 9])
    env.fleet.place(np.array([0]), target)
    for k in range(500):
        _, reward, terminated, truncated, _ = env.step(env.hover_action)
        # The action is float32: its rounding leaves a residual acceleration of ~1e-6 m/s^2.
        assert reward > 1.0 - 1e-5
        assert not terminated
        assert truncated == (k == 499)
    assert np.max(np.abs(env.fleet.x[0, :3] - target[0, :3])) < 1e-5


def test_a_vehicle_dropped_with_its_rotors_off_crashes_at_the_free_fall_speed():
    # No lag (the rotors stop at once) and no drag: a free fall.
    env = QuadsimEnv("Hover", action_mode="rotor_speeds", scenario={
        "actuator": {"time_constant": 0.0}, "aerodynamics": {"linear_drag": [0.0, 0.0, 0.0]},
    })  # fmt: skip
    env.reset(seed=0)
    height = 1.2
    env.fleet.place(np.array([0]), np.array([[0.0, 0.0, height] + [0.0] * 9]))
    speed = None
    for _ in range(100):
        z_before, vz_before = env.fleet.x[0, 2], env.fleet.x[0, 5]
        _, reward, terminated, _, info = env.step(-np.ones(4, dtype=np.float32))
        if terminated:
            speed = -vz_before
            break
    assert info["status"] == "crashed" and reward == 0.0
    g = env.fleet.preset.vehicle.g
    # The speed at the start of the period that touched down, against free fall to there.
    expected = math.sqrt(2.0 * g * (height - z_before))
    assert speed == pytest.approx(expected, rel=2e-3)
    assert speed > 1.0  # above the default touchdown limit (1 m/s): a crash


def test_reaching_a_waypoint_pays_the_bonus_and_moves_the_target():
    env = QuadsimEnv("Waypoints")
    env.reset(seed=0)
    first = env.unwrapped._episodes.task.waypoints[0]
    env.fleet.place(np.array([0]), np.array([list(first) + [0.0] * 9]))
    obs, reward, terminated, _, info = env.step(env.hover_action)
    assert reward > 10.0 and not terminated and info["waypoint"] == 1
    second = np.array(env.unwrapped._episodes.task.waypoints[1])
    obs, *_ = env.step(env.hover_action)
    np.testing.assert_allclose(obs[:3], env.fleet.x[0, :3] - second, atol=1e-6)


def test_the_track_target_is_the_reference_at_the_vehicle_time():
    env = QuadsimEnv("Track")
    env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(env.hover_action)
    t = 30 * env.fleet.period
    # The figure-eight of the task: size 2 m, period 8 s, centre (0, 0, 1), a 2 s ramp.
    episodes = env.unwrapped._episodes
    expected = episodes._reference[30 * env.fleet.substeps, :3]
    np.testing.assert_allclose(obs[:3], env.fleet.x[0, :3] - expected, atol=1e-6)
    assert 0.0 < t < 2.0 and not np.allclose(expected, episodes._reference[0, :3])


def test_stepping_the_seed_pd_rotor_speeds_at_1_khz_flies_the_seed_trajectory():
    # The seed's model and controller with small steps, so that every squared rotor
    # speed the PD asks for is positive (a rotor speed's square root exists).
    data = scenario_data("seed", 3.0)
    data["setpoints"] = {"step_time": 0.5, "z": 0.5, "phi": 0.05, "theta": 0.05, "psi": 0.05}
    whole = run_of(data).simulate()
    assert whole.motor_speed_sq.min() > 0.0
    fleet = Fleet(run_of(data), 1, "rotor_speeds")
    assert fleet.substeps == 1 and fleet.euler
    fleet.place(np.array([0]), whole.states[:1])
    states = [fleet.x[0, :12].copy()]
    for k in range(whole.t.size - 1):
        fleet.step(np.sqrt(whole.motor_speed_sq[k])[None])
        states.append(fleet.x[0, :12].copy())
    np.testing.assert_allclose(np.array(states), whole.states, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: QuadsimEnv("Hover", action_mode="torques"), "action_mode must be one of"),
        (lambda: QuadsimEnv("Hover", attitude="euler"), "attitude must be"),
        (lambda: QuadsimEnv("Hover", max_episode_steps=0), "max_episode_steps"),
        (lambda: QuadsimEnv("Orbit"), "task must be one of"),
        (lambda: QuadsimVectorEnv("Hover", 0), "num_envs must be a whole number >= 1"),
        (lambda: vector_env(num_envs=-1), "num_envs must be a whole number >= 1"),
        (lambda: QuadsimEnv("Hover", vehicle="crazyflie3"), "crazyflie3"),
        (lambda: QuadsimEnv("Hover", scenario={"wind": {"turbulence": {"sigma": -1.0}}}),
         "turbulence"),
    ],
)  # fmt: skip
def test_bad_keywords_are_a_value_error(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_bad_actions_are_a_value_error_and_step_before_reset_is_refused():
    env = QuadsimEnv("Hover")
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(env.hover_action)
    env.reset(seed=0)
    for bad in (np.full(4, 1.5), np.full(4, np.nan), np.zeros(3)):
        with pytest.raises(ValueError, match="action"):
            env.step(bad.astype(np.float32))
    envs = vector_env(num_envs=4)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(4, 4\)"):
        envs.step(np.zeros((3, 4), dtype=np.float32))
