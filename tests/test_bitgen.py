"""Compiled draws from numpy Generators (quadsim._jit.bitgen) against the Generators' own
methods: the same numbers, in the same order, and the Generators left where their own
methods would leave them; then an environment's mass restart against one vehicle at a
time."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import quadsim.envs  # noqa: F401  (registers the tasks)
from quadsim._jit.bitgen import bitgen_addresses, draw_starts

BIT_GENERATORS = [np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox,
                  np.random.SFC64]  # fmt: skip


@pytest.mark.parametrize("bit_generator", BIT_GENERATORS, ids=lambda b: b.__name__)
@pytest.mark.parametrize("streams", [0, 1, 2])
def test_the_draws_are_the_generators_own(bit_generator, streams):
    count, k = 40, 14
    mine = [np.random.Generator(bit_generator(seed)) for seed in range(count)]
    theirs = [np.random.Generator(bit_generator(seed)) for seed in range(count)]
    uniforms = np.empty((count, k))
    turbulence = np.empty(count if streams >= 1 else 0, dtype=np.int64)
    sensors = np.empty(count if streams == 2 else 0, dtype=np.int64)
    draw_starts(bitgen_addresses(mine), uniforms, turbulence, sensors)
    for i, generator in enumerate(theirs):
        np.testing.assert_array_equal(uniforms[i], generator.random(k))
        if streams >= 1:
            assert turbulence[i] == generator.integers(0, 2**63)
        if streams == 2:
            assert sensors[i] == generator.integers(0, 2**63)
    # Each Generator is left where its own calls left it: the next draws agree.
    assert [g.integers(0, 2**63) for g in mine] == [g.integers(0, 2**63) for g in theirs]
    assert [g.random() for g in mine] == [g.random() for g in theirs]


def test_the_streams_cover_the_high_bit_range():
    # integers(0, 2**63) is the high 63 bits of one draw: large values come out positive.
    generators = [np.random.Generator(np.random.PCG64(seed)) for seed in range(2000)]
    streams = np.empty(2000, dtype=np.int64)
    draw_starts(bitgen_addresses(generators), np.empty((2000, 0)), streams, streams[:0])
    assert streams.min() >= 0 and streams.max() > 2**62


def test_a_mass_restart_draws_what_single_environments_draw():
    # Every vehicle of a vector env ends at the same step (truncation) and restarts from
    # its generator at once; single environments of the same seeds restart one at a time.
    n, steps = 6, 4
    gusts = {"sigma": [1.0, 1.0, 0.5], "length_scale": [50.0, 50.0, 20.0], "airspeed": 5.0,
             "seed": 3}  # fmt: skip
    scenario = {"wind": {"turbulence": gusts}}  # each restart draws its turbulence's stream
    vector = gymnasium.make_vec(
        "quadsim/Hover-v0", num_envs=n, max_episode_steps=steps,
        vectorization_mode="vector_entry_point", scenario=scenario,
    )  # fmt: skip
    singles = [gymnasium.make("quadsim/Hover-v0", max_episode_steps=steps, scenario=scenario)
               for _ in range(n)]  # fmt: skip
    obs, _ = vector.reset(seed=11)
    starts = [env.reset(seed=11 + i)[0] for i, env in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(starts))
    hover = np.zeros((n, 4), dtype=np.float32)
    for _ in range(steps):
        obs, _, _, truncated, _ = vector.step(hover)
    assert truncated.all()
    obs, _, _, _, _ = vector.step(hover)  # the next-step autoreset of every vehicle
    restarted = []
    for env in singles:
        for _ in range(steps):
            env.step(hover[0])
        restarted.append(env.reset()[0])
    np.testing.assert_array_equal(obs, np.array(restarted))
    assert not np.array_equal(obs, np.array(starts))


def test_the_restart_benchmark_runs_and_counts_restarts(monkeypatch):
    # benchmarks/bench_env_restarts.py reaches into the episodes: a change there must not
    # leave it broken. Random actions crash vehicles, so some restart at most steps.
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_env_restarts.py"
    monkeypatch.syspath_prepend(str(path.parent))  # as Python runs it: its folder on the path
    spec = importlib.util.spec_from_file_location("bench_env_restarts", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    restart, baseline = bench.restart_figures(16, "float64", repeats=1)
    assert restart > 0.0 and baseline > 0.0
    rate, restarts = bench.short_episode_rate(16, "float64", steps=150, repeats=1)
    assert rate > 0.0 and restarts > 0.0
