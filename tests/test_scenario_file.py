"""Scenario files: every key reaches the right library object; bad files are refused."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from quadsim._jit import layout
from quadsim.io.scenario_file import RunSpec, ScenarioFileError, load_scenario
from quadsim.physics.params import PDGains, ThrustLaw, VehicleParams, preset
from quadsim.physics.wind import DrydenTurbulence, Wind, WindGust, WindStep
from quadsim.sim.options import Actuator, Aerodynamics, ModelOptions, OpenLoop, Sensors
from quadsim.sim.scenario import StepScenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
EXAMPLES = sorted(SCENARIOS.glob("*.toml"))


def write(tmp_path: Path, text: str, name: str = "flight.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_an_empty_file_is_the_seed_manoeuvre_with_the_script_preset(tmp_path):
    spec = load_scenario(write(tmp_path, "", "empty.toml"))
    assert isinstance(spec, RunSpec)
    assert spec.name == "empty"
    assert spec.description == ""
    assert spec.preset == preset("script")
    assert spec.scenario == StepScenario.seed()
    assert spec.options == ModelOptions()
    assert spec.figures is True


def test_seed_toml_spells_out_the_defaults(tmp_path):
    seed = load_scenario(SCENARIOS / "seed.toml")
    empty = load_scenario(write(tmp_path, ""))
    assert seed.name == "seed"
    assert (seed.preset, seed.scenario, seed.options) == (
        empty.preset,
        empty.scenario,
        empty.options,
    )


def test_every_closed_loop_key_reaches_its_object(tmp_path):
    text = """
name = "everything"
description = "all keys"

[vehicle]
preset = "report"
frame = "x"

[controller]
type = "seed-pd"
thrust_law = "acceleration"
rate = 500

[controller.gains]
kp_z = 2.5
kd_psi = 0.35

[setpoints]
step_time = 0.5
z = 2.0
phi = -0.25
theta = 0.125
psi = 0.5

[simulation]
duration = 4.0
dt = 0.0005
integrator = "semi-implicit"
attitude = "quaternion"
gimbal_limit_deg = 80.0

[initial]
position = [1.0, 2.0, 3.0]
velocity = [0.5, -0.5, 0.25]
quaternion = [2.0, 0.0, 0.0, 0.0]
body_rates = [0.1, -0.2, 0.3]

[actuator]
model = "rotors"
min_speed = 50
max_speed = 900.0
time_constant = 0.03
gyroscopic = true
rotor_inertia = 1e-4

[aerodynamics]
linear_drag = [0.1, 0.2, 0.3]
quadratic_drag = [0.01, 0.02, 0.03]
rotational_damping = [1e-3, 2e-3, 3e-3]

[wind]
constant = [1.0, -1.0, 0.0]

[[wind.step]]
time = 2.0
velocity = [1.0, 0.0, 0.0]

[[wind.step]]
time = 3.0
velocity = [0.0, 0.0, -0.5]

[[wind.gust]]
start = 3.0
duration = 1.0
amplitude = [0.0, 2.0, 0.0]

[wind.turbulence]
sigma = [1.0, 1.0, 0.5]
length_scale = [200.0, 200.0, 50.0]
airspeed = 10.0
seed = 7

[sensors]
seed = 2

[sensors.noise]
z = 0.01
r = 0.002

[sensors.bias]
phi = 0.001
vx = -0.05

