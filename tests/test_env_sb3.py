"""Same-step autoreset of the vector env, and the Stable-Baselines3 adapter (quadsim.envs.sb3).

Neither PyTorch nor SB3 is needed: without SB3 the adapter is built on a stand-in of SB3 2.x's
``VecEnv`` base class (the part of stable_baselines3/common/vec_env/base_vec_env.py that the
adapter relies on), put into ``sys.modules``; with SB3 installed, on the real one.
"""

from __future__ import annotations

import abc
import importlib.util
import sys
import types

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import quadsim.envs  # noqa: F401 - registers the ids
from quadsim.envs import sb3_vec_env
from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv
from quadsim.envs.sb3 import MISSING_SB3
from quadsim.envs.tasks import TASKS

N = 6
#: Short episodes, so that a few dozen steps go through several ends of both kinds.
LENGTH = 24
SEED = 20
#: Rotor speeds: full and random ones spin a vehicle out of its bounds within 0.2 s.
MODE = "rotor_speeds"


def episode_actions(seed: int = 3) -> np.ndarray:
    """The action of each vehicle at each step of its episodes (N, LENGTH, 4): the even
    vehicles' episodes end early (terminated: one rotor at full speed, the others at random
    speeds), the odd ones' at LENGTH steps (truncated: near the hover action)."""
    rng = np.random.default_rng(seed)
    hover = QuadsimEnv("Hover", action_mode=MODE).hover_action
    actions = hover + rng.uniform(-0.1, 0.1, (N, LENGTH, 4))
    actions[::2] = rng.uniform(-1.0, 1.0, (N // 2, LENGTH, 4))
    actions[::2, :, 0] = 1.0
    return np.clip(actions, -1.0, 1.0).astype(np.float32)


def same_step_episodes(env, actions: np.ndarray, steps: int):
    """Each vehicle's episodes flown by a same-step vector env: (observations, rewards,
    (terminated, truncated), final info) per episode, and the restarts' infos."""
    obs, _ = env.reset(seed=SEED)
    episodes = [[] for _ in range(N)]
    current = [([obs[i]], []) for i in range(N)]
    k = np.zeros(N, dtype=int)
    restarts = []
    for _ in range(steps):
        obs, rewards, terminated, truncated, infos = env.step(actions[np.arange(N), k])
        k += 1
        ended = terminated | truncated
        np.testing.assert_array_equal(infos.get("_final_obs", np.zeros(N, bool)), ended)
        for i in range(N):
            seen, paid = current[i]
            paid.append(rewards[i])
            if ended[i]:
                seen.append(infos["final_obs"][i])
                final = {key: infos["final_info"][key][i] for key in ("t", "status", "waypoint")}
                episodes[i].append((seen, paid, (terminated[i], truncated[i]), final))
                current[i] = ([obs[i]], [])
                restarts.append((i, len(episodes[i]), {key: infos[key][i] for key in
                                                       ("t", "status", "waypoint")}))  # fmt: skip
                k[i] = 0
            else:
                seen.append(obs[i])
    return episodes, restarts


def next_step_episodes(env, actions: np.ndarray, steps: int):
    """As :func:`same_step_episodes`, flown by a next-step vector env (the restart step's
    observation starts the next episode; its action is ignored)."""
    obs, _ = env.reset(seed=SEED)
    episodes = [[] for _ in range(N)]
    current = [([obs[i]], []) for i in range(N)]
    k = np.zeros(N, dtype=int)
    pending = np.zeros(N, dtype=bool)
    restarts = []
    for _ in range(steps):
        obs, rewards, terminated, truncated, infos = env.step(actions[np.arange(N), k % LENGTH])
        assert "final_obs" not in infos
        for i in range(N):
            if pending[i]:
                assert (rewards[i], terminated[i], truncated[i]) == (0.0, False, False)
                current[i] = ([obs[i]], [])
                restarts.append((i, len(episodes[i]), {key: infos[key][i] for key in
                                                       ("t", "status", "waypoint")}))  # fmt: skip
                k[i], pending[i] = 0, False
                continue
            seen, paid = current[i]
            seen.append(obs[i])
            paid.append(rewards[i])
            k[i] += 1
            if terminated[i] or truncated[i]:
                final = {key: infos[key][i] for key in ("t", "status", "waypoint")}
                episodes[i].append((seen, paid, (terminated[i], truncated[i]), final))
                pending[i] = True
    return episodes, restarts


def single_episodes(i: int, actions: np.ndarray, count: int):
    """The first ``count`` episodes of a single env reset with seed SEED + i."""
    env = QuadsimEnv("Hover", max_episode_steps=LENGTH, action_mode=MODE)
    obs, _ = env.reset(seed=SEED + i)
    episodes = []
    while len(episodes) < count:
        seen, paid = [obs], []
        for k in range(LENGTH):
            obs, reward, terminated, truncated, info = env.step(actions[i, k])
            seen.append(obs)
            paid.append(reward)
            if terminated or truncated:
                break
        final = {"t": info["t"], "waypoint": info["waypoint"]}
        episodes.append((seen, paid, (terminated, truncated), final))
        obs, _ = env.reset()
    return episodes


def assert_same_episodes(got, expected, count: int) -> None:
    for (seen, paid, flags, final), (seen_, paid_, flags_, final_) in zip(
        got[:count], expected[:count], strict=True
    ):
        np.testing.assert_array_equal(np.array(seen), np.array(seen_))
        np.testing.assert_array_equal(np.array(paid), np.array(paid_))
        assert tuple(map(bool, flags)) == tuple(map(bool, flags_))
        assert all(final[key] == final_[key] for key in final_)


def vector(mode, num_envs: int = N, **keywords) -> QuadsimVectorEnv:
    return gymnasium.make_vec(
        "quadsim/Hover-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
        autoreset_mode=mode, max_episode_steps=LENGTH, action_mode=MODE, **keywords,
    )  # fmt: skip


def test_same_step_starts_the_episodes_next_step_would_start_and_the_single_env_flies():
    actions = episode_actions()
    same, same_restarts = same_step_episodes(vector(AutoresetMode.SAME_STEP), actions, 80)
    following, next_restarts = next_step_episodes(vector("NextStep"), actions, 90)
    kinds = [flags for vehicle in same for _, _, flags, _ in vehicle]
    assert any(t for t, _ in kinds) and any(c for _, c in kinds)  # both kinds of ends
    for i in range(N):
        count = min(len(same[i]), len(following[i]))
        assert count >= 3  # several autoresets of each vehicle compared
        assert_same_episodes(same[i], following[i], count)
        assert_same_episodes(same[i], single_episodes(i, actions, count), count)
    # The infos of a vehicle just restarted are its new episode's, as next-step mode gives.
    expected = {(i, n): info for i, n, info in next_restarts}
    compared = [(info, expected[i, n]) for i, n, info in same_restarts if (i, n) in expected]
    assert len(compared) >= 3 * N
    for info, info_ in compared:
        assert info == info_ and info["t"] == 0.0


def test_same_step_infos_are_those_sync_vector_env_builds():
    envs = {}
    for mode in ("SameStep", "NextStep"):
        envs[mode] = vector(mode, num_envs=3)
        envs[mode].reset(seed=1)
        # Vehicle 1 out of the box (x beyond 3 m): its episode ends at the next step.
        envs[mode].fleet.place(np.array([1]), np.array([[3.5, 0.0, 1.0] + [0.0] * 9]))
    hover = np.repeat(envs["SameStep"].hover_action[None], 3, axis=0)
    obs, rewards, terminated, truncated, infos = envs["SameStep"].step(hover)
    last, rewards_, terminated_, truncated_, infos_ = envs["NextStep"].step(hover)
    ended = np.array([False, True, False])
    np.testing.assert_array_equal(terminated, ended)
    np.testing.assert_array_equal(rewards, rewards_)  # the step's, not the new start's
    np.testing.assert_array_equal(terminated, terminated_)
    np.testing.assert_array_equal(truncated, truncated_)
    for key in ("_final_obs", "_final_info"):
        assert infos[key].dtype == bool
        np.testing.assert_array_equal(infos[key], ended)
    assert infos["final_obs"].dtype == object and infos["final_obs"].shape == (3,)
    assert infos["final_obs"][0] is None and infos["final_obs"][2] is None
    np.testing.assert_array_equal(infos["final_obs"][1], last[1])  # the last observation
    np.testing.assert_array_equal(obs[[0, 2]], last[[0, 2]])
    assert not np.array_equal(obs[1], last[1])  # the new episode's start
    final = infos["final_info"]
    assert set(final) == {"t", "_t", "status", "_status", "waypoint", "_waypoint"}
    for key in ("t", "status", "waypoint"):
        np.testing.assert_array_equal(final[f"_{key}"], ended)
        assert final[key].dtype == infos_[key].dtype
        assert final[key][0] == 0 and final[key][2] == 0 and final[key][1] == infos_[key][1]
        assert infos[key][0] == infos_[key][0] and infos[key][2] == infos_[key][2]
    assert final["t"][1] == pytest.approx(envs["SameStep"].fleet.period)
    assert infos["t"][1] == 0.0 and infos["waypoint"][1] == 0
    # The next step is an ordinary one for every vehicle.
    _, _, terminated, _, infos = envs["SameStep"].step(hover)
    assert not terminated.any() and "final_obs" not in infos


def test_a_restart_leaves_the_other_vehicles_as_their_step_left_them():
    # Vehicle 0 reaches its first waypoint (a bonus, and its target moves on after it was
    # observed) in the step that ends vehicle 1's episode (out of the box).
    envs = {}
    for mode in ("SameStep", "NextStep"):
        envs[mode] = gymnasium.make_vec(TASKS["Waypoints"].id, num_envs=2,
                                        vectorization_mode="vector_entry_point",
                                        autoreset_mode=mode)  # fmt: skip
        envs[mode].reset(seed=2)
        first = envs[mode].unwrapped._episodes.task.waypoints[0]
        envs[mode].fleet.place(np.arange(2), np.array([list(first) + [0.0] * 9,
                                                       [3.5, 0.0, 1.0] + [0.0] * 9]))  # fmt: skip
    hover = np.repeat(envs["SameStep"].hover_action[None], 2, axis=0)
    obs, rewards, terminated, truncated, infos = envs["SameStep"].step(hover)
    obs_, rewards_, terminated_, truncated_, infos_ = envs["NextStep"].step(hover)
    assert rewards[0] > 10.0 and infos["waypoint"][0] == infos_["waypoint"][0] == 1
    assert terminated[1]
    np.testing.assert_array_equal(obs[0], obs_[0])
    np.testing.assert_array_equal(rewards, rewards_)
    np.testing.assert_array_equal(terminated, terminated_)
    np.testing.assert_array_equal(truncated, truncated_)


def test_the_mode_is_the_instances_own_and_takes_the_enum_or_its_value():
    same = QuadsimVectorEnv("Hover", 2, autoreset_mode="SameStep")
    following = QuadsimVectorEnv("Hover", 2)
    enum = QuadsimVectorEnv("Hover", 2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert enum.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert following.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert QuadsimVectorEnv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP


@pytest.mark.parametrize(
    "mode", ["same_step", "SAME_STEP", "Disabled", AutoresetMode.DISABLED, 1, None, True]
)
def test_an_unknown_autoreset_mode_is_a_value_error_naming_the_keyword_and_choices(mode):
    with pytest.raises(ValueError, match=r"autoreset_mode must be .*NEXT_STEP.*SAME_STEP.*got"):
        QuadsimVectorEnv("Hover", 2, autoreset_mode=mode)


# --- The SB3 adapter ------------------------------------------------------------------------


class StandInVecEnv(abc.ABC):
    """SB3 2.x's ``VecEnv`` base class, as far as the adapter relies on it."""

    def __init__(self, num_envs, observation_space, action_space):
        self.num_envs = num_envs
        self.observation_space, self.action_space = observation_space, action_space
        self.reset_infos = [{} for _ in range(num_envs)]
        self._seeds = [None for _ in range(num_envs)]
        self._options = [{} for _ in range(num_envs)]
        self.render_mode = self.get_attr("render_mode")[0]

    def _reset_seeds(self):
        self._seeds = [None for _ in range(self.num_envs)]

    def _reset_options(self):
        self._options = [{} for _ in range(self.num_envs)]

    def seed(self, seed=None):
        self._seeds = [seed + i for i in range(self.num_envs)]
        return self._seeds

    def step(self, actions):
        self.step_async(actions)
        return self.step_wait()

    def _get_indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    @abc.abstractmethod
    def reset(self): ...

    @abc.abstractmethod
    def step_async(self, actions): ...

    @abc.abstractmethod
    def step_wait(self): ...

    @abc.abstractmethod
    def close(self): ...

    @abc.abstractmethod
    def get_attr(self, attr_name, indices=None): ...

    @abc.abstractmethod
    def set_attr(self, attr_name, value, indices=None): ...

    @abc.abstractmethod
    def env_method(self, method_name, *method_args, indices=None, **method_kwargs): ...

    @abc.abstractmethod
    def env_is_wrapped(self, wrapper_class, indices=None): ...


@pytest.fixture
def vec_env_base(monkeypatch):
    """SB3's VecEnv class: the real one if SB3 is installed, else the stand-in."""
    if importlib.util.find_spec("stable_baselines3") is not None:
        from stable_baselines3.common.vec_env import VecEnv

        return VecEnv
    for name in ("stable_baselines3", "stable_baselines3.common"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    module = types.ModuleType("stable_baselines3.common.vec_env")
    module.VecEnv = StandInVecEnv
    monkeypatch.setitem(sys.modules, "stable_baselines3.common.vec_env", module)
    return StandInVecEnv


def test_the_adapter_steps_as_sb3_dummy_vec_env_does(vec_env_base):
    actions = episode_actions()
    # A mass drawn per episode: the infos of an episode that ended and of the next differ.
    random = {"vehicle.mass": {"uniform": [-0.1, 0.1], "relative": True}}
    venv = sb3_vec_env(vector("SameStep", randomize=random))
    reference = vector("SameStep", randomize=random)
    assert isinstance(venv, vec_env_base) and venv.num_envs == N and venv.render_mode is None
    assert venv.observation_space == reference.single_observation_space
    assert venv.action_space == reference.single_action_space
    assert venv.seed(SEED) == [SEED + i for i in range(N)]
    obs = venv.reset()
    expected, infos = reference.reset(seed=SEED)
    np.testing.assert_array_equal(obs, expected)
    assert [info["t"] for info in venv.reset_infos] == [0.0] * N
    k = np.zeros(N, dtype=int)
    kinds = {"terminated": 0, "truncated": 0}
    for _ in range(50):
        step_actions = actions[np.arange(N), k]
        obs, rewards, dones, step_infos = venv.step(step_actions)
        expected, rewards_, terminated, truncated, infos = reference.step(step_actions)
        np.testing.assert_array_equal(obs, expected)
        assert rewards.dtype == np.float32 and dones.dtype == bool
        np.testing.assert_array_equal(rewards, rewards_.astype(np.float32))
        np.testing.assert_array_equal(dones, terminated | truncated)
        assert len(step_infos) == N
        for i, info in enumerate(step_infos):
            assert info["TimeLimit.truncated"] == bool(truncated[i] and not terminated[i])
            if dones[i]:
                np.testing.assert_array_equal(info["terminal_observation"],
                                              infos["final_obs"][i])  # fmt: skip
                assert not np.array_equal(info["terminal_observation"], obs[i])
                final = infos["final_info"]
                assert info["t"] == final["t"][i] > 0.0  # the last step's
                mass = info["parameters"]["vehicle.mass"]
                assert mass == final["parameters"]["vehicle.mass"][i]
                assert venv.reset_infos[i]["t"] == infos["t"][i] == 0.0  # the new episode's
                drawn = venv.reset_infos[i]["parameters"]["vehicle.mass"]
                assert drawn == infos["parameters"]["vehicle.mass"][i] != mass
                kinds["terminated" if terminated[i] else "truncated"] += 1
            else:
                assert "terminal_observation" not in info and info["t"] == infos["t"][i]
        k = np.where(dones, 0, k + 1)
    assert kinds["terminated"] > 0 and kinds["truncated"] > 0


def test_the_adapter_reads_and_calls_the_vector_env(vec_env_base):
    vector_env = vector("SameStep", num_envs=3)
    venv = sb3_vec_env(vector_env)
    assert venv.get_attr("num_envs") == [3, 3, 3] and venv.get_attr("num_envs", 1) == [3]
    venv.set_attr("marker", 7)
    assert vector_env.marker == 7 and venv.get_attr("marker", [0, 2]) == [7, 7]
    obs = venv.env_method("reset", seed=4, indices=[0])
    assert len(obs) == 1
    np.testing.assert_array_equal(obs[0][0], vector_env.reset(seed=4)[0])
    assert venv.env_is_wrapped(gymnasium.Wrapper) == [False, False, False]
    venv.close()


def test_the_adapter_makes_a_same_step_env_from_an_id(vec_env_base):
    venv = sb3_vec_env("quadsim/Hover-v0", num_envs=2, max_episode_steps=5)
    assert venv.num_envs == 2
    assert venv.vector_env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    venv.reset()
    dones = [venv.step(np.zeros((2, 4), np.float32))[2] for _ in range(5)]
    assert not dones[3].any() and dones[4].all()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: sb3_vec_env(vector("NextStep", num_envs=2)), "SAME_STEP"),
        (lambda: sb3_vec_env("quadsim/Hover-v0", num_envs=2, autoreset_mode="NextStep"),
         "SAME_STEP"),
        (lambda: sb3_vec_env(vector("SameStep", num_envs=2), num_envs=3), "for an id"),
        (lambda: sb3_vec_env(QuadsimEnv("Hover")), "vector environment or an id"),
    ],
)  # fmt: skip
def test_the_adapter_refuses_what_it_cannot_step(vec_env_base, make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_without_sb3_the_adapter_says_in_one_line_what_to_install(monkeypatch):
    for name in ("stable_baselines3", "stable_baselines3.common",
                 "stable_baselines3.common.vec_env"):  # fmt: skip
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ImportError) as raised:
        sb3_vec_env("quadsim/Hover-v0", num_envs=2)
    assert str(raised.value) == MISSING_SB3 and "\n" not in MISSING_SB3
    assert MISSING_SB3.endswith("pip install stable-baselines3")
