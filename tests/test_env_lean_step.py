"""The vector environment's lean step (issue 29, item 2): the actions checked and mapped in
one compiled pass, nothing changed by a refused action, ``copy=False`` returning the
environment's own arrays, no array of the vehicles' size made per step, and the same
episodes whatever the number of parts the step splits the vehicles into."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv  # noqa: E402


def _hover(envs) -> np.ndarray:
    return np.tile(envs.hover_action, (envs.num_envs, 1)).astype(np.float32)


def _assert_same(a, b) -> None:
    for x, y in zip(a[:4], b[:4], strict=True):
        np.testing.assert_array_equal(x, y)
    _assert_same_infos(a[4], b[4])


def _assert_same_infos(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], dict):  # the randomised parameters, by path
            _assert_same_infos(a[key], b[key])
        else:
            np.testing.assert_array_equal(a[key], b[key])


@pytest.mark.parametrize("bad", [np.nan, 1.5, -np.inf])
def test_a_refused_action_changes_nothing_even_with_restarts_pending(bad):
    # Every episode is truncated after one step, so the next step restarts every vehicle:
    # the action is refused before any of them restarts or moves.
    envs, twin = (QuadsimVectorEnv("Hover", 3, max_episode_steps=1) for _ in range(2))
    hover = _hover(envs)
    for e in (envs, twin):
        e.reset(seed=4)
        assert e.step(hover)[3].all()
    x, autoreset = envs.fleet.x.copy(), envs._autoreset.copy()
    actions = hover.copy()
    actions[1, 2] = bad
    refused = r"action: every entry must be finite and within \[-1, 1\]"
    with pytest.raises(ValueError, match=refused):
        envs.step(actions)
    np.testing.assert_array_equal(envs.fleet.x, x)
    np.testing.assert_array_equal(envs._autoreset, autoreset)
    for _ in range(3):
        _assert_same(envs.step(hover), twin.step(hover))
    single = QuadsimEnv("Hover")
    single.reset(seed=0)
    with pytest.raises(ValueError, match="every entry must be finite"):
        single.step(actions[1])


def test_the_rows_are_the_action_map_of_the_clipped_actions_whatever_the_dtype():
    envs = QuadsimVectorEnv("Hover", 4)
    envs.reset(seed=1)
    rng = np.random.default_rng(2)
    actions = rng.uniform(-1.0, 1.0, (4, 4))
    actions[0, 0] = 1.0 + 5e-7  # a rounding's worth beyond: taken, clipped
    actions[3, 1] = -1.0 - 9e-7
    fleet, episodes = envs.fleet, envs._episodes
    rows = []
    for given in (actions, actions.astype(np.float32), np.asfortranarray(actions),
                  actions[:, ::-1][:, ::-1], np.round(actions).astype(np.int64)):  # fmt: skip
        envs.reset(seed=1)
        envs.step(given)
        expected = np.clip(np.asarray(given, dtype=float), -1.0, 1.0)
        np.testing.assert_array_equal(episodes.action, expected)
        # Fleet.physical is the map in numpy: the compiled pass wrote the same rows.
        np.testing.assert_array_equal(fleet._rows, fleet.physical(expected))
        rows.append(fleet._rows.copy())
    np.testing.assert_array_equal(rows[0], rows[2])
    np.testing.assert_array_equal(rows[0], rows[3])
    assert rows[0][0, 0] == fleet.physical(np.ones((4, 4)))[0, 0]
    assert not np.array_equal(rows[0], rows[1])  # float32 rounds the actions


def test_copy_false_returns_the_envs_own_arrays_and_the_same_numbers():
    copied, own = QuadsimVectorEnv("Hover", 8), QuadsimVectorEnv("Hover", 8, copy=False)
    obs_c, _ = copied.reset(seed=3)
    obs_o, info_o = own.reset(seed=3)
    np.testing.assert_array_equal(obs_c, obs_o)
    assert obs_o is own._episodes.obs and info_o["status"] is own.fleet.status
    assert not np.shares_memory(obs_c, copied._episodes.obs)
    rng = np.random.default_rng(5)
    first = None
    for k in range(40):
        actions = np.clip(_hover(own) + rng.uniform(-0.3, 0.3, (8, 4)), -1, 1)
        step_c, step_o = copied.step(actions), own.step(actions)
        _assert_same(step_c, step_o)
        assert step_o[0] is own._episodes.obs and step_o[1] is own._episodes.reward
        assert step_o[2] is own._episodes.terminated and step_o[3] is own._episodes.truncated
        first = step_o[0] if k == 0 else first
        np.testing.assert_allclose(step_o[4]["t"], (k + 1) * 0.01, rtol=1e-12)  # 100 Hz
    # The first step's observations were overwritten in place by every step since.
    np.testing.assert_array_equal(first, step_c[0])
    with pytest.raises(ValueError, match='copy must be True or False, got "no"'):
        QuadsimVectorEnv("Hover", 2, copy="no")


def _step_peak(n: int) -> int:
    """The most memory (bytes) tracemalloc sees made at once in one step of ``n`` vehicles
    hovering (no episode ending), ``copy=False``, on one numba thread (so that one block's
    scratch is alive at a time, whatever the threads' timing)."""
    envs = QuadsimVectorEnv("Hover", n, copy=False, threads=1)
    envs.reset(seed=0)
    hover = _hover(envs)
    for _ in range(3):  # compiled, and any first-call allocation made
        envs.step(hover)
    tracemalloc.start()
    try:
        peaks = []
        for _ in range(5):
            tracemalloc.reset_peak()
            before = tracemalloc.get_traced_memory()[0]
            _, _, terminated, truncated, _ = envs.step(hover)
            peaks.append(tracemalloc.get_traced_memory()[1] - before)
    finally:
        tracemalloc.stop()
    assert not (terminated | truncated).any()  # no restart in the steps measured
    return max(peaks)


def test_a_step_makes_no_array_of_the_vehicles_size_with_copy_false():
    # What a step makes does not grow with the vehicles: the compiled kernel's scratch for
    # the block it flies, the infos' dict. A byte per vehicle more at 4096 than at 256 would
    # show; one copy of the observations would be 72 bytes a vehicle.
    small, large = _step_peak(256), _step_peak(4096)
    assert large - small < 1024, (small, large)
    assert large < 64 * 1024


@pytest.mark.parametrize(
    "keywords",
    [
        {},
        {"precision": "float32"},
        {"action_mode": "attitude_thrust"},
        {"action_mode": "setpoints",
         "randomize": {"vehicle.mass": {"uniform": [-0.2, 0.2], "relative": True}}},
    ],
    ids=["thrust_rates", "float32", "attitude_thrust", "setpoints_randomized"],
)  # fmt: skip
def test_a_step_flies_the_same_bits_in_any_number_of_parts(monkeypatch, keywords):
    # The step splits the vehicles' blocks into one part per numba thread, each part set up
    # once from its first vehicle (quadsim.engine.env_kernel._step_blocks): 1, 2 and 3
    # parts (of 8 blocks, the last one partial) and a part per block give the same episodes.
    import types

    from quadsim.sim import fleet as fleet_module

    n, runs = 16 * 7 + 5, []
    for parts in (1, 2, 3, 8):
        # The parts the fleet asks for (numba's thread count, which stays as it is).
        counted = types.SimpleNamespace(get_num_threads=lambda parts=parts: parts)
        monkeypatch.setattr(fleet_module, "numba", counted)
        # Episodes of 30 steps: every vehicle restarts within the run, crashed or not.
        envs = QuadsimVectorEnv("Hover", n, max_episode_steps=30, **keywords)
        envs.reset(seed=6)
        rng = np.random.default_rng(7)
        steps, ends = [], 0
        for _ in range(80):
            step = envs.step(rng.uniform(-1.0, 1.0, (n, 4)).astype(np.float32))
            ends += int(step[2].sum() + step[3].sum())
            steps.append(step)
        assert envs.fleet._periods and all(p.chunks == parts for p in envs.fleet._periods.values())
        runs.append((steps, envs.fleet.x.copy(), ends))
    assert runs[0][2] > 0  # episodes ended and restarted within the run
    for steps, x, _ in runs[1:]:
        np.testing.assert_array_equal(x, runs[0][1])
        for a, b in zip(steps, runs[0][0], strict=True):
            _assert_same(a, b)
