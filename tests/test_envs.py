"""The Gymnasium environments (quadsim.envs): compliance, seeding, the vector env, physics."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadsim.envs
from quadsim._jit import layout
from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv
from quadsim.sim.fleet import ACTION_MODES, Fleet
from quadsim.sim.stepper import Stepper
from scenario_helpers import run_of, scenario_data

TASKS = ("Hover", "Waypoints", "Track")
#: Their ids, written out: a result quoted with an id is that task's.
IDS = {"Hover": "quadsim/Hover-v0", "Waypoints": "quadsim/Waypoints-v1",
       "Track": "quadsim/Track-v0"}  # fmt: skip


def vector_env(task: str = "Hover", num_envs: int = 8, **keywords):
    return gymnasium.make_vec(
        IDS[task], num_envs=num_envs, vectorization_mode="vector_entry_point",
        **keywords,
    )  # fmt: skip


@pytest.mark.parametrize("mode", sorted(ACTION_MODES))
@pytest.mark.parametrize("task", TASKS)
def test_check_env_passes_without_a_warning(task, mode):
    env = gymnasium.make(IDS[task], action_mode=mode)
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
    assert quadsim.envs.ids() == [IDS[task] for task in TASKS]
    for env_id in quadsim.envs.ids():
        assert env_id in gymnasium.registry
    # The Waypoints task of v0 rewarded holding short of the first waypoint: Gymnasium
    # names the version to use instead.
    with (
        pytest.warns(DeprecationWarning, match="out of date"),
        pytest.raises(gymnasium.error.DeprecatedEnv, match="quadsim/Waypoints-v1"),
    ):
        gymnasium.make("quadsim/Waypoints-v0")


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


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_vector_env_equals_single_envs_of_seeds_s_plus_i_through_autoresets(precision):
    n, steps = 6, 400
    envs = vector_env(num_envs=n, precision=precision)
    singles = [QuadsimEnv("Hover", precision=precision) for _ in range(n)]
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


def _route_reward(state: np.ndarray, target: np.ndarray, route_left: float) -> float:
    """docs/rl.md's reward with the route left after the target added to the distance:
    exp(-((|e_p| + L) / 1 m + |e_v| / 2 m/s + |w| / 5 rad/s)), w the body rates of the
    quaternion body's state (entries 10-12)."""
    distance = np.linalg.norm(state[:3] - target) + route_left
    return math.exp(-(distance + np.linalg.norm(state[3:6]) / 2.0
                      + np.linalg.norm(state[10:13]) / 5.0))  # fmt: skip


