"""Domain randomisation of the environments (``randomize=``): the sweep's [random] syntax,
drawn per episode, flown as the scenario loader would fly the values drawn."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import stats

import quadsim.envs  # noqa: F401  (registers the ids)
from quadsim.envs.environments import QuadsimEnv
from quadsim.sim.flight_arrays import hover_rotor_speed
from quadsim.sweep.spec import SweepSpecError

#: Crazyflie 2.x nominal values (src/quadsim/physics/vehicle_data/crazyflie2.toml).
MASS, IX = 0.027, 1.657171e-05

RANDOMIZE = {
    "vehicle.mass": {"uniform": [-0.2, 0.2], "relative": True},
    "vehicle.Ix": {"normal": [0.0, 0.05], "relative": True},
    "vehicle.thrust_factor": {"uniform": [-0.1, 0.1], "relative": True},
    "aerodynamics.linear_drag[2]": {"uniform": [0.0, 0.02]},
}
#: The per-vehicle arrays a loader builds from the values (x0 is where the start was drawn).
COMPARED = ("par", "gains", "phys", "mixer", "mixer_inv", "ctrl", "sensors", "options")


def vector_env(num_envs, **keywords):
    return gymnasium.make_vec(
        "quadsim/Hover-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
        **keywords,
    )  # fmt: skip


def test_draws_follow_their_distributions_within_their_ranges():
    n = 4000
    envs = vector_env(n, randomize=RANDOMIZE)
    _, infos = envs.reset(seed=0)
    drawn = infos["parameters"]
    mass = drawn["vehicle.mass"]
    assert mass.min() >= 0.8 * MASS and mass.max() <= 1.2 * MASS
    assert stats.kstest(mass, stats.uniform(0.8 * MASS, 0.4 * MASS).cdf).pvalue > 1e-3
    ix = drawn["vehicle.Ix"]
    assert stats.kstest(ix, stats.norm(IX, 0.05 * IX).cdf).pvalue > 1e-3
    drag = drawn["aerodynamics.linear_drag[2]"]
    assert stats.kstest(drag, stats.uniform(0.0, 0.02).cdf).pvalue > 1e-3
    # Independent parameters: no correlation beyond sampling noise (|r| ~ 1/sqrt(n)).
    assert abs(np.corrcoef(mass, ix)[0, 1]) < 0.06
    # A new episode draws new values.
    envs.reset()
    assert not np.any(envs.unwrapped._episodes.parameters["vehicle.mass"] == mass)


def test_an_episode_with_drawn_values_is_the_loaders_flight_of_those_values_bit_for_bit():
    envs = vector_env(3, randomize=RANDOMIZE)
    obs, infos = envs.reset(seed=5)
    actions = np.random.default_rng(2).uniform(-0.3, 0.3, (40, 3, 4)).astype(np.float32)
    seen = [obs]
    for a in actions:
        seen.append(envs.step(a)[0])
    fleet = envs.unwrapped.fleet
    for i in range(3):
        values = {path: float(v[i]) for path, v in infos["parameters"].items()}
        vehicle = {key.split(".")[1]: value for key, value in values.items()
                   if key.startswith("vehicle.")}  # fmt: skip
        # The same values written in the scenario, with the crazyflie's other drag terms.
        drag = fleet.options.aerodynamics
        single = QuadsimEnv("Hover", scenario={
            "vehicle": vehicle,
            "aerodynamics": {
                "linear_drag": [*drag.linear_drag[:2], values["aerodynamics.linear_drag[2]"]],
                "quadratic_drag": list(drag.quadratic_drag),
                "rotational_damping": list(drag.rotational_damping),
            },
        })  # fmt: skip
        mine, theirs = fleet.parameters([i]), single.fleet.parameters([0])
        for name in COMPARED:
            np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name), name)
        # Same seed, same start (drawn before the parameters): the same episode.
        np.testing.assert_array_equal(single.reset(seed=5 + i)[0], seen[0][i])
        # The rotors start at this vehicle's own hover speed.
        hover = hover_rotor_speed(single.fleet.preset, single.fleet.options.frame)
        assert single.fleet.x[0, -4:].tolist() == [hover] * 4
        for k, a in enumerate(actions):
            np.testing.assert_array_equal(single.step(a[i])[0], seen[k + 1][i])


def test_a_seed_gives_the_same_draws_and_the_vector_env_those_of_single_envs():
    envs = vector_env(4, randomize=RANDOMIZE)
    first = envs.reset(seed=11)[1]["parameters"]
    again = envs.reset(seed=11)[1]["parameters"]
    for path in RANDOMIZE:
        np.testing.assert_array_equal(first[path], again[path])
    for i in range(4):
        single = QuadsimEnv("Hover", randomize=RANDOMIZE)
        info = single.reset(seed=11 + i)[1]
        assert info["parameters"] == {path: first[path][i] for path in RANDOMIZE}


def test_check_env_passes_with_randomisation():
    env = gymnasium.make("quadsim/Hover-v0", randomize=RANDOMIZE)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_autoreset_draws_new_values_for_the_vehicles_that_restart():
    envs = vector_env(2, randomize={"vehicle.mass": {"uniform": [-0.2, 0.2], "relative": True}},
                      max_episode_steps=2)  # fmt: skip
    envs.reset(seed=0)
    masses = [envs.unwrapped._episodes.parameters["vehicle.mass"].copy()]
    for _ in range(3):
        envs.step(np.zeros((2, 4), dtype=np.float32))
        masses.append(envs.unwrapped._episodes.parameters["vehicle.mass"].copy())
    # Truncated after step 2; step 3 restarts both with new draws.
    np.testing.assert_array_equal(masses[0], masses[2])
    assert np.all(masses[3] != masses[2])
    batch = envs.unwrapped.fleet.parameters([0, 1])
    np.testing.assert_array_equal(batch.par[:, 0], masses[3])


@pytest.mark.parametrize(
    ("randomize", "message"),
    [
        ({"vehicle.mas": {"uniform": [0, 1]}}, "did you mean 'vehicle.mass'"),
        ({"initial.position[0]": {"uniform": [0, 1]}}, "not drawn per episode"),
        ({"vehicle.mass": {"uniform": [-2.0, 0.0], "relative": True}}, "must be positive"),
        ({"vehicle.mass": {"gauss": [0.0, 1.0]}}, "unknown distribution 'gauss'"),
        ({"vehicle.mass": {"normal": [0.0, 0.3], "relative": True}}, "lowest value"),
        ({"samples": 10}, "belongs to sweep specs"),
        ([1, 2], "must be a dict"),
        (
            {
                "vehicle.mass": {"uniform": [-0.2, 0.35], "relative": True},
                "vehicle.thrust_factor": {"uniform": [-0.5, 0.0], "relative": True},
            },
            "the corner of the draws",
        ),
    ],
)
def test_bad_randomisation_is_a_one_line_value_error(randomize, message):
    with pytest.raises(ValueError, match=message) as caught:
        gymnasium.make("quadsim/Hover-v0", randomize=randomize)
    assert "\n" not in str(caught.value)


def test_each_of_the_two_heaviest_ends_alone_is_accepted():
    # The joint check is what refuses the pair above: each alone flies.
    for path, bounds in (("vehicle.mass", [-0.2, 0.35]), ("vehicle.thrust_factor", [-0.5, 0.0])):
        gymnasium.make("quadsim/Hover-v0", randomize={path: {"uniform": bounds, "relative": True}})
    with pytest.raises(SweepSpecError):
        gymnasium.make("quadsim/Hover-v0", randomize={"vehicle.mass": {"uniform": [0.0, 1.0]}})


def test_randomised_sensor_noise_and_bias_are_flown_as_the_scenario_would_fly_them():
    # The scenario has no sensors; drawn noise and bias are measured all the same.
    # On the body rates: what the rate loop of "thrust_rates" measures.
    randomize = {"sensors.noise.p": {"uniform": [0.01, 0.05]},
                 "sensors.bias.q": {"uniform": [-0.02, 0.02]}}  # fmt: skip
    env = QuadsimEnv("Hover", randomize=randomize)
    obs, info = env.reset(seed=4)
    drawn = info["parameters"]
    assert 0.01 <= drawn["sensors.noise.p"] <= 0.05
    same = QuadsimEnv("Hover", scenario={"sensors": {
        "noise": {"p": drawn["sensors.noise.p"]}, "bias": {"q": drawn["sensors.bias.q"]},
    }})  # fmt: skip
    quiet = QuadsimEnv("Hover")
    np.testing.assert_array_equal(same.reset(seed=4)[0], obs)
    quiet.reset(seed=4)
    action = np.array([0.0, 0.1, -0.1, 0.0], dtype=np.float32)  # rates: the rate loop measures
    for _ in range(20):
        obs = env.step(action)[0]
        np.testing.assert_array_equal(same.step(action)[0], obs)
        quiet_obs = quiet.step(action)[0]
    assert not np.array_equal(quiet_obs, obs)  # the noise and bias acted


def test_draws_whose_corner_switches_the_drag_off_are_refused_at_make():
    # Each coefficient alone may reach 0 (the others keep the drag on); all three at once
    # would leave no drag, another compiled model: refused when made, not at a reset.
    drag = {f"aerodynamics.linear_drag[{i}]": {"uniform": [0.0, 0.02]} for i in range(3)}
    for path, distribution in drag.items():
        QuadsimEnv("Hover", randomize={path: distribution})
    with pytest.raises(ValueError, match=r"corner of the draws .*linear_drag\[2\] = 0 switches "
                       "the drag on or off") as caught:  # fmt: skip
        QuadsimEnv("Hover", randomize=drag)
    assert "\n" not in str(caught.value)
