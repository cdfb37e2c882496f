"""The environments' normal draws are clipped at 4 standard deviations, and only there.

``randomize=`` draws a normal parameter by Box-Muller of two uniforms of the vehicle's
generator (12 uniforms for the start come first) and keeps it within
``quadsim.sweep.spec.NORMAL_SPAN`` = 4 std of its mean, the ends that the check at
``make`` flies (docs/rl.md). The seeds below were found by searching gymnasium's seeding
for draws of ``z`` = sqrt(-2 ln(1 - u)) cos(2 pi v) beyond -4, in (-4, -3.9), in (3.9, 4)
and beyond 4: the expected values are computed here from those two uniforms, so removing
the clip, or moving it (to 3.9 std or to 5), fails.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils import seeding

import quadsim.envs  # noqa: F401  (registers the ids)

#: Crazyflie 2.x Ix (src/quadsim/physics/vehicle_data/crazyflie2.toml), kg m^2.
IX = 1.657171e-05
STD = 0.05  # relative: Ix (1 + 0.05 z)
RANDOMIZE = {"vehicle.Ix": {"normal": [0.0, STD], "relative": True}}
#: Seeds whose draw z lies beyond -4, in (-4, -3.9), beyond 4, in (3.9, 4), and seed 0.
SEEDS = [4502, 23373, 27867, 58090, 0]


def standard_normal(seed: int) -> float:
    """z of the vehicle's first episode with ``seed``: uniforms 12 and 13 of its generator."""
    u, v = seeding.np_random(seed)[0].random(14)[12:]
    return math.sqrt(-2.0 * math.log1p(-u)) * math.cos(2.0 * math.pi * v)


def test_the_seeds_reach_beyond_and_near_four_std():
    z = [standard_normal(seed) for seed in SEEDS[:4]]
    assert z[0] < -4.0 and -4.0 < z[1] < -3.9 and z[2] > 4.0 and 3.9 < z[3] < 4.0


def test_normal_draws_are_clipped_at_four_std():
    envs = gymnasium.make_vec(
        "quadsim/Hover-v0", num_envs=len(SEEDS), vectorization_mode="vector_entry_point",
        randomize=RANDOMIZE,
    )  # fmt: skip
    try:
        _, infos = envs.reset(seed=SEEDS)
        drawn = infos["parameters"]["vehicle.Ix"]
    finally:
        envs.close()
    expected = [IX * (1.0 + STD * min(max(standard_normal(s), -4.0), 4.0)) for s in SEEDS]
    assert drawn == pytest.approx(expected, rel=1e-14)
    # The two beyond: exactly at the ends (0.8 and 1.2 times Ix); the two near: inside them.
    assert drawn[0] == pytest.approx(0.8 * IX, rel=1e-15)
    assert drawn[2] == pytest.approx(1.2 * IX, rel=1e-15)
    assert 0.8 * IX < drawn[1] < 0.805 * IX and 1.195 * IX < drawn[3] < 1.2 * IX
    assert np.all((drawn >= 0.8 * IX) & (drawn <= 1.2 * IX))