def test_reaching_a_waypoint_pays_the_bonus_and_moves_the_target():
    env = QuadsimEnv("Waypoints")
    env.reset(seed=0)
    points = np.array(env.unwrapped._episodes.task.waypoints)
    # The legs after the first and the second waypoint, from the task's points here.
    legs = [np.linalg.norm(points[k + 1] - points[k]) for k in range(len(points) - 1)]
    env.fleet.place(np.array([0]), np.array([list(points[0]) + [0.0] * 9]))
    obs, reward, terminated, _, info = env.step(env.hover_action)
    assert not terminated and info["waypoint"] == 1
    # The reward of the step that reaches it: the bonus and the distance to it plus the
    # route left after it.
    assert reward - 10.0 == pytest.approx(_route_reward(env.fleet.x[0], points[0], sum(legs)),
                                          rel=1e-9)  # fmt: skip
    obs, reward, *_ = env.step(env.hover_action)
    np.testing.assert_allclose(obs[:3], env.fleet.x[0, :3] - points[1], atol=1e-6)
    # Next: the distance to the second plus the route after it. Reaching the first did not
    # make the distance the reward sees jump up (within the reach radius, 0.2 m).
    assert reward == pytest.approx(_route_reward(env.fleet.x[0], points[1], sum(legs[1:])),
                                   rel=1e-9)  # fmt: skip
    before = np.linalg.norm(env.fleet.x[0, :3] - points[0]) + sum(legs)
    after = np.linalg.norm(env.fleet.x[0, :3] - points[1]) + sum(legs[1:])
    assert abs(after - before) <= 2 * 0.2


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
    "name, changes",
    [("seed", {}), ("motors", {"simulation.attitude": "quaternion"})],
    ids=["seed", "quaternion, rotors with limits and lag"],
)
def test_the_thrust_rates_mode_flies_the_stepper_s_thrust_and_rates_commands(name, changes):
    # The environments' own control sample of this mode (env_kernel._rates_only) against
    # the whole-flight loop's (the Stepper's), the same rows period by period: thrust
    # around the hover thrust, body rates that change sign. Vehicle 1 has its own rate gain.
    data = scenario_data(name, 1.0)
    run = run_of(data, **changes)
    kd = 2.0 * run.preset.gains.kd_phi
    stepper = Stepper([run, run_of(data, **changes, **{"controller.gains.kd_phi": kd})],
                      commands="thrust_rates")  # fmt: skip
    fleet = Fleet(run, 2, "thrust_rates")
    inputs = fleet.parameters(np.array([1]))
    inputs.gains[0, layout.KD_PHI] = kd
    fleet.set_parameters(np.array([1]), inputs)
    assert fleet.substeps == stepper.samples  # one control sample per step, both
    fleet.place(np.arange(2), stepper.reset())
    plant = fleet.x.shape[1]
    weight = run.preset.vehicle.mass * run.preset.vehicle.g
    rng = np.random.default_rng(5)
    for _ in range(100):
        rows = np.column_stack([weight * rng.uniform(0.9, 1.1, 2), rng.uniform(-0.3, 0.3, (2, 3))])
        fleet.step(rows)
        stepper.step(rows)
        np.testing.assert_allclose(fleet.x, stepper._vehicles.carry[:, :plant], rtol=0, atol=1e-12)
    assert list(stepper.status) == ["success"] * 2 and (fleet.status == layout.STATUS_OK).all()
    # Vehicles that turned, each its own way.
    rates = fleet.x[:, plant - 7 : plant - 4]
    assert np.abs(rates).max() > 0.01 and not np.array_equal(rates[0], rates[1])


@pytest.mark.parametrize("controller", [{"type": "seed-pd"}, {"type": "pid"}])
def test_the_setpoints_mode_flies_the_scenario_controller_as_the_whole_flight_does(controller):
    # The step from t = 0, so that the whole flight's setpoints are the action at every
    # sample; the PID's integrals are memory the fleet carries from step to step.
    data = scenario_data("seed", 3.0)
    data["setpoints"] = {"step_time": 0.0, "z": 0.5, "phi": 0.05, "theta": -0.05, "psi": 0.1}
    data["controller"] = controller
    whole = run_of(data).simulate()
    assert whole.status == "success"
    fleet = Fleet(run_of(data), 2, "setpoints")
    assert fleet.substeps == 1 and fleet.euler
    fleet.place(np.arange(2), np.repeat(whole.states[:1], 2, axis=0))
    setpoint = np.array([[0.5, 0.05, -0.05, 0.1]] * 2)
    states = [fleet.x[0, :12].copy()]
    for _ in range(whole.t.size - 1):
        fleet.step(setpoint)
        states.append(fleet.x[0, :12].copy())
    np.testing.assert_allclose(np.array(states), whole.states, rtol=0, atol=1e-12)
    assert np.array_equal(fleet.x[0], fleet.x[1])
    # Not a flight that stays put: the altitude moved towards its setpoint.
    assert whole.states[-1, 2] > 0.25


def test_each_vehicle_of_the_setpoints_mode_flies_its_own_controller_parameters():
    # Vehicle 1 takes the arrays of a flight whose PID assumes another mass and has other
    # altitude gains (its controller block differs): it flies that flight, vehicle 0 its own.
    data = scenario_data("seed", 2.0)
    data["setpoints"] = {"step_time": 0.0, "z": 0.5}
    data["controller"] = {"type": "pid"}
    altitude = {"kp": 3.0, "ki": 0.8, "kd": 2.5}
    other = {**data, "controller": {"type": "pid", "assumed_mass": 0.55,
                                    "pid": {"altitude": altitude}}}  # fmt: skip
    fleet = Fleet(run_of(data), 2, "setpoints")
    fleet.set_parameters(np.array([1]), Fleet(run_of(other), 1, "setpoints").parameters([0]))
    flights = [run_of(data).simulate(), run_of(other).simulate()]
    fleet.place(np.arange(2), np.repeat(flights[0].states[:1], 2, axis=0))
    for _ in range(flights[0].t.size - 1):
        fleet.step(np.array([[0.5, 0.0, 0.0, 0.0]] * 2))
    for v, whole in enumerate(flights):
        np.testing.assert_allclose(fleet.x[v, :12], whole.states[-1], rtol=0, atol=1e-12)
    assert abs(flights[0].states[-1, 2] - flights[1].states[-1, 2]) > 1e-3


