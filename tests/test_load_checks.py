"""Physics checks at load: the triangle inequality of the moments of inertia, the vehicle
parameters' physical ranges, a singular mixer named by its keys, a start on the ground moving
downward, the landing threshold at +-1 %, and the run-folder readers naming the file.

Expected values are typed or derived by hand here (a rigid body's moments: each at most the
sum of the other two; free fall v = sqrt(2 g h)), never read from the code under test.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from quadsim.io.scenario_file import ScenarioFileError, load_scenario, run_spec_from_dict
from quadsim.physics.params import VehicleParams
from quadsim.physics.vehicles import library, parse_vehicle
from quadsim.sweep.spec import SweepSpecError, load_sweep
from scenario_helpers import SCENARIOS

G = 9.81
#: The script preset's moments (kg m^2), Table 1 with Iz = 1.3e-2.
IX, IY, IZ = 7.5e-3, 7.5e-3, 1.3e-2
FULL = {"preset": "none", "mass": 0.65, "arm_length": 0.23, "thrust_factor": 3.13e-5,
        "torque_factor": 7.5e-7, "Ix": IX, "Iy": IY, "Iz": IZ, "g": 9.81}  # fmt: skip


def refusal(document: dict) -> ScenarioFileError:
    with pytest.raises(ScenarioFileError) as caught:
        run_spec_from_dict(document)
    return caught.value


# --- The triangle inequality ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("moments", "key"),
    [
        ({"Ix": 0.03}, "vehicle.Ix"),  # 0.03 > 0.0075 + 0.013 = 0.0205
        ({"Iy": 0.021}, "vehicle.Iy"),  # just above 0.0205
        ({"Iz": 0.0151}, "vehicle.Iz"),  # just above 0.0075 + 0.0075 = 0.015
    ],
)
def test_moments_breaking_the_triangle_inequality_are_refused_naming_the_keys(moments, key):
    for vehicle in ({**FULL, **moments}, moments):  # given in full, or the script's overridden
        error = refusal({"vehicle": vehicle})
        assert error.key == key
        others = [f"vehicle.{n}" for n in ("Ix", "Iy", "Iz") if f"vehicle.{n}" != key]
        assert " + ".join(others) in error.reason and "triangle inequality" in error.reason


def test_the_limit_of_the_triangle_a_flat_plate_is_accepted():
    # A thin plate in the x-y plane: Iz = Ix + Iy exactly, a rigid body's limit.
    spec = run_spec_from_dict({"vehicle": {**FULL, "Iz": 0.015}})
    assert spec.preset.vehicle.Iz == 0.015


def test_a_crazyflie_with_ix_1_is_refused_naming_vehicle_ix(tmp_path):
    path = tmp_path / "cf.toml"
    path.write_text('[vehicle]\npreset = "crazyflie2"\nIx = 1\n')
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == "vehicle.Ix"
    # The library's own moments (Foerster's): 1.6655602e-5 + 2.9261652e-5.
    assert "4.59173e-05" in caught.value.reason


def test_every_library_vehicle_satisfies_it():
    # Typed from the sources (Table 1, Foerster, RflySim, PX4's x500 composite).
    published = {"script": (7.5e-3, 7.5e-3, 1.3e-2), "report": (7.5e-3, 7.5e-3, 7.5e-3),
                 "crazyflie2": (1.6571710e-5, 1.6655602e-5, 2.9261652e-5),
                 "f450": (0.0241, 0.0239, 0.0386),
                 "x500": (0.0238909, 0.0238909, 0.0440000)}  # fmt: skip
    for name, moments in published.items():
        params = library()[name].params
        np.testing.assert_allclose((params.Ix, params.Iy, params.Iz), moments, rtol=1e-5)
        a, b, c = moments
        assert a <= b + c and b <= c + a and c <= a + b


def test_a_vehicle_file_breaking_it_is_refused_naming_the_key():
    document = {
        "title": "t", "frame": "x", "sources": {"s": "a source"},
        "vehicle": {k: {"value": v, "source": "s"} for k, v in FULL.items() if k != "preset"},
        "actuator": {k: {"value": v, "source": "s"} for k, v in
                     (("min_speed", 0.0), ("max_speed", 1000.0), ("time_constant", 0.0))},
        "aerodynamics": {k: {"value": [0.0, 0.0, 0.0], "source": "s"}
                         for k in ("linear_drag", "quadratic_drag")},
        "gains": {k: {"value": 0.1, "source": "s"} for k in
                  ("kp_z", "kp_phi", "kp_theta", "kp_psi", "kd_z", "kd_phi", "kd_theta", "kd_psi")},
    }  # fmt: skip
    assert parse_vehicle("ok", document).params.Ix == IX
    document["vehicle"]["Iy"]["value"] = 1.0
    with pytest.raises(
        ValueError, match=r"vehicle 'bad': vehicle\.Iy = 1 .*vehicle\.Ix \+ vehicle\.Iz"
    ):
        parse_vehicle("bad", document)
    with pytest.raises(ValueError, match="Iy"):
        VehicleParams(**{**{k: v for k, v in FULL.items() if k != "preset"}, "Iy": 1.0})


def test_a_sweep_reaching_it_at_an_extreme_is_refused(tmp_path):
    (tmp_path / "base.toml").write_text(
        "[setpoints]\nstep_time = 0.01\nz = 1.0\n[simulation]\nduration = 0.05\n"
    )
    spec = tmp_path / "sweep.toml"
    # Ix from 0.006 (Iz = 0.013 <= 0.006 + 0.0075) to 0.03 (> Iy + Iz = 0.0205): the highest
    # value is refused.
    spec.write_text('scenario = "base.toml"\n[grid]\n"vehicle.Ix" = [0.006, 0.01, 0.03]\n')
    with pytest.raises(SweepSpecError) as caught:
        load_sweep(spec)
    assert '"vehicle.Ix"' in str(caught.value) and "highest value 0.03" in str(caught.value)
    assert "triangle inequality" in str(caught.value)
    # Within it at both ends: accepted.
    spec.write_text('scenario = "base.toml"\n[grid]\n"vehicle.Ix" = [0.006, 0.02]\n')
    assert load_sweep(spec).n_flights == 2


def test_two_moments_swept_together_are_checked_per_flight(tmp_path):
    from quadsim.sweep.vary import chunk_inputs

    (tmp_path / "base.toml").write_text(
        "[setpoints]\nstep_time = 0.01\nz = 1.0\n[simulation]\nduration = 0.05\n"
    )
    spec_path = tmp_path / "sweep.toml"
    # Each extreme alone is a rigid body with the others at the script's values; the pair
    # (Ix = 0.02, Iz = 0.005) is not: 0.02 > 0.0075 + 0.005.
    spec_path.write_text(
        'scenario = "base.toml"\n[grid]\n'
        '"vehicle.Ix" = [0.01, 0.02]\n"vehicle.Iz" = [0.014, 0.005]\n'
    )
    spec = load_sweep(spec_path)
    _, valid = chunk_inputs(spec, 0, spec.n_flights)
    from quadsim.sweep.spec import flight_values

    values = flight_values(spec, 0, spec.n_flights)
    ix, iz = np.asarray(values["vehicle.Ix"]), np.asarray(values["vehicle.Iz"])
    expected = (ix <= IY + iz) & (iz <= ix + IY) & (ix + iz >= IY)
    assert list(expected).count(False) == 1
    np.testing.assert_array_equal(valid, expected)


# --- Ranges, overflow, the mixer ------------------------------------------------------------
@pytest.mark.parametrize(
    ("key", "value", "reason"),
    [
        ("arm_length", 1e308, "must be at most 100"),
        ("mass", 1e308, "must be at most 10000"),
        ("thrust_factor", 1e300, "must be at most 1"),
        ("torque_factor", 2.0, "must be at most 1"),
        ("Iz", 1e154, "must be at most 1e+06"),
        ("g", 1e308, "must be at most 300"),
        ("Ix", 5e-324, "must be at least 1e-12"),  # 1/Ix would be inf
        ("mass", 1e-300, "must be at least 1e-06"),
        ("mass", -1, "must be positive"),
    ],
)
def test_vehicle_values_beyond_the_physical_ranges_are_refused_with_their_key(key, value, reason):
    for vehicle in ({key: value}, {"preset": "crazyflie2", key: value}):
        error = refusal({"vehicle": vehicle})
        assert error.key == f"vehicle.{key}" and error.reason.startswith(reason), error


def test_the_ends_of_the_ranges_are_accepted():
    # A 10 t vehicle on 100 m arms (hover sqrt(m g / 4 b) = 4.95e4 rad/s at b = 1e-2).
    spec = run_spec_from_dict({"vehicle": {**FULL, "mass": 1e4, "arm_length": 100.0,
                                            "thrust_factor": 1e-2, "torque_factor": 1e-3,
                                            "Ix": 1e6, "Iy": 1e6, "Iz": 1e6}})  # fmt: skip
    assert spec.preset.vehicle.mass == 1e4


def test_a_singular_mixer_names_its_three_keys():
    # d / b = 1e-18: the yaw row is 1e-18 of the others, beyond double precision.
    error = refusal({"vehicle": {**FULL, "thrust_factor": 1.0, "torque_factor": 1e-18}})
    assert error.key == "vehicle"
    for text in ("vehicle.arm_length = 0.23", "vehicle.thrust_factor = 1",
                 "vehicle.torque_factor = 1e-18", "mixer is singular"):  # fmt: skip
        assert text in error.reason


# --- The ground -------------------------------------------------------------------------------
def test_a_start_on_the_ground_moving_down_is_refused():
    error = refusal({"vehicle": {"preset": "x500"}, "initial": {"velocity": [0.0, 0.0, -2.0]}})
    assert error.key == "initial.velocity" and "vz = -2" in error.reason
    # Above the ground, or without it, or moving up: a flight.
    for document in (
        {"vehicle": {"preset": "x500"},
         "initial": {"position": [0, 0, 0.1], "velocity": [0, 0, -2]}},
        {"vehicle": {"preset": "x500"}, "initial": {"velocity": [0, 0, 2.0]}},
        {"vehicle": {"preset": "x500"}, "ground": {"enabled": False},
         "initial": {"velocity": [0, 0, -2.0]}},
    ):  # fmt: skip
        run_spec_from_dict(document)


@pytest.mark.parametrize(("factor", "status"), [(1.01, "landed"), (0.99, "crashed")])
def test_the_landing_threshold_at_one_percent_either_side(tmp_path, factor, status):
    # crash.toml drops the x500 from 5 m with its rotors stopped: it touches down at the
    # free-fall speed sqrt(2 g h) = 9.905 m/s, within g dt = 0.01 m/s (0.1 %) at dt = 1 ms.
    text = (SCENARIOS / "crash.toml").read_text()
    speed = math.sqrt(2 * G * 5.0) * factor
    path = tmp_path / "drop.toml"
    path.write_text(text + f"\n[ground]\ntouchdown_speed = {speed!r}\n")
    spec = load_scenario(path)
    assert spec.scenario.initial_state[2] == 5.0 and spec.options.ground.touchdown_speed == speed
    result = spec.simulate()
    assert result.status == status
    assert result.touchdown[1] == pytest.approx(math.sqrt(2 * G * 5.0), rel=2e-3)


# --- The run-folder readers ---------------------------------------------------------------------
@pytest.fixture()
def run_folder(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "trajectory.csv").write_text(
        "t,x,y,z,phi,theta,psi\n0,0,0,0,0,0,0\n0.1,0,0,0.1,0,0,0\n", encoding="utf-8"
    )
    (folder / "run.json").write_text(json.dumps({"name": "r", "frame": "+", "arm_length": 0.23}))
    return folder


@pytest.mark.parametrize("where", ["header", "row"])
def test_a_trajectory_that_is_not_utf8_is_refused_naming_the_file(run_folder, where):
    from quadsim.io.run_folder import read_run_folder
    from quadsim.report.scene import load_run

    csv = run_folder / "trajectory.csv"
    text = csv.read_bytes()
    csv.write_bytes(b"t,x,y,z,phi\xff\n" + text if where == "header" else text + b"0.2,\xff\n")
    for reader in (load_run, read_run_folder):
        with pytest.raises(ValueError) as caught:
            reader(run_folder)
        assert str(csv) in str(caught.value) and "\n" not in str(caught.value), reader


def test_a_run_json_that_is_not_utf8_is_refused_naming_the_file(run_folder):
    from quadsim.io.run_folder import read_run_folder
    from quadsim.report.scene import load_run

    (run_folder / "run.json").write_bytes(b'{"name": "\xff"}')
    for reader in (load_run, read_run_folder):
        with pytest.raises(ValueError, match=r"run\.json"):
            reader(run_folder)


@pytest.mark.parametrize("arm", [1e308, 1e3, 1e-300])
def test_animate_refuses_a_hand_edited_arm_length_naming_file_and_key(run_folder, arm):
    from quadsim.report.scene import load_run

    assert load_run(run_folder).arm_length == 0.23
    (run_folder / "run.json").write_text(json.dumps({"frame": "+", "arm_length": arm}))
    with pytest.raises(ValueError) as caught:
        load_run(run_folder)
    assert str(run_folder / "run.json") in str(caught.value) and "arm_length" in str(caught.value)


def test_quadsim_animate_of_an_arm_length_of_1e308_is_one_line(run_folder):
    from cli_helpers import run_cli, stderr_lines

    (run_folder / "run.json").write_text(json.dumps({"frame": "+", "arm_length": 1e308}))
    result = run_cli("animate", str(run_folder), "--out", str(run_folder / "a.gif"))
    assert result.returncode == 2
    assert len(stderr_lines(result)) == 1 and "arm_length" in result.stderr
    assert not (run_folder / "a.gif").exists()
    shutil.rmtree(run_folder)


# --- A control rate too low to divide the plant rate (found by the property test) ---------
@pytest.mark.parametrize("rate", [5e-324, 2.2250738585072014e-308])
def test_a_vanishing_control_rate_is_refused_naming_the_key(rate):
    # 5e-324 Hz times dt underflows to 0 (a ZeroDivisionError before); 2.2e-308 Hz makes
    # 1 / (rate dt) infinite (an OverflowError in round()).
    message = str(refusal({"controller": {"rate": rate}}))
    assert "controller.rate" in message and "whole number of steps" in message
    assert "\n" not in message
