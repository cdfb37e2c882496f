"""The environments observing the onboard sensors or the ESKF's estimate (``observation=``).

- Gymnasium's checker passes for both, and their observations stay in their spaces.
- Noise-free sensors read the truth, computed here independently: the gyroscope the body
  rates; the accelerometer R^T (a - g), a from the forward difference of the velocity
  over a period of one explicit Euler step (exact: the step moves v by h times its
  derivative, whose translational part reads only the state), and +g up in body axes for a
  vehicle hovering at rest; the position entries the position error.
- With noise-free sensors the estimate's observation is the truth's to a small tolerance;
  with noise it is the filter's estimate, not the truth, and the inner loops fly on it.
- Seeded episodes repeat bit for bit (the sensors and the filter restart at every reset);
  the vector env is the single env of seed s + i bit for bit, through autoresets.
- A bad keyword, missing sensors and rates the environments cannot sample are refused
  naming the key.
"""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from quadsim._jit import layout
from quadsim.engine.env_observe import observe_fleet
from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv
from quadsim.physics.sensors import L_ACCEL, L_GYRO

G = 9.81
#: An IMU that neither adds noise, nor quantises, nor saturates (the preset's overridden).
IDEAL_IMU = {
    "gyroscope": {"noise_density": 0.0, "resolution": 0.0, "range": 1e9},
    "accelerometer": {"noise_density": 0.0, "resolution": 0.0, "range": 1e9},
}
#: The filter started (almost) at the truth, sure the IMU has no bias.
TIGHT = {"initial_position_std": 1e-9, "initial_velocity_std": 1e-9,
         "initial_attitude_std": 1e-9, "initial_accel_bias_std": 1e-9,
         "initial_gyro_bias_std": 1e-9}  # fmt: skip


def ideal_sensors(rate: float = 100.0) -> dict:
    """A noise-free IMU and motion capture, both at ``rate`` (Hz)."""
    return {"imu": {"rate": rate, **IDEAL_IMU}, "mocap": {"rate": rate}}


def noisy_sensors() -> dict:
    """The Crazyflie's own IMU (its preset's noise) at 100 Hz, with switch-on biases, and a
    noisy motion capture that drops out."""
    return {
        "imu": {"rate": 100.0, "gyroscope": {"turn_on_bias": 0.01},
                "accelerometer": {"turn_on_bias": 0.05}},
        "mocap": {"rate": 100.0, "position_noise": 0.002, "attitude_noise": 0.005,
                  "dropout": 0.1},
    }  # fmt: skip