def test_the_setpoints_mode_refuses_a_controller_that_takes_none():
    # The environment's loader refuses the pairing with the setpoints it writes...
    with pytest.raises(ValueError, match=r"setpoints: only used with controller\.type"):
        QuadsimEnv("Hover", action_mode="setpoints", scenario={"controller": {"type": "cascade"}})
    # ... and a fleet, which takes any run, by the controller's name.
    with pytest.raises(ValueError, match=r"'cascade' does not fly setpoints.*seed-pd, pid"):
        Fleet(run_of(scenario_data("cascade_circle", 1.0)), 1, "setpoints")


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


# --- The contract of the keywords, the seeds and the actions (issue 25, item 6) ------------
@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"control_rate": 0}, r"control_rate must be a finite number > 0 \(Hz\), got 0"),
        ({"control_rate": -5.0}, "control_rate must be"),
        ({"control_rate": math.nan}, "control_rate must be .* got nan"),
        ({"control_rate": "100"}, "control_rate must be"),
        ({"control_rate": True}, "control_rate must be"),
        ({"control_rate": 0.1}, r"control_rate = 0.1 Hz: not one step in the task's 5 s"),
        ({"control_rate": 300}, "control_rate = 300: .*divide"),
        ({"dt": math.nan}, "dt must be a finite number > 0"),
        ({"dt": "0.001"}, "dt must be"),
        ({"max_episode_steps": math.nan}, "max_episode_steps must be a whole number >= 1"),
        ({"max_episode_steps": 2.0}, "max_episode_steps must be"),
        ({"max_episode_steps": "5"}, "max_episode_steps must be"),
        ({"max_episode_steps": 10**8}, r"max_episode_steps = 100000000: 1e\+06 s at dt = 0.001 s"),
        ({"max_episode_steps": 10**7}, r"max_episode_steps = 10000000: .*memory budget"),
        ({"num_envs": True}, "num_envs must be a whole number >= 1, got true"),
        ({"num_envs": 2.0}, "num_envs must be a whole number >= 1"),
        ({"num_envs": "2"}, "num_envs must be a whole number >= 1"),
        ({"num_envs": math.nan}, "num_envs must be a whole number >= 1"),
        ({"num_envs": 2**63}, r"num_envs = 9223372036854775808: the vehicles need an estimated"),
        ({"num_envs": 10**8}, r"num_envs = 100000000: .* above the memory budget"),
        ({"scenario": {"vehicle": [1, 2]}}, r'scenario\["vehicle"\] must be a dict'),
        ({"scenario": {"simulation": "fast"}}, r'scenario\["simulation"\] must be a dict'),
        ({"scenario": [1]}, "scenario must be a dict"),
        ({"scenario": {1: {}}}, "scenario: its keys must be table names"),
        ({"vehicle": 3}, "vehicle = 3: must be a string"),
        ({"body": "matrix"}, 'body = "matrix": must be one of'),
    ],
)  # fmt: skip
def test_each_keyword_is_checked_by_its_own_name(keywords, message, monkeypatch):
    # A fixed budget: 10**8 vehicles of ~5 kB exceed it whatever the machine's memory.
    monkeypatch.setenv("QUADSIM_MEMORY_BUDGET", "8G")
    num_envs = keywords.pop("num_envs", 2)
    with pytest.raises(ValueError, match=message) as caught:
        QuadsimVectorEnv("Hover", num_envs, **keywords)
    assert "\n" not in str(caught.value)
    if "num_envs" not in message:
        with pytest.raises(ValueError, match=message):
            QuadsimEnv("Hover", **keywords)