[output]
figures = false
"""
    spec = load_scenario(write(tmp_path, text))
    report = preset("report")
    assert spec.name == "everything" and spec.description == "all keys"
    assert spec.figures is False
    assert spec.preset.name == "report-modified"
    assert spec.preset.vehicle == report.vehicle
    assert spec.preset.thrust_law is ThrustLaw.ACCELERATION
    assert spec.preset.gains == dataclasses.replace(report.gains, kp_z=2.5, kd_psi=0.35)
    assert "controller.thrust_law" in spec.preset.description

    assert spec.scenario.amplitudes == (2.0, -0.25, 0.125, 0.5)
    assert spec.scenario.step_time == 0.5
    assert spec.scenario.duration == 4.0
    assert spec.scenario.dt == 0.0005
    assert spec.scenario.initial_state == (
        1.0, 2.0, 3.0, 0.5, -0.5, 0.25, 0.0, 0.0, 0.0, 0.1, -0.2, 0.3,
    )  # fmt: skip
    assert spec.scenario.initial_quaternion == (1.0, 0.0, 0.0, 0.0)

    options = spec.options
    assert (options.attitude, options.integrator, options.frame) == (
        "quaternion",
        "semi-implicit",
        "x",
    )
    assert options.control_rate == 500.0
    assert options.controller == "seed-pd" and options.open_loop is None
    assert options.gimbal_limit_deg == 80.0
    assert options.actuator == Actuator("rotors", 50.0, 900.0, 0.03)
    assert options.gyroscopic is True and options.rotor_inertia == 1e-4
    assert options.aerodynamics == Aerodynamics(
        (0.1, 0.2, 0.3), (0.01, 0.02, 0.03), (1e-3, 2e-3, 3e-3)
    )
    assert options.wind == Wind(
        constant=(1.0, -1.0, 0.0),
        steps=(WindStep(2.0, (1.0, 0.0, 0.0)), WindStep(3.0, (0.0, 0.0, -0.5))),
        gusts=(WindGust(3.0, 1.0, (0.0, 2.0, 0.0)),),
        turbulence=DrydenTurbulence((1.0, 1.0, 0.5), (200.0, 200.0, 50.0), 10.0, seed=7),
    )
    noise = [0.0] * 12
    noise[layout.Z], noise[layout.R] = 0.01, 0.002
    bias = [0.0] * 12
    bias[layout.PHI], bias[layout.VX] = 0.001, -0.05
    assert options.sensors == Sensors(tuple(noise), tuple(bias), seed=2)


def test_open_loop_constant_rotor_speeds_from_euler_angles(tmp_path):
    text = """
[controller]
type = "none"
rate = 100.0

[open_loop]
kind = "rotor_speeds"
values = [200, 210.5, 220, 230]

[simulation]
duration = 0.5

[initial]
euler = [0.1, -0.2, 0.3]
"""
    spec = load_scenario(write(tmp_path, text))
    assert not spec.closed_loop
    assert spec.options.controller == "none"
    assert spec.options.control_rate == 100.0
    assert spec.options.open_loop == OpenLoop("rotor_speeds", ((0.0, 200.0, 210.5, 220.0, 230.0),))
    # No setpoints in open loop: nothing steps, and a short run needs no step time in it.
    assert spec.scenario.amplitudes == (0.0, 0.0, 0.0, 0.0)
    assert spec.scenario.duration == 0.5
    assert spec.scenario.initial_state[layout.PHI : layout.PSI + 1] == (0.1, -0.2, 0.3)
    assert spec.scenario.initial_quaternion is None
    # The gains and thrust law are the preset's, unused.
    assert spec.preset == preset("script")


def test_open_loop_table_of_inputs(tmp_path):
    text = """
[controller]
type = "none"

