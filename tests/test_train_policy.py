"""examples/train_policy.py: the cross-entropy method learns to hover, to visit waypoints and
to track a figure-eight, and its files replay.

The example runs shortened (``--quick``: 20 generations of 64 candidates x 2
episodes of 200 steps, about 6 s once compiled) through its own functions, on
one numba thread (the environments' ``threads`` keyword): the Hover task whole (its
files and their replay), the Waypoints and Track tasks' training and judgement.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import quadsim.envs  # noqa: F401  (registers the environments)
from quadsim.envs.tasks import TASKS
from quadsim.io.scenario_file import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_policy.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("train_policy", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    # Registered before it runs: its dataclasses look their module up by name.
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.fixture(scope="module")
def quick(example, tmp_path_factory):
    out = tmp_path_factory.mktemp("train_policy")
    return example.run(example.parse_args(["--quick", "--out", str(out)])), out


def _yaw(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_features_do_not_see_the_heading(example):
    # The same flight turned about the vertical: the errors turn with it.
    rng = np.random.default_rng(1)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(0.2), -math.sin(0.2)],
                     [0.0, math.sin(0.2), math.cos(0.2)]])  # fmt: skip
    position, velocity, rates = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    rows = []
    for psi in (0.0, 1.0, -2.5):
        turn = _yaw(psi)
        rotation = turn @ tilt
        rows.append(np.concatenate([turn @ position, turn @ velocity, rotation.ravel(), rates,
                                    np.zeros(4)]))  # fmt: skip
    feats = example.features(np.array(rows))
    assert feats.shape == (3, example.N_FEATURES)
    np.testing.assert_allclose(feats[1], feats[0], atol=1e-12)
    np.testing.assert_allclose(feats[2], feats[0], atol=1e-12)
    # Level: the tilt entries vanish; tilted by 0.2 rad in roll, the Earth's z axis
    # leans in body y by sin(0.2).
    assert feats[0, 6] == pytest.approx(0.0, abs=1e-12)
    assert feats[0, 7] == pytest.approx(math.sin(0.2))


@pytest.mark.parametrize("hidden", [0, 3])
def test_zero_parameters_give_the_hover_action(example, hidden):
    n = example.parameter_count(hidden)
    assert n == (48 if hidden == 0 else 12 * 3 + 4 * 4)
    hover = np.array([-0.06, 0.0, 0.0, 0.0])
    feats = np.random.default_rng(0).normal(size=(2, 5, example.N_FEATURES))
    theta = np.zeros((2, n))
    theta[1, -4:] = [0.5, 0.0, 0.0, -50.0]  # the output biases: tanh, then clipped
    actions = example.policy_actions(theta, feats, hidden, hover)
    assert actions.shape == (2, 5, 4)
    np.testing.assert_array_equal(actions[0], np.broadcast_to(hover, (5, 4)))
    np.testing.assert_allclose(actions[1, :, 0], -0.06 + math.tanh(0.5))
    np.testing.assert_array_equal(actions[1, :, 3], -1.0)


def test_vector_env_takes_one_seed_per_vehicle():
    keywords = {"vehicle": "crazyflie2", "action_mode": "thrust_rates", "threads": 1}
    envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=3,
                              vectorization_mode="vector_entry_point", **keywords)  # fmt: skip
    obs, _ = envs.reset(seed=[5, 5, 9])
    single = gymnasium.make("quadsim/Hover-v0", **keywords)
    np.testing.assert_array_equal(obs[0], single.reset(seed=5)[0])
    np.testing.assert_array_equal(obs[1], obs[0])
    np.testing.assert_array_equal(obs[2], single.reset(seed=9)[0])
    assert not np.array_equal(obs[2], obs[0])
    # One int: vehicle i flies the single env's episodes of seed s + i.
    obs, _ = envs.reset(seed=4)
    np.testing.assert_array_equal(obs[1], single.reset(seed=5)[0])
    with pytest.raises(ValueError, match="expected 3 seeds"):
        envs.reset(seed=[1, 2])


def test_threads_keyword_changes_nothing_but_the_threads():
    flights = []
    for threads in (None, 1):
        envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=20, threads=threads,
                                  vectorization_mode="vector_entry_point")  # fmt: skip
        obs, _ = envs.reset(seed=3)
        rewards = [envs.step(np.tile(envs.hover_action, (20, 1)))[1] for _ in range(30)]
        flights.append((obs, np.array(rewards), envs.fleet.x.copy()))
    for one, other in zip(flights[0], flights[1], strict=True):
        np.testing.assert_array_equal(one, other)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads must be a whole number"):
            gymnasium.make_vec("quadsim/Hover-v0", num_envs=2, threads=bad,
                               vectorization_mode="vector_entry_point")  # fmt: skip


def test_training_beats_the_hover_action(quick):
    summary, _ = quick
    history = summary.training.history
    assert len(history) == 20
    first, last = history[0], history[-1]
    # The first generation's candidates are mostly worse than hovering (they crash
    # within a second); a learner that kept the Gaussian's mean where it started
    # would end near the hover action's return (about 45 of 200), one that kept the
    # worst candidates lower still.
    assert last.mean > first.mean + 40.0
    assert last.mean > summary.hover_return
    assert summary.policy_return > summary.hover_return + 30.0
    assert summary.policy_return <= 200.0


@pytest.mark.parametrize(("task", "steps"), [("Waypoints", 400), ("Track", 200)])
def test_training_beats_the_hover_action_on_the_other_tasks(example, task, steps):
    # The --quick run's training and judgement (no files): the same policy, whose
    # inputs are the errors to the task's moving target. Waypoints' episodes are longer:
    # its reward is small until the first waypoint is near (the route left is 3.2 m).
    envs = example.make_envs(1, steps, task=task)
    assert envs.spec.id == TASKS[task].id
    envs.close()
    training = example.train(20, 64, 2, seed=0, steps=steps, task=task, progress=None)
    first, last = training.history[0], training.history[-1]
    policy, hover = example.compare_with_hover(training.theta, 0, 16, steps, task=task)
    # Measured (seed 0): Waypoints 0.2 -> 10.2 over the generations, the policy 19.9 on
    # unseen starts against 1.3 for the hover action; Track 8.4 -> 64.7, 66.6 against
    # 49.9 (which holds the start while the figure-eight ramps up).
    assert last.mean > first.mean + 5.0
    assert policy > hover + 10.0
    assert policy <= steps + (40.0 if task == "Waypoints" else 0.0)  # 10 per waypoint
    # The hover action's figure is the task's: flown again by the single env, step by step.
    env = gymnasium.make(TASKS[task].id, vehicle="crazyflie2", action_mode="thrust_rates",
                         threads=1, max_episode_steps=steps)  # fmt: skip
    returns = []
    for seed in example.EVAL_SEED + np.arange(16):
        env.reset(seed=int(seed))
        total, ended = 0.0, False
        while not ended:
            _, reward, terminated, truncated, _ = env.step(env.unwrapped.hover_action)
            total, ended = total + reward, terminated or truncated
        returns.append(total)
    assert hover == pytest.approx(np.mean(returns), rel=1e-6)


def test_a_bad_task_is_refused_by_the_parser(example, capsys):
    with pytest.raises(SystemExit) as stopped:
        example.parse_args(["--task", "Loop"])
    assert stopped.value.code == 2
    assert "invalid choice: 'Loop'" in capsys.readouterr().err
    assert example.parse_args(["--task", "Track"]).out == Path("out/train_track")


def test_files_are_written_and_the_replay_agrees(example, quick):
    summary, out = quick
    with np.load(out / "policy.npz") as data:
        theta, hidden = data["theta"], int(data["hidden"])
        assert data["mean_return"].shape == (20,)
    assert hidden == 0 and theta.shape == (example.parameter_count(0),)
    np.testing.assert_array_equal(theta, summary.training.theta)
    png = (out / "learning_curve.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 5000
    assert not list(out.glob(".*.tmp"))

    spec = load_scenario(out / "policy_flight.toml")
    assert spec.options.controller == "none" and spec.options.open_loop.kind == "thrust_rates"
    assert spec.options.attitude == "quaternion"
    flight = summary.flight
    table = np.asarray(spec.options.open_loop.table)
    assert table.shape == (flight.physical.shape[0], 5)
    np.testing.assert_array_equal(table[:, 1:], flight.physical)
    np.testing.assert_allclose(table[:, 0], np.arange(table.shape[0]) * 0.01, atol=1e-9)
    for name in ("trajectory.csv", "responses.png", "run.json"):
        assert (out / "flight" / name).stat().st_size > 0

    assert flight.ended == "truncated" and flight.physical.shape[0] == 200
    assert summary.replay.status == 0 and summary.replay.duration == pytest.approx(2.0)
    # The same model stepped by the same kernels, without wind: the positions agree.
    assert summary.replay.max_difference < 1e-6
    assert flight.reward > 50.0


def test_load_policy_flies_a_single_env(example, quick):
    _, out = quick
    act = example.load_policy(out / "policy.npz")
    env = gymnasium.make("quadsim/Hover-v0", vehicle="crazyflie2", action_mode="thrust_rates",
                         threads=1)  # fmt: skip
    obs, _ = env.reset(seed=example.EVAL_SEED)
    action = act(obs)
    assert action.shape == (4,) and action.dtype == np.float32
    assert env.action_space.contains(action)
    total = 0.0
    for _ in range(200):
        obs, reward, terminated, _, _ = env.step(act(obs))
        total += reward
        assert not terminated
    # The vector env's flight of the same start, within the float32 rounding of the actions.
    with np.load(out / "policy.npz") as data:
        theta = data["theta"]
    assert total == pytest.approx(example.fly_policy(theta, 0, example.EVAL_SEED, 200).reward,
                                  rel=1e-4)  # fmt: skip