def test_num_envs_beyond_the_budget_is_refused_before_anything_is_allocated(monkeypatch):
    import tracemalloc

    monkeypatch.setenv("QUADSIM_MEMORY_BUDGET", "64M")
    QuadsimVectorEnv("Hover", 1)  # imports and one flight's set-up, outside the measure
    tracemalloc.start()
    with pytest.raises(
        ValueError, match=r"num_envs = 1000000: .*budget of 64 MiB.*at most \d+ fit"
    ):
        QuadsimVectorEnv("Hover", 10**6)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2 * 1024**2  # one flight's arrays, not 10**6 vehicles' (several GB)


def test_the_memory_estimate_bounds_what_a_vector_env_allocates(monkeypatch):
    import tracemalloc

    n = 4000
    # 3 MiB: one flight's set-up fits (the loader's check), 4000 vehicles do not; the error
    # holds the estimate.
    monkeypatch.setenv("QUADSIM_MEMORY_BUDGET", "3M")
    with pytest.raises(ValueError, match="num_envs") as caught:
        QuadsimVectorEnv("Hover", n)
    estimate = caught.value.needed
    monkeypatch.delenv("QUADSIM_MEMORY_BUDGET")
    # First-use allocations (and, on a cold cache, the compiles of reset and step) outside
    # the measure.
    warm = QuadsimVectorEnv("Hover", 2)
    warm.reset(seed=0)
    warm.step(np.zeros((2, 4), dtype=np.float32))
    tracemalloc.start()
    envs = QuadsimVectorEnv("Hover", n)
    envs.reset(seed=0)
    envs.step(np.zeros((n, 4), dtype=np.float32))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # An upper bound, and not a wild one.
    assert peak <= estimate <= 3 * peak


def test_the_vector_env_refuses_a_step_before_reset_as_the_single_env_does():
    envs = vector_env(num_envs=2)
    with pytest.raises(gymnasium.error.ResetNeeded):
        envs.step(np.zeros((2, 4), dtype=np.float32))
    single = QuadsimEnv("Hover")
    with pytest.raises(gymnasium.error.ResetNeeded):
        single.step(single.hover_action)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros((2, 4)) + 0.1j, "got complex128 values"),
        (np.zeros((2, 4), dtype=object), "got object values"),
        ({"thrust": 0.0}, "got dict"),
        (np.zeros((2, 4), dtype=bool), "got bool values"),
        ([["0"] * 4] * 2, "got <U1 values"),
        ([[0.0] * 4, [0.0] * 3], "got list"),
        (None, "got NoneType"),
        (np.zeros(8), r"expected shape \(2, 4\), got \(8,\)"),
        (np.zeros((4, 2)), r"expected shape \(2, 4\), got \(4, 2\)"),
    ],
)  # fmt: skip
def test_actions_that_are_not_real_numbers_of_the_space_shape_are_refused(action, message):
    envs = QuadsimVectorEnv("Hover", 2)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=f"action: .*{message}"):
        envs.step(action)
    single = QuadsimEnv("Hover")
    single.reset(seed=0)
    one = action[0] if isinstance(action, np.ndarray) and action.ndim == 2 else action
    with pytest.raises(ValueError, match="action: "):
        single.step(one)


@pytest.mark.parametrize(
    ("seed", "message"),
    [
        (True, "seed must be a whole number >= 0, got true"),
        (1.5, "seed must be a whole number >= 0"),
        (-1, "seed must be a whole number >= 0, got -1"),
        ("7", "seed must be a whole number >= 0"),
        ([1.5, 2], r"seed\[0\] must be a whole number >= 0, got 1.5"),
        ([1, True], r"seed\[1\] must be a whole number >= 0, got true"),
        ([1, 2, 3], "seed: expected 2 seeds, got 3"),
    ],
)
def test_bad_seeds_are_refused_by_name(seed, message):
    with pytest.raises(ValueError, match=message):
        QuadsimVectorEnv("Hover", 2).reset(seed=seed)
    if not isinstance(seed, list):
        with pytest.raises(ValueError, match="seed must be"):
            QuadsimEnv("Hover").reset(seed=seed)