[open_loop]
kind = "inputs"
table = [[0, 6.0, 0, 0, 0], [1.5, 7, 0.01, -0.02, 0.003]]
"""
    spec = load_scenario(write(tmp_path, text))
    assert spec.options.open_loop == OpenLoop(
        "inputs", ((0.0, 6.0, 0.0, 0.0, 0.0), (1.5, 7.0, 0.01, -0.02, 0.003))
    )


def test_vehicle_overrides_of_a_preset(tmp_path):
    spec = load_scenario(write(tmp_path, '[vehicle]\npreset = "report"\nIz = 0.014\nmass = 1\n'))
    report = preset("report")
    assert spec.preset.vehicle == dataclasses.replace(report.vehicle, Iz=0.014, mass=1.0)
    assert spec.preset.gains == report.gains
    assert spec.preset.thrust_law is ThrustLaw.FORCE
    assert spec.preset.name == "report-modified"
    assert "vehicle.mass" in spec.preset.description and "vehicle.Iz" in spec.preset.description
    # Without a preset the overrides apply to the script's.
    spec = load_scenario(write(tmp_path, "[vehicle]\ng = 9.80665\n"))
    assert spec.preset.vehicle == dataclasses.replace(preset("script").vehicle, g=9.80665)


def test_an_override_equal_to_the_preset_keeps_its_name(tmp_path):
    text = '[vehicle]\nmass = 0.65\n[controller]\nthrust_law = "acceleration"\n'
    text += "[controller.gains]\nkp_z = 1.8\n"
    assert load_scenario(write(tmp_path, text)).preset == preset("script")


ALL_EIGHT = """
mass = 1.2
arm_length = 0.25
thrust_factor = 5e-5
torque_factor = 1.1e-6
Ix = 0.015
Iy = 0.016
Iz = 0.026
g = 9.81
"""
CUSTOM = VehicleParams(1.2, 0.25, 5e-5, 1.1e-6, 0.015, 0.016, 0.026, 9.81)


@pytest.mark.parametrize("preset_line", ["", 'preset = "none"\n'])
def test_a_vehicle_given_in_full(tmp_path, preset_line):
    spec = load_scenario(write(tmp_path, "[vehicle]\n" + preset_line + ALL_EIGHT))
    assert spec.preset.name == "custom"
    assert spec.preset.vehicle == CUSTOM
    # Gains and thrust law of the default preset.
    assert spec.preset.gains == preset("script").gains
    assert spec.preset.thrust_law is ThrustLaw.ACCELERATION


def test_a_vehicle_in_full_with_its_own_gains(tmp_path):
    text = "[vehicle]\n" + ALL_EIGHT + "[controller]\nthrust_law = 'force'\n"
    text += "[controller.gains]\n" + "\n".join(f"{n} = {i + 1}" for i, n in enumerate(
        ("kp_z", "kp_phi", "kp_theta", "kp_psi", "kd_z", "kd_phi", "kd_theta", "kd_psi")
    ))  # fmt: skip
    spec = load_scenario(write(tmp_path, text))
    assert spec.preset.name == "custom"
    assert spec.preset.gains == PDGains(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
    assert spec.preset.thrust_law is ThrustLaw.FORCE


def test_setpoints_default_to_zero_once_the_table_is_given(tmp_path):
    spec = load_scenario(write(tmp_path, "[setpoints]\nphi = 1.0\n"))
    assert spec.scenario.amplitudes == (0.0, 1.0, 0.0, 0.0)
    assert spec.scenario.step_time == StepScenario.seed().step_time


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_loads(path):
    spec = load_scenario(path)
    assert spec.name == path.stem
    assert spec.description


def test_the_examples_cover_every_feature():
    expected = {
        "seed", "report", "single_roll", "quaternion", "x_frame", "control_rate", "motors",
        "gyroscopic", "drag_wind", "turbulence", "sensors", "open_loop_rotor_speeds",
        "open_loop_table", "custom_vehicle", "loop_quaternion",
    }  # fmt: skip
    assert expected <= {p.stem for p in EXAMPLES}


OPEN_LOOP = '[controller]\ntype = "none"\n[open_loop]\nkind = "inputs"\nvalues = [6, 0, 0, 0]\n'
DRAG = "[aerodynamics]\nlinear_drag = [0.1, 0.1, 0.1]\n"

BAD_FILES = [
    # (file text, key named, part of the reason)
    ("controler = {}\n", "controler", "did you mean 'controller'"),
    ("[controller]\ngainz = {kp_z = 1}\n", "controller.gainz", "unknown key in [controller]"),
    ("[sensors.noise]\nzz = 0.1\n", "sensors.noise.zz", "did you mean 'z'"),
    ('[simulation]\ndt = "fast"\n', "simulation.dt", "must be a number"),
    ("[vehicle]\nmass = true\n", "vehicle.mass", "must be a number, got true"),
    ("[vehicle]\nmass = -1\n", "vehicle.mass", "must be positive, got -1"),
    ("[simulation]\ndt = -0.001\n", "simulation.dt", "must be positive"),
    ("[simulation]\nduration = 0\n", "simulation.duration", "must be positive"),
    ("[aerodynamics]\nlinear_drag = [0.1, nan, 0.1]\n", "aerodynamics.linear_drag[1]", "finite"),
    ("[setpoints]\nz = inf\n", "setpoints.z", "must be finite"),
    ("[initial]\nquaternion = [0, 0, 0, 0]\n", "initial.quaternion", "non-zero norm"),
    ("[initial]\neuler = [0, 0, 0]\nquaternion = [1, 0, 0, 0]\n", "initial.quaternion", "not both"),
    ("[initial]\nposition = [0, 0]\n", "initial.position", "3 entries"),
    ('[actuator]\nmodel = "rotors"\nmax_speed = 200\n', "actuator.max_speed", "hover speed"),
    ('[actuator]\nmodel = "rotors"\nmin_speed = 500\nmax_speed = 400\n', "actuator.max_speed",
     "must exceed"),
    ('[simulation]\nintegrator = "rk5"\n', "simulation.integrator", "did you mean 'rk4'"),
    ("[controller]\nrate = 300\n", "controller.rate", "whole number"),
    ("[simulation]\nduration = 0.5\n", "setpoints.step_time", "must lie in"),
    ("[simulation]\ngimbal_limit_deg = 95\n", "simulation.gimbal_limit_deg", "below 90"),
    ("[wind]\nconstant = [1, 0, 0]\n", "wind", "only through drag"),
    (DRAG + "[[wind.gust]]\nstart = 1\nduration = 0\namplitude = [1, 0, 0]\n",
     "wind.gust[0].duration", "must be positive"),
    (DRAG + "[wind.step]\ntime = 1\nvelocity = [1, 0, 0]\n", "wind.step", "array of tables"),
    (DRAG + "[wind.turbulence]\nsigma = [1, 1, 1]\nairspeed = 10\n",
     "wind.turbulence.length_scale", "missing"),
    ("[sensors]\nseed = 1.5\n", "sensors.seed", "must be an integer"),
    (DRAG + "[wind.turbulence]\nsigma = [1, 1, 1]\nlength_scale = [9, 9, 9]\nairspeed = 10\n"
     "seed = 9223372036854775808\n", "wind.turbulence.seed", "must lie in [0, 2^63)"),
    ("[sensors.noise]\nz = -0.1\n", "sensors.noise.z", "non-negative"),
    ('[controller]\ntype = "none"\n', "open_loop", "needs an [open_loop] table"),
    ('[controller]\ntype = "none"\n[open_loop]\nvalues = [1, 1, 1, 1]\n', "open_loop.kind",
     "missing"),
    ('[controller]\ntype = "none"\n[open_loop]\nkind = "rotor_speeds"\nvalues = [1, -1, 1, 1]\n',
     "open_loop.values[1]", "non-negative"),
    ('[controller]\ntype = "none"\n[open_loop]\nkind = "inputs"\ntable = [[0.5, 1, 1, 1, 1]]\n',
     "open_loop.table", "start at t = 0"),
    ('[open_loop]\nkind = "inputs"\nvalues = [1, 1, 1, 1]\n', "open_loop", "controller.type"),
    (OPEN_LOOP + "[setpoints]\nz = 1\n", "setpoints", "only used with"),
    (OPEN_LOOP.replace("[open_loop]", "[controller.gains]\nkp_z = 1\n[open_loop]"),
     "controller.gains", "only used with"),
    ('[vehicle]\npreset = "none"\nmass = 1.0\n', "vehicle.arm_length", "needs all of"),
    ('[vehicle]\npreset = "scrpt"\n', "vehicle.preset", "did you mean 'script'"),
    ('vehicle = "script"\n', "vehicle", "must be a table"),
    ('[output]\nfigures = "yes"\n', "output.figures", "true or false"),
    ('name = "a/b"\n', "name", "folder name"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "key", "reason"), BAD_FILES, ids=[b[1] for b in BAD_FILES])
def test_a_bad_file_is_refused_naming_file_and_key(tmp_path, text, key, reason):
    path = write(tmp_path, text, "bad.toml")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    error = caught.value
    message = str(error)
    assert isinstance(error, ValueError)
    assert error.key == key
    assert message.startswith(f"{path}: {key}: "), message
    assert reason in message
    assert "\n" not in message


def test_a_toml_syntax_error_is_one_line_with_the_position(tmp_path):
    path = write(tmp_path, "[simulation\ndt = 0.001\n", "broken.toml")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: invalid TOML: ")
    assert "line 1" in message and "\n" not in message


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(ScenarioFileError, match="no such file"):
        load_scenario(tmp_path / "absent.toml")


def test_non_finite_values_are_refused_everywhere_a_number_goes(tmp_path):
    """TOML's nan and inf, in a scalar, a vector, a table of states and an open-loop table."""
    cases = {
        "[simulation]\ndt = nan\n": "simulation.dt",
        "[initial]\nbody_rates = [0, -inf, 0]\n": "initial.body_rates[1]",
        "[sensors.bias]\npsi = nan\n": "sensors.bias.psi",
        OPEN_LOOP.replace("values = [6, 0, 0, 0]", "table = [[0, 6, 0, inf, 0]]"): (
            "open_loop.table[0][3]"
        ),
    }
    for text, key in cases.items():
        with pytest.raises(ScenarioFileError) as caught:
            load_scenario(write(tmp_path, text))
        assert caught.value.key == key
        assert "finite" in caught.value.reason