def _quaternion_to_matrix(q):
    """Body -> Earth rotation of a unit quaternion (w, x, y, z), the textbook formula."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _truth_observation(env) -> np.ndarray:
    """The observation of the truth of an environment's vehicles now (its own kernel,
    observing the truth)."""
    episodes = env.unwrapped._episodes
    fleet = episodes.fleet
    seen = fleet.seen
    obs = np.zeros_like(episodes.obs)
    observe_fleet(
        fleet.x, fleet.euler, episodes.attitude == "matrix", 0, seen.readings, seen.position,
        seen.nominal, seen.flown, episodes.target, episodes.target_velocity, episodes.action,
        fleet.status, seen.box_low, seen.box_high, seen.scales, obs, np.zeros(fleet.size),
        np.zeros(fleet.size, dtype=bool),
    )  # fmt: skip
    return obs


@pytest.mark.parametrize("observation", ["imu", "estimate"])
def test_check_env_passes_observing_the_sensors(observation):
    env = gymnasium.make("quadsim/Hover-v0", observation=observation,
                         scenario={"sensors": noisy_sensors()})  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    assert env.observation_space.shape == ((13,) if observation == "imu" else (22,))


def test_the_imus_and_the_estimates_observations_share_one_compiled_step():
    # Whether the filter runs is read at run time (each vehicle's estimator block): the
    # second observation of the sensors compiles and loads no variant of its own.
    from quadsim.engine.env_kernel import step_envs

    sensors = {"sensors": noisy_sensors()}
    for observation in ("imu", "estimate"):
        env = QuadsimEnv("Hover", observation=observation, scenario=sensors)
        env.reset(seed=0)
        env.step(env.hover_action)
        if observation == "imu":
            variants = len(step_envs.signatures)
    assert len(step_envs.signatures) == variants


def test_noise_free_imu_reads_the_body_rates_and_the_specific_force():
    # One explicit Euler step per period: v(k + 1) = v(k) + h a(k) exactly, and with the
    # rotors' lag the thrust is a state, so a(k) is the specific force the accelerometer
    # reads at k (from the inputs of the period before, the same translational part).
    h = 0.001
    env = QuadsimEnv("Hover", observation="imu", control_rate=1000.0, dt=h,
                     scenario={"sensors": ideal_sensors(1000.0),
                               "simulation": {"integrator": "euler"}})  # fmt: skip
    env.reset(seed=3)
    fleet = env.fleet
    rng = np.random.default_rng(0)
    states, readings, observations = [fleet.x[0].copy()], [], []
    readings.append(fleet.onboard.readings[0, 0].copy())
    for _ in range(60):
        action = np.clip(env.hover_action + rng.uniform(-0.3, 0.3, 4), -1, 1)
        obs, _, terminated, _, _ = env.step(action.astype(np.float32))
        assert not terminated
        states.append(fleet.x[0].copy())
        readings.append(fleet.onboard.readings[0, 0].copy())
        observations.append(obs)
    x, r = np.array(states), np.array(readings)
    rates = x[:, layout.QP_P : layout.QP_R + 1]
    np.testing.assert_allclose(r[:, L_GYRO : L_GYRO + 3], rates, rtol=0, atol=1e-15)
    assert np.abs(rates).max() > 0.1  # the vehicle turns
    a = np.diff(x[:, layout.VX : layout.VZ + 1], axis=0) / h + np.array([0.0, 0.0, G])
    to_body = np.array([_quaternion_to_matrix(row[layout.QP_QW : layout.QP_QZ + 1]).T
                        for row in x[:-1]])  # fmt: skip
    expected = np.einsum("kij,kj->ki", to_body, a)
    # From sample 1 on: at sample 0 the first command sets the rotors (they start at it,
    # kernels.command_rotors), after the accelerometer read them at their hover speed.
    np.testing.assert_allclose(r[1:-1, L_ACCEL : L_ACCEL + 3], expected[1:], rtol=0, atol=1e-9)
    # The observation: position error (motion capture), accelerometer, gyroscope, action.
    obs = np.array(observations)
    target = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(obs[:, :3], x[1:, :3] - target, rtol=0, atol=1e-6)
    np.testing.assert_allclose(obs[:, 3:6], r[1:, L_ACCEL : L_ACCEL + 3], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs[:, 6:9], rates[1:], rtol=1e-6, atol=1e-6)


def test_a_vehicle_hovering_at_rest_reads_g_up_and_no_rates():
    env = QuadsimEnv("Hover", observation="imu", scenario={"sensors": ideal_sensors()})
    env.reset(seed=0)
    level = np.array([[0.0, 0.0, 1.0] + [0.0] * 9])
    env.fleet.place(np.array([0]), level)
    env.unwrapped._episodes._observe()
    np.testing.assert_allclose(env.unwrapped._episodes.obs[0, 3:9], [0, 0, G, 0, 0, 0],
                               rtol=0, atol=1e-5)  # fmt: skip
    for _ in range(20):
        obs, _, _, _, _ = env.step(env.hover_action)
        # float32 actions leave a residual acceleration of ~1e-6 m/s^2.
        np.testing.assert_allclose(obs[3:9], [0, 0, G, 0, 0, 0], rtol=0, atol=1e-4)
        np.testing.assert_allclose(obs[:3], 0.0, atol=1e-5)


def test_each_episode_draws_its_sensors_own_switch_on_biases():
    # A perfect gyroscope but for its switch-on bias (std 0.01 rad/s per axis), drawn at each
    # reset from the episode's sensor stream: constant over the episode, the same for the
    # same seed, another for another seed.
    sensors = ideal_sensors()
    sensors["imu"]["gyroscope"] = {**IDEAL_IMU["gyroscope"], "turn_on_bias": 0.01}
    env = QuadsimEnv("Hover", observation="imu", scenario={"sensors": sensors})
    fleet = env.fleet
    biases = []
    for seed in (0, 1, 0):
        env.reset(seed=seed)
        offsets = []
        for _ in range(3):
            env.step(env.hover_action)
            gyro = fleet.onboard.readings[0, 0, L_GYRO : L_GYRO + 3]
            offsets.append(gyro - fleet.x[0, layout.QP_P : layout.QP_R + 1])
        np.testing.assert_allclose(offsets, [offsets[0]] * 3, rtol=0, atol=1e-15)
        biases.append(offsets[0])
    assert np.all(np.abs(biases[0]) > 1e-5) and np.all(np.abs(biases[1]) > 1e-5)
    np.testing.assert_array_equal(biases[0], biases[2])
    assert np.all(biases[0] != biases[1])


def test_noise_free_sensors_give_the_truths_observation_through_the_estimate():
    scenario = {"sensors": ideal_sensors(), "estimator": TIGHT}
    env = QuadsimEnv("Hover", observation="estimate", scenario=scenario)
    obs, _ = env.reset(seed=1)
    np.testing.assert_allclose(obs, _truth_observation(env)[0], rtol=0, atol=1e-6)
    rng = np.random.default_rng(1)
    gaps = []
    for _ in range(100):
        action = np.clip(env.hover_action + rng.uniform(-0.2, 0.2, 4), -1, 1)
        obs, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        assert not (terminated or truncated)
        gaps.append(np.abs(obs - _truth_observation(env)[0]))
    gap = np.max(gaps, axis=0)
    # Between fixes the filter integrates the IMU's samples held over a period of 10 ms
    # (the rotors' lag moves the thrust within it, the rate loop the rates): a tenth of
    # that period leaves a tenth of these errors (measured: 2.3 mm, 13 mm/s, 6e-3).
    assert gap[:3].max() < 5e-3, gap  # position (m)
    assert gap[3:6].max() < 0.03, gap  # velocity (m/s)
    assert gap[6:15].max() < 0.015, gap  # attitude (rotation matrix entries)
    assert gap[15:].max() < 1e-6, gap  # rates (rad/s): the bias known to be none; action


def test_the_estimates_observation_is_the_filters_and_the_inner_loops_fly_on_it():
    scenario = {"sensors": noisy_sensors()}
    on_estimate = QuadsimEnv("Hover", observation="estimate", scenario=scenario)
    on_truth = QuadsimEnv("Hover", scenario=scenario)
    on_estimate.reset(seed=4)
    on_truth.reset(seed=4)
    np.testing.assert_array_equal(on_estimate.fleet.x, on_truth.fleet.x)  # the same start
    for _ in range(50):
        obs, _, _, _, _ = on_estimate.step(on_estimate.hover_action)
        on_truth.step(on_truth.hover_action)
    episodes, onboard = on_estimate.unwrapped._episodes, on_estimate.fleet.onboard
    target = episodes.target[0]
    np.testing.assert_array_equal(obs[:3], (onboard.nominal[0, :3] - target).astype(np.float32))
    np.testing.assert_array_equal(obs[3:6], onboard.nominal[0, 3:6].astype(np.float32))
    np.testing.assert_array_equal(obs[15:18], onboard.flown_on[0, 9:12].astype(np.float32))
    truth = _truth_observation(on_estimate)[0]
    assert 1e-5 < np.abs(obs[:6] - truth[:6]).max() < 0.05
    # The rate loop of thrust_rates flew on the estimate's rates (its gyro, less its
    # bias): the flights part, by about the estimation error.
    gap = np.abs(on_estimate.fleet.x[0, :3] - on_truth.fleet.x[0, :3]).max()
    assert 1e-7 < gap < 0.05, gap


def rollout(env, seed: int, steps: int, actions: np.ndarray) -> np.ndarray:
    """Observations of ``steps`` steps from reset(seed), resetting after an end."""
    obs, _ = env.reset(seed=seed)
    seen = [obs]
    for k in range(steps):
        obs, _, terminated, truncated, _ = env.step(actions[k])
        seen.append(obs)
        if terminated or truncated:
            seen.append(env.reset()[0])
    return np.array(seen)


@pytest.mark.parametrize("observation", ["imu", "estimate"])
def test_a_seed_repeats_its_observations_bit_for_bit(observation):
    actions = np.random.default_rng(2).uniform(-0.3, 0.3, (80, 4)).astype(np.float32)
    env = QuadsimEnv("Hover", observation=observation, max_episode_steps=30,
                     scenario={"sensors": noisy_sensors()})  # fmt: skip
    first = rollout(env, 7, 80, actions)
    again = rollout(env, 7, 80, actions)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, rollout(env, 8, 80, actions))


def test_the_vector_env_is_the_single_envs_bit_for_bit_observing_the_estimate():
    n = 3
    keywords = {"observation": "estimate", "max_episode_steps": 15,
                "scenario": {"sensors": noisy_sensors()}}  # fmt: skip
    envs = QuadsimVectorEnv("Hover", n, **keywords)
    singles = [QuadsimEnv("Hover", **keywords) for _ in range(n)]
    obs = envs.reset(seed=20)[0]
    np.testing.assert_array_equal(obs, [s.reset(seed=20 + i)[0] for i, s in enumerate(singles)])
    rng = np.random.default_rng(5)
    ended = [False] * n
    for _ in range(40):
        actions = rng.uniform(-0.3, 0.3, (n, 4)).astype(np.float32)
        obs, rewards, _, _, _ = envs.step(actions)
        for i, single in enumerate(singles):
            if ended[i]:
                expected, reward, done, cut = single.reset()[0], 0.0, False, False
            else:
                expected, reward, done, cut, _ = single.step(actions[i])
            ended[i] = done or cut
            np.testing.assert_array_equal(obs[i], expected)
            assert rewards[i] == reward


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"observation": "gps"}, "observation must be one of"),
        ({"observation": 2}, "observation must be one of"),
        ({"observation": "imu"}, r"observation = 'imu': the scenario fits no \[sensors.imu\]"),
        ({"observation": "estimate", "scenario": {"sensors": {"imu": {"rate": 100.0}}}},
         r"observation = 'estimate': the ESKF needs a position source"),
        ({"observation": "imu", "scenario": {"sensors": {"imu": {"rate": 500.0}}}},
         "sensors.imu.rate: 500 Hz; an environment samples its IMU at the control rate"),
        ({"observation": "imu", "scenario": {"sensors": {
            "imu": {"rate": 100.0}, "gps": {"rate": 40.0}}}},
         "sensors.gps.rate: 40 Hz must divide the control rate 100 Hz"),
        ({"observation": "estimate", "scenario": {"sensors": {
            "imu": {"rate": 100.0}, "mocap": {"rate": 100.0, "latency": 0.015}}}},
         "sensors.mocap.latency: 0.015 s must be a whole number of control periods"),
        ({"observation": "imu", "scenario": {"sensors": noisy_sensors(),
                                             "estimator": {"type": "eskf"}}},
         "observation = 'imu': estimator.type = 'eskf'"),
    ],
)  # fmt: skip
def test_bad_observations_and_missing_sensors_are_refused_naming_the_key(keywords, message):
    with pytest.raises(ValueError, match=message):
        QuadsimEnv("Hover", **keywords)


def test_the_truths_observation_keeps_no_onboard_arrays():
    env = QuadsimEnv("Hover", scenario={"sensors": noisy_sensors()})
    assert env.fleet.observation == "truth" and env.fleet.onboard.nominal.shape[0] == 0
    assert env.observation_space.shape == (22,)


@pytest.mark.parametrize("estimator", ["mahony", "mekf"])
def test_an_attitude_filters_estimate_is_its_attitude_and_the_true_position(estimator):
    """The attitude filters estimate no position: the observation's position and velocity
    are the truth's, its attitude the filter's (mekf.Q_AT ...), its rates the controlled
    state's; check_env passes, and no position sensor is needed."""
    scenario = {"sensors": {"imu": {"rate": 100.0, "gyroscope": {"turn_on_bias": 0.01}}},
                "estimator": {"type": estimator, "initial_attitude_std": 0.02}}  # fmt: skip
    made = gymnasium.make("quadsim/Hover-v0", observation="estimate", scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(made.unwrapped)
    assert [str(w.message) for w in caught] == []
    env = made.unwrapped
    env.reset(seed=3)
    for _ in range(30):
        obs, _, _, _, _ = env.step(env.hover_action)
    onboard = env.fleet.onboard
    assert onboard.nominal.shape[1] == 7
    truth = _truth_observation(env)[0]
    np.testing.assert_array_equal(obs[:6], truth[:6])
    # The attitude is the filter's, off the truth by its error (the matrix entries 6-14):
    # degrees, for an accelerometer reads a multirotor's thrust, not its tilt, while the
    # episode's start tilt is flown off (docs/estimation.md, "On an attitude filter").
    R = _quaternion_to_matrix(onboard.nominal[0, :4]).reshape(-1).astype(np.float32)
    np.testing.assert_allclose(obs[6:15], R, atol=1e-6)
    assert 1e-5 < np.abs(obs[6:15] - truth[6:15]).max() < 0.5