# --- The observation, the reward and the actions against their documented forms (item 9) ---
def _rotation(axis: int, angle: float) -> np.ndarray:
    """Rotation matrix (body -> Earth) of ``angle`` about Earth axis ``axis``, by hand."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    rotation = np.eye(3)
    rotation[i, i], rotation[i, j], rotation[j, i], rotation[j, j] = c, -s, s, c
    if axis == 1:  # about y: x' = c x + s z, z' = -s x + c z
        rotation = rotation.T
    return rotation


def _quaternion_product(a, b) -> np.ndarray:
    """Hamilton product a b of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])  # fmt: skip


#: A known state: roll, pitch and yaw (rad, applied yaw, then pitch, then roll: R = Rz Ry Rx),
#: position (m), velocity (m/s) and body rates (rad/s), all entries distinct.
ROLL, PITCH, YAW = 0.3, -0.2, 1.1
POSITION, VELOCITY, RATES = (0.4, -0.7, 1.9), (0.25, 0.5, -0.35), (0.6, -1.2, 2.3)
ACTION = (0.1, -0.2, 0.3, -0.4)


def _place_known_state(env) -> None:
    """Write the known state into the env's plant state (both bodies), as it holds it."""
    episodes = env.unwrapped._episodes
    x = env.fleet.x[0]
    x[:6] = POSITION + VELOCITY
    if env.fleet.euler:
        x[6:9] = ROLL, PITCH, YAW
        x[9:12] = RATES
    else:
        half = [(math.cos(a / 2), math.sin(a / 2)) for a in (ROLL, PITCH, YAW)]
        qx = (half[0][0], half[0][1], 0.0, 0.0)
        qy = (half[1][0], 0.0, half[1][1], 0.0)
        qz = (half[2][0], 0.0, 0.0, half[2][1])
        x[6:10] = _quaternion_product(qz, _quaternion_product(qy, qx))
        x[10:13] = RATES
    episodes.action[0] = ACTION


@pytest.mark.parametrize("body", ["quaternion", "euler"])
@pytest.mark.parametrize("attitude", ["matrix", "quaternion"])
def test_the_observation_of_a_known_state_holds_each_entry_in_its_documented_place(body, attitude):
    env = QuadsimEnv("Hover", body=body, attitude=attitude)
    env.reset(seed=0)
    _place_known_state(env)
    episodes = env.unwrapped._episodes
    episodes._observe()
    rotation = _rotation(2, YAW) @ _rotation(1, PITCH) @ _rotation(0, ROLL)
    # The textbook check of the hand matrix: a roll of +0.3 rad tips the body's z axis
    # towards Earth -y.
    assert _rotation(0, 0.3)[:, 2] == pytest.approx([0.0, -math.sin(0.3), math.cos(0.3)])
    if attitude == "matrix":
        attitude_entries = list(rotation.ravel())  # row by row: R[i, j] at 6 + 3 i + j
    else:
        half = [(math.cos(a / 2), math.sin(a / 2)) for a in (ROLL, PITCH, YAW)]
        (cr, sr), (cp, sp), (cy, sy) = half
        # q = q_z(yaw) q_y(pitch) q_x(roll) multiplied out by hand, scalar first.
        attitude_entries = [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]  # fmt: skip
    target = (0.0, 0.0, 1.0)
    expected = [p - t for p, t in zip(POSITION, target, strict=True)] + list(VELOCITY)
    expected += attitude_entries + list(RATES) + list(ACTION)
    np.testing.assert_allclose(episodes.obs[0], np.array(expected, dtype=np.float32),
                               rtol=0, atol=1e-6)  # fmt: skip


def test_the_reward_of_a_known_state_is_the_documented_formula():
    env = QuadsimEnv("Hover")
    env.reset(seed=0)
    _place_known_state(env)
    episodes = env.unwrapped._episodes
    episodes._observe()
    # exp(-(|e_p| / 1 m + |e_v| / 2 m/s + |w| / 5 rad/s)) (docs/rl.md), by hand.
    e_p = math.dist(POSITION, (0.0, 0.0, 1.0))
    e_v, spin = math.hypot(*VELOCITY), math.hypot(*RATES)
    assert episodes.reward[0] == pytest.approx(math.exp(-(e_p / 1.0 + e_v / 2.0 + spin / 5.0)),
                                               rel=1e-12)  # fmt: skip
    assert not episodes.terminated[0]
    # Out of the box (z < 0): terminated, reward 0.
    env.fleet.x[0, 2] = -0.01
    episodes._observe()
    assert episodes.terminated[0] and episodes.reward[0] == 0.0