def test_the_runspec_is_frozen(tmp_path):
    spec = load_scenario(write(tmp_path, ""))
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.name = "other"  # type: ignore[misc]


def test_checked_flight_gives_the_arrays_of_its_run_spec():
    # A sweep flies the arrays the loader's check built: they must hold the file's values
    # (written out here) where the compiled loops read them.
    from quadsim.io.scenario_file import checked_flight_from_dict, run_spec_from_dict
    from quadsim.physics.wind import WIND_CONSTANT

    data = {"setpoints": {"z": 1.0}, "vehicle": {"mass": 0.7},
            "wind": {"constant": [1.0, 0.0, 0.0]},
            "aerodynamics": {"linear_drag": [0.1, 0.1, 0.1]}}  # fmt: skip
    run, arrays = checked_flight_from_dict(data)
    assert run == run_spec_from_dict(data)
    assert run.preset.vehicle.mass == 0.7
    # The script preset's vehicle with the mass changed, and the inverses the loops use.
    par = arrays.par
    assert par[layout.PAR_MASS] == 0.7 and par[layout.PAR_INV_MASS] == 1.0 / 0.7
    assert (par[layout.PAR_ARM], par[layout.PAR_B], par[layout.PAR_D]) == (0.23, 3.13e-5, 7.5e-7)
    assert (par[layout.PAR_IX], par[layout.PAR_IY], par[layout.PAR_IZ]) == (7.5e-3, 7.5e-3, 1.3e-2)
    assert par[layout.PAR_INV_IZ] == 1.0 / 1.3e-2 and par[layout.PAR_G] == 9.81
    # Table 2's gains for the PD loops.
    assert sorted(arrays.gains) == sorted([1.8, 0.4, 0.6, 0.3, 2.0, 0.2, 0.2, 0.2])
    phys = arrays.phys
    assert list(phys[layout.PHYS_DRAG_LIN : layout.PHYS_DRAG_LIN + 3]) == [0.1, 0.1, 0.1]
    assert list(phys[layout.PHYS_DRAG_QUAD : layout.PHYS_DRAG_QUAD + 3]) == [0.0, 0.0, 0.0]
    assert phys[layout.PHYS_GIMBAL_LIMIT] == pytest.approx(89.0 * np.pi / 180.0, rel=1e-15)
    # One wind row: constant, from t = 0, towards +x at 1 m/s.
    np.testing.assert_array_equal(arrays.wind_events, [[WIND_CONSTANT, 0.0, 0.0, 1.0, 0.0, 0.0]])
    assert arrays.options[layout.OPT_AERODYNAMICS] == 1
    assert arrays.options[layout.OPT_CONTROL_DECIMATION] == 1
    assert arrays.h == 0.001
    # At rest at the origin, rotors included (euler body: 12 states + 4 rotor speeds).
    np.testing.assert_array_equal(arrays.x0, np.zeros(16))
