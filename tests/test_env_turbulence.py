"""Dryden turbulence in the environments: its filter stepped once per period, checked
against the Dryden model's variances and autocorrelations (MIL-F-8785C forms)."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import quadsim.envs  # noqa: F401  (registers the ids)
from quadsim.envs.environments import QuadsimEnv

SIGMA, LENGTH, AIRSPEED = (1.0, 1.0, 0.5), (50.0, 50.0, 20.0), 5.0  # m/s, m, m/s
TURBULENCE = {"wind": {"turbulence": {"sigma": list(SIGMA), "length_scale": list(LENGTH),
                                      "airspeed": AIRSPEED, "seed": 3}}}  # fmt: skip


def vector_env(num_envs, **keywords):
    return gymnasium.make_vec(
        "quadsim/Hover-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
        **keywords,
    )  # fmt: skip


def gust_velocity(fleet) -> np.ndarray:
    """Each vehicle's turbulence velocity (N, 3), Earth x, y, z (m/s), from its filter state."""
    c, g = fleet._turbulence[1][2], fleet.gust
    return np.stack([c[i, 0] * g[:, 2 * i] + c[i, 1] * g[:, 2 * i + 1] for i in range(3)], axis=1)


def dryden_correlation(axis: int, lag: float) -> float:
    """R(lag) / sigma^2 of the Dryden forms: u exp(-V t / L); v, w also (1 - V t / (2 L))."""
    a = AIRSPEED * lag / LENGTH[axis]
    return math.exp(-a) * (1.0 if axis == 0 else 1.0 - a / 2.0)


def test_the_turbulence_has_the_dryden_variance_and_autocorrelation_at_the_control_rate():
    n, steps = 4096, 50
    envs, calm = vector_env(n, scenario=TURBULENCE), vector_env(n)
    envs.reset(seed=0)
    calm.reset(seed=0)  # the same starts, without the turbulence
    fleet = envs.unwrapped.fleet
    first = gust_velocity(fleet)
    hover = np.tile(envs.unwrapped.hover_action, (n, 1))
    blown = np.zeros((n, 3))  # each vehicle's wind, integrated over the periods (m)
    for _ in range(steps):
        blown += gust_velocity(fleet) * fleet.period
        envs.step(hover)
        calm.step(hover)
    assert np.all(fleet.status == 0)  # no episode ended: every vehicle's series is unbroken
    later = gust_velocity(fleet)
    lag = steps * fleet.period
    for axis in range(3):
        # Stationary from the first sample on: the start is a draw of the stationary state.
        for sample in (first, later):
            assert sample[:, axis].std() == pytest.approx(SIGMA[axis], rel=0.04)
        r = np.corrcoef(first[:, axis], later[:, axis])[0, 1]
        assert abs(r - dryden_correlation(axis, lag)) < 0.02, (axis, r)
    # The wind acts through drag: each vehicle is pushed, against its calm twin, the way
    # its wind blew.
    pushed = fleet.x[:, :3] - calm.unwrapped.fleet.x[:, :3]
    for axis in range(3):
        assert np.corrcoef(pushed[:, axis], blown[:, axis])[0, 1] > 0.9


def test_turbulent_episodes_are_seeded_and_the_vector_env_equals_single_envs():
    envs = vector_env(3, scenario=TURBULENCE)
    actions = np.random.default_rng(4).uniform(-0.2, 0.2, (30, 3, 4)).astype(np.float32)
    runs = []
    for _ in range(2):
        seen = [envs.reset(seed=21)[0]]
        seen += [envs.step(a)[0] for a in actions]
        runs.append(np.array(seen))
    np.testing.assert_array_equal(runs[0], runs[1])
    for i in range(3):
        single = QuadsimEnv("Hover", scenario=TURBULENCE)
        seen = [single.reset(seed=21 + i)[0]]
        seen += [single.step(a[i])[0] for a in actions]
        np.testing.assert_array_equal(np.array(seen), runs[0][:, i])
    # Each vehicle flies its own turbulence.
    assert not np.array_equal(runs[0][:, 0], runs[0][:, 1])


def test_check_env_passes_with_turbulence():
    check_env(gymnasium.make("quadsim/Hover-v0", scenario=TURBULENCE).unwrapped)