#: One change of the known state per documented termination (docs/rl.md, envs/observe.py):
#: (plant state index or "status", value). The box of Hover is (-3, -3, 0) .. (3, 3, 4) m;
#: speed and spin beyond 20 m/s and 50 rad/s; a non-finite state; a stopped vehicle.
ENDINGS = {
    "below the box": (2, -0.01),
    "above the box": (2, 4.01),
    "beyond the box in x": (0, 3.01),
    "beyond the box in -y": (1, -3.01),
    "faster than 20 m/s in z": (5, -20.5),
    "spinning faster than 50 rad/s in yaw": (12, 50.5),
    "a non-finite rotor speed": (16, math.nan),
    "landed": ("status", layout.STATUS_LANDED),
}


def test_each_documented_ending_terminates_with_reward_0():
    env = QuadsimEnv("Hover")  # one environment for all (each takes a second to make)
    episodes = env.unwrapped._episodes
    for ending, (index, value) in ENDINGS.items():
        env.reset(seed=0)
        _place_known_state(env)
        episodes._observe()
        assert not episodes.terminated[0] and episodes.reward[0] > 0.0, ending
        if index == "status":
            env.fleet.status[0] = value
        else:
            env.fleet.x[0, index] = value
        episodes._observe()
        assert episodes.terminated[0] and episodes.reward[0] == 0.0, ending


def test_the_reward_of_a_step_is_the_formula_of_the_state_it_ends_in():
    env = QuadsimEnv("Hover")
    env.reset(seed=3)
    _, reward, *_ = env.step(np.array([0.2, 0.3, -0.4, 0.5], dtype=np.float32))
    x = env.fleet.x[0]
    e_p = math.dist(x[:3], (0.0, 0.0, 1.0))
    e_v, spin = math.hypot(*x[3:6]), math.hypot(*x[10:13])
    assert reward == pytest.approx(math.exp(-(e_p + e_v / 2.0 + spin / 5.0)), rel=1e-12)


#: Crazyflie 2.x (src/quadsim/physics/vehicle_data/crazyflie2.toml): rotor speed limits
#: (rad/s), thrust factor (N s^2), mass (kg), g (m/s^2).
CF_MIN_SPEED, CF_MAX_SPEED, CF_THRUST_FACTOR, CF_MASS, CF_G = 0.0, 2500.0, 2.270e-8, 0.027, 9.81


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        # -1, 0, +1 of every entry: the four rotor speeds between the limits (rad/s).
        ("rotor_speeds", [[CF_MIN_SPEED] * 4, [1250.0] * 4, [CF_MAX_SPEED] * 4]),
        # Thrust: none, half, all four rotors at the top speed (4 b w_max^2 = 0.5675 N);
        # body rates +-2 pi rad/s.
        ("thrust_rates", [[0.0] + [-2 * math.pi] * 3, [0.28375, 0.0, 0.0, 0.0],
                          [0.5675] + [2 * math.pi] * 3]),
        # Thrust as above; roll and pitch +-pi/6, yaw +-pi (rad).
        ("attitude_thrust", [[0.0, -math.pi / 6, -math.pi / 6, -math.pi],
                             [0.28375, 0.0, 0.0, 0.0],
                             [0.5675, math.pi / 6, math.pi / 6, math.pi]]),
        # Altitude 0 .. 4 m; roll and pitch +-pi/6, yaw +-pi (rad).
        ("setpoints", [[0.0, -math.pi / 6, -math.pi / 6, -math.pi], [2.0, 0.0, 0.0, 0.0],
                       [4.0, math.pi / 6, math.pi / 6, math.pi]]),
    ],
)  # fmt: skip
def test_each_action_mode_maps_minus_one_zero_and_one_onto_its_documented_commands(mode, expected):
    assert math.isclose(4 * CF_THRUST_FACTOR * CF_MAX_SPEED**2, 0.5675)
    env = QuadsimEnv("Hover", action_mode=mode)
    for value, row in zip((-1.0, 0.0, 1.0), expected, strict=True):
        physical = env.fleet.physical(np.full((1, 4), value))
        np.testing.assert_allclose(physical[0], row, rtol=1e-12, atol=1e-12)
    if mode == "setpoints":
        # The hover action holds the start's altitude, 1 m: (1 - 2) / 2.
        assert env.unwrapped._episodes.hover_action[0] == pytest.approx(-0.5, rel=1e-12)
    elif mode != "rotor_speeds":
        # The hover action: thrust m g = 0.26487 N, -0.0665 of the documented range.
        hover = 2.0 * CF_MASS * CF_G / 0.5675 - 1.0
        assert env.unwrapped._episodes.hover_action[0] == pytest.approx(hover, rel=1e-9)
        assert hover == pytest.approx(-0.0665, abs=5e-5)


