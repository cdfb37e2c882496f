"""The ground plane: resting, friction, take-off, landing and crashing, against closed forms.

Expected values come from elementary mechanics (free fall v = sqrt(2 g h), Coulomb sliding
v^2 / (2 mu g)), not from quadsim.physics.ground.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cli_helpers import run_cli, stderr_lines
from quadsim.io.scenario_file import load_scenario, run_spec_from_dict
from quadsim.sim.batch import fly_batch
from quadsim.sim.stepper import Stepper
from scenario_helpers import SCENARIOS, run_of, scenario_data

G = 9.81
X500 = {"vehicle": {"preset": "x500"}}


def open_loop(table, **tables) -> dict:
    """The x500 flown open loop on rotor speeds from ``table`` rows [t, w1, w2, w3, w4]."""
    return {
        **X500,
        "controller": {"type": "none"},
        "open_loop": {"kind": "rotor_speeds", "table": table},
        "actuator": {"min_speed": 0.0},
        **tables,
    }


def test_the_ground_is_on_for_library_vehicles_and_off_for_the_seed_presets():
    assert not run_spec_from_dict({}).options.ground.enabled
    assert not load_scenario(SCENARIOS / "seed.toml").options.ground.enabled
    assert run_spec_from_dict(X500).options.ground.enabled
    off = run_spec_from_dict({**X500, "ground": {"enabled": False}})
    assert not off.options.ground.enabled


def test_a_vehicle_below_its_weight_rests_then_takes_off_above_it():
    # 700 rad/s is below the x500's hover speed (769.6 rad/s), 800 above it.
    spec = run_spec_from_dict(
        {**open_loop([[0.0, 700.0, 700.0, 700.0, 700.0], [10.0, 800.0, 800.0, 800.0, 800.0]]),
         "simulation": {"duration": 11.0}}
    )  # fmt: skip
    result = spec.simulate()
    assert result.status == "success"
    resting = result.t <= 10.0
    # No penetration at all, and nothing moves, for 10 s.
    assert np.all(result["z"][resting] == 0.0)
    assert np.all(result["vz"][resting] == 0.0)
    assert result["z"].min() == 0.0
    # Above the weight it climbs: from rest, z'' = 4 b w^2 / m - g after the lag.
    assert result["z"][-1] > 0.05
    assert np.all(np.diff(result["z"][~resting]) >= 0.0)


def test_friction_stops_a_sliding_vehicle_where_coulomb_says():
    mu, v0 = 0.6, 2.0
    spec = run_spec_from_dict(
        {**open_loop([[0.0, 0.0, 0.0, 0.0, 0.0]]),
         "initial": {"velocity": [v0, 0.0, 0.0]}, "ground": {"friction": mu},
         "aerodynamics": {"linear_drag": [0.0, 0.0, 0.0]},  # friction alone
         "simulation": {"duration": 1.0}}
    )  # fmt: skip
    result = spec.simulate()
    assert result.status == "success"
    stop_distance = v0**2 / (2 * mu * G)
    assert result["x"][-1] == pytest.approx(stop_distance, rel=0.01)
    stop_time = v0 / (mu * G)
    assert result["vx"][result.t > stop_time + 0.01].max() == 0.0
    assert result["vx"].min() >= 0.0  # it stops; friction never pushes it back


def test_a_drop_from_5_m_with_the_rotors_stopped_crashes_at_the_free_fall_speed():
    h = 5.0
    spec = load_scenario(SCENARIOS / "crash.toml")
    assert spec.scenario.initial_state[2] == h
    result = spec.simulate()
    assert result.status == "crashed"
    t, speed = result.touchdown
    assert _touchdown(result.message) == (f"{t:.6g}", f"{speed:.4g}")
    # The step that touched down is not logged.
    assert t == pytest.approx(result.t[-1] + spec.scenario.dt, abs=1e-12)
    dt = spec.scenario.dt
    # Semi-implicit Euler is within one step of the exact fall.
    assert speed == pytest.approx(math.sqrt(2 * G * h), abs=2 * G * dt)
    assert t == pytest.approx(math.sqrt(2 * h / G), abs=2 * dt)


def _touchdown(message: str) -> tuple[str, str]:
    # "touched the ground at t = T s descending at V m/s"
    words = message.split()
    return words[words.index("t") + 2], words[words.index("descending") + 2]


def test_take_off_fly_and_land_below_the_speed_limit():
    spec = load_scenario(SCENARIOS / "takeoff_land.toml")
    result = spec.simulate()
    assert result.status == "landed"
    t, speed = (float(v) for v in _touchdown(result.message))
    assert 0.0 < speed <= spec.options.ground.touchdown_speed
    assert 9.0 < t < 13.0
    assert result["z"].max() > 1.4
    assert result["z"].min() >= 0.0
    # The same landing with a stricter limit is a crash.
    strict = run_of(scenario_data("takeoff_land"), **{"ground.touchdown_speed": speed / 2})
    assert strict.simulate().status == "crashed"


def test_batched_ground_flights_equal_single_ones_bit_for_bit():
    # One length, so that the batch records them together.
    runs = [
        run_of(scenario_data("crash", 15.0)),
        run_of(scenario_data("takeoff_land", 15.0)),
        run_of(open_loop([[0.0, 700.0, 700.0, 700.0, 700.0]]), **{"simulation.duration": 15.0}),
    ]
    batch = fly_batch(runs, record_every=1, threads=1)
    for i, run in enumerate(runs):
        single = run.simulate()
        assert batch.status[i] == single.status
        n = single.t.size
        np.testing.assert_array_equal(batch.trajectories[i, :n], single.states)


def test_stepping_a_landing_equals_the_whole_flight_bit_for_bit():
    run = load_scenario(SCENARIOS / "takeoff_land.toml")
    whole = run.simulate()
    stepper = Stepper([run], period=0.01, threads=1)
    states = [stepper.reset()]
    while stepper.running.any():
        states.append(stepper.step())
    states = np.array(states)[:, 0]
    rows = np.arange(0, whole.t.size, stepper.samples)
    np.testing.assert_array_equal(states[: rows.size], whole.states[rows])
    assert list(stepper.status) == ["landed"]


def test_the_cli_exits_0_on_a_landing_and_1_on_a_crash(tmp_path):
    landed = run_cli("run", str(SCENARIOS / "takeoff_land.toml"), "--out", str(tmp_path / "l"))
    assert landed.returncode == 0, landed.stderr
    assert "status: landed: touched the ground at t = " in landed.stdout
    crashed = run_cli("run", str(SCENARIOS / "crash.toml"), "--out", str(tmp_path / "c"))
    assert crashed.returncode == 1
    (line,) = stderr_lines(crashed)
    assert line.startswith("quadsim: flight stopped early (crashed): touched the ground at t = ")
    for folder, status in (("l", "landed"), ("c", "crashed")):
        document = json.loads((tmp_path / folder / "run.json").read_text())
        assert document["status"] == status
        assert document["touchdown"]["time"] == pytest.approx(document["final_time"], abs=2e-3)
    # crash.toml: 5 m of free fall with the rotors stopped, sqrt(2 g h) within two steps.
    assert document["touchdown"]["speed"] == pytest.approx(math.sqrt(2 * G * 5.0), abs=0.02)


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ({**X500, "initial": {"position": [0.0, 0.0, -0.1]}}, "below the ground"),
        ({**X500, "simulation": {"integrator": "reference"}}, "no ground contact"),
        ({**X500, "ground": {"touchdown_speed": 0.0}}, "ground.touchdown_speed"),
        ({**X500, "ground": {"friction": -1.0}}, "ground.friction"),
    ],
)
def test_bad_ground_input_is_one_line_and_exit_2(tmp_path, document, message):
    path = tmp_path / "s.toml"
    path.write_text(_toml(document))
    ran = run_cli("run", str(path), "--out", str(tmp_path / "out"))
    assert ran.returncode == 2
    (line,) = stderr_lines(ran)
    assert message in line
    assert not (tmp_path / "out").exists()


def _toml(document: dict) -> str:
    lines = []
    for table, keys in document.items():
        lines.append(f"[{table}]")
        for key, value in keys.items():
            text = f'"{value}"' if isinstance(value, str) else str(value).lower()
            lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"