def test_a_rotor_speed_action_spins_the_rotors_at_its_documented_speed():
    # No lag: the rotors reach the command within the step.
    env = QuadsimEnv(
        "Hover", action_mode="rotor_speeds", scenario={"actuator": {"time_constant": 0.0}}
    )
    env.reset(seed=0)
    env.step(np.array([0.5, -0.5, 0.0, 1.0], dtype=np.float32))
    expected = [1250.0 * (1.0 + a) for a in (0.5, -0.5, 0.0, 1.0)]
    np.testing.assert_allclose(env.fleet.x[0, -4:], expected, rtol=1e-12)


def test_truncation_counts_the_steps_after_an_autoreset_and_yields_to_a_termination():
    envs = vector_env(num_envs=2, max_episode_steps=3)
    envs.reset(seed=0)
    episodes = envs.unwrapped._episodes
    level = np.array([[0.0, 0.0, 1.0] + [0.0] * 9] * 2)
    envs.unwrapped.fleet.place(np.arange(2), level)
    hover = np.tile(episodes.hover_action, (2, 1)).astype(np.float32)
    flags = []
    for k in range(7):
        if k == 2:
            envs.unwrapped.fleet.x[1, 0] = 3.5  # vehicle 1 ends its third step beyond the box
        _, reward, terminated, truncated, _ = envs.step(hover)
        flags.append((bool(truncated[0]), bool(terminated[1]), bool(truncated[1])))
        if k == 3:  # both restarted at this step: reward 0, neither flag
            assert reward.tolist() == [0.0, 0.0] and not (terminated | truncated).any()
    # Vehicle 0 is truncated at its third step, restarts at the fourth and is truncated
    # three steps later; vehicle 1 is terminated at its third step, not truncated.
    assert [f[0] for f in flags] == [False, False, True, False, False, False, True]
    assert flags[2][1:] == (True, False)


def test_a_waypoints_episode_that_starts_again_aims_at_the_first_waypoint():
    envs = vector_env("Waypoints", num_envs=1)
    episodes = envs.unwrapped._episodes
    fleet = envs.unwrapped.fleet
    points = np.array(episodes.task.waypoints)
    hover = episodes.hover_action[None].astype(np.float32)

    def reach_the_first():
        fleet.place(np.array([0]), np.array([list(points[0]) + [0.0] * 9]))
        assert envs.step(hover)[4]["waypoint"][0] == 1

    envs.reset(seed=0)
    reach_the_first()
    obs, _ = envs.reset(seed=1)
    np.testing.assert_allclose(obs[0, :3], fleet.x[0, :3] - points[0], atol=1e-6)
    reach_the_first()
    fleet.x[0, 0] = 3.5  # beyond the box: the next step ends the episode
    assert envs.step(hover)[2][0]
    obs, *_ = envs.step(hover)  # next-step autoreset: a new episode's start
    np.testing.assert_allclose(obs[0, :3], fleet.x[0, :3] - points[0], atol=1e-6)


@pytest.mark.parametrize("task", ["Hover", "Track"])
def test_the_step_observes_what_the_observation_of_its_end_state_is(task):
    from quadsim.engine.env_observe import observe_fleet

    envs = vector_env(task, num_envs=6)
    envs.reset(seed=4)
    episodes = envs.unwrapped._episodes
    fleet, seen = episodes.fleet, episodes.fleet.seen
    rng = np.random.default_rng(2)
    restarts = 0
    for _ in range(150):
        restarting = np.flatnonzero(envs.unwrapped._autoreset)
        restarts += restarting.size
        obs, reward, terminated, _, _ = envs.step(rng.uniform(-1.0, 1.0, (6, 4)).astype(np.float32))
        again = [np.zeros_like(obs), np.zeros_like(reward), np.zeros_like(terminated)]
        observe_fleet(fleet.x, seen.euler, seen.matrix, seen.observing, seen.readings,
                      seen.position, seen.nominal, seen.flown, episodes.target,
                      episodes.target_velocity, episodes.action, fleet.status, seen.box_low,
                      seen.box_high, seen.scales, *again)  # fmt: skip
        np.testing.assert_array_equal(obs, again[0])
        running = np.setdiff1d(np.arange(6), restarting)  # a restart's reward is 0, no flag
        np.testing.assert_array_equal(reward[running], again[1][running])
        np.testing.assert_array_equal(terminated[running], again[2][running])
    assert restarts > 0


@pytest.mark.parametrize("body", ["euler", "quaternion"])
def test_a_start_is_uniform_within_the_spread_around_the_task_start(body):
    # Gymnasium's seeding gives the vehicle's Generator; its first 12 draws place the start:
    # numpy's uniform(-1, 1) of them, times START_SPREAD, around the task's start point,
    # level and at rest (quadsim.envs.tasks), in a single environment and in a vector one.
    from gymnasium.utils import seeding

    from quadsim.envs.tasks import START_SPREAD, TASKS
    from quadsim.physics.dynamics import quaternion_from_euler

    centre = np.concatenate((TASKS["Waypoints"].start, np.zeros(9)))
    expected = centre + seeding.np_random(21)[0].uniform(-1.0, 1.0, 12) * START_SPREAD
    single, vector = QuadsimEnv("Waypoints", body=body), QuadsimVectorEnv("Waypoints", 3, body=body)
    single.reset(seed=21)
    vector.reset(seed=[5, 21, 8])
    for x in (single.fleet.x[0], vector.fleet.x[1]):
        np.testing.assert_array_equal(x[:6], expected[:6])
        if body == "euler":
            np.testing.assert_array_equal(x[6:12], expected[6:12])
        else:
            np.testing.assert_array_equal(x[6:10], quaternion_from_euler(*expected[6:9]))
            np.testing.assert_array_equal(x[10:13], expected[9:12])
    assert np.abs(expected - centre).max() > 0.1  # drawn, not the centre itself


@pytest.mark.parametrize("action_mode", ["setpoints", "thrust_rates"])
def test_an_episode_starts_with_its_hover_action_as_the_last_action(action_mode):
    # Observed as the previous action (the observation's last four entries): at a reset and
    # at each autoreset, the hover action; in mode setpoints it holds the altitude the
    # vehicle starts at, so it differs between episodes.
    envs = QuadsimVectorEnv("Hover", 4, action_mode=action_mode, max_episode_steps=3)
    obs, _ = envs.reset(seed=9)
    episodes, fleet, rows = envs._episodes, envs.fleet, np.arange(4)
    starts = [fleet.hover_actions(rows)]  # live: from the altitudes now
    np.testing.assert_array_equal(episodes.action, starts[0])
    np.testing.assert_array_equal(obs[:, -4:], starts[0].astype(np.float32))
    rng = np.random.default_rng(3)
    for _ in range(3):
        envs.step(rng.uniform(-0.5, 0.5, (4, 4)))
    obs = envs.step(rng.uniform(-0.5, 0.5, (4, 4)))[0]  # every vehicle starts again
    starts.append(fleet.hover_actions(rows))
    np.testing.assert_array_equal(episodes.action, starts[1])
    np.testing.assert_array_equal(obs[:, -4:], starts[1].astype(np.float32))
    if action_mode == "setpoints":
        assert not np.array_equal(starts[0], starts[1])
