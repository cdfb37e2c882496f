"""The vehicle library: its sources, quadsim's figures against theirs, its gains flown again.

The published figures below are typed from the sources themselves (the rows of Bitcraze's
thrust table, RflySim's motor curve and hover throttle, the x500's SDF numbers), not read from
quadsim's files, so a wrong value or conversion in a file fails here.
"""

from __future__ import annotations

import math
import re
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

import quadsim
from cli_helpers import run_cli, stderr_lines
from quadsim.io.scenario_file import load_scenario, run_spec_from_dict
from quadsim.physics import vehicles
from quadsim.physics.params import preset
from quadsim.report.vehicles import DOC_MARKER, markdown

ROOT = Path(__file__).resolve().parents[1]
REAL = [name for name, v in vehicles.library().items() if not v.ideal]
RPM = 60.0 / (2.0 * math.pi)

# Bitcraze, "PWM to Thrust", 2015 table: total thrust of the four rotors (g), average rpm.
BITCRAZE_THRUST_G = [0.0, 1.6, 4.8, 7.9, 10.9, 13.9, 17.3, 21.0, 24.4, 28.6, 32.8, 37.3, 41.7,
                     46.0, 51.9, 57.9]  # fmt: skip
BITCRAZE_RPM = [0, 4485, 7570, 9374, 10885, 12277, 13522, 14691, 15924, 17174, 18179, 19397,
                20539, 21692, 22598, 23882]  # fmt: skip


def test_the_library_holds_the_seed_presets_and_three_real_vehicles():
    assert list(vehicles.library())[:2] == ["script", "report"]
    assert set(REAL) == {"crazyflie2", "f450", "x500"}
    for name in ("script", "report"):
        assert vehicles.vehicle(name).preset == preset(name)


@pytest.mark.parametrize("name", REAL)
def test_every_value_cites_a_source_and_every_source_is_cited(name):
    v = vehicles.vehicle(name)
    cited = {e.source for section in v.values.values() for e in section.values()}
    assert cited == set(v.sources)
    for section in v.values.values():
        for key, entry in section.items():
            # A value is traced to what the source prints, or is quadsim's own (g, gains).
            assert entry.published or entry.source == "quadsim" or entry.note, key


#: (vehicle, section, key): (the number as the source prints it, the value in quadsim's units
#: by the file's stated conversion), typed from the sources (not from the files).
PUBLISHED = {
    ("crazyflie2", "vehicle", "mass"): ("0.027", 0.027),
    ("crazyflie2", "vehicle", "arm_length"): ("0.046", 0.046),
    ("crazyflie2", "vehicle", "thrust_factor"): ("23882", 0.0579 * 9.81 / 4 / (23882 / RPM) ** 2),
    ("crazyflie2", "vehicle", "torque_factor"): ("0.005964552", 0.005964552 * 2.270e-8),
    ("crazyflie2", "vehicle", "Ix"): ("16.571710e-6", 16.571710e-6),
    ("crazyflie2", "vehicle", "Iy"): ("16.655602e-6", 16.655602e-6),
    ("crazyflie2", "vehicle", "Iz"): ("29.261652e-6", 29.261652e-6),
    ("crazyflie2", "actuator", "max_speed"): ("23882", 23882 / RPM),
    ("crazyflie2", "actuator", "time_constant"): ("0.072", 0.072),
    ("f450", "vehicle", "mass"): ("1.4", 1.4),
    ("f450", "vehicle", "arm_length"): ("0.225", 0.225),
    ("f450", "vehicle", "thrust_factor"): ("1.105e-05", 1.105e-5),
    ("f450", "vehicle", "torque_factor"): ("1.779e-07", 1.779e-7),
    ("f450", "vehicle", "Ix"): ("0.0241", 0.0241),
    ("f450", "vehicle", "Iy"): ("0.0239", 0.0239),
    ("f450", "vehicle", "Iz"): ("0.0386", 0.0386),
    ("f450", "actuator", "max_speed"): ("1148", 1148.0 * 1.0 - 141.4),
    ("f450", "actuator", "time_constant"): ("0.02", 0.02),
    ("f450", "actuator", "rotor_inertia"): ("0.0001287", 1.287e-4),
    ("x500", "vehicle", "mass"): ("0.016076923", 2.0 + 4 * 0.016076923076923075),
    ("x500", "vehicle", "arm_length"): ("0.174", 0.174 * math.sqrt(2.0)),
    ("x500", "vehicle", "thrust_factor"): ("8.54858e-06", 8.54858e-6),
    ("x500", "vehicle", "torque_factor"): ("0.016", 0.016 * 8.54858e-6),
    ("x500", "actuator", "min_speed"): ("150", 150.0),
    ("x500", "actuator", "max_speed"): ("1000", 1000.0),
    ("x500", "actuator", "time_constant"): ("0.0125", 0.0125),
    ("x500", "actuator", "rotor_inertia"): ("2.6499e-5", 2.6499e-5),
}


@pytest.mark.parametrize("where", sorted(PUBLISHED), ids=lambda w: ".".join(w))
def test_each_value_is_what_its_source_publishes_after_the_stated_conversion(where):
    name, section, key = where
    printed, expected = PUBLISHED[where]
    entry = vehicles.vehicle(name).values[section][key]
    assert printed in entry.published, (entry.published, printed)
    # The files round the conversions to 4 significant figures at most.
    assert entry.value == pytest.approx(expected, rel=5e-4), (where, entry.value, expected)


def test_crazyflie_against_bitcraze_thrust_table():
    cf = vehicles.vehicle("crazyflie2")
    p = cf.params
    # The thrust factor is the table's top row: 57.9 g at 23882 rpm.
    b_top = 57.9e-3 * 9.81 / 4 / (23882 / RPM) ** 2
    assert p.thrust_factor == pytest.approx(b_top, rel=2e-3)
    # Hover: the rpm at which the table's thrust equals the weight (27 g), interpolated.
    hover_rpm = np.interp(p.mass * 1e3, BITCRAZE_THRUST_G, BITCRAZE_RPM)
    assert hover_rpm == pytest.approx(16698, abs=1)
    assert cf.hover_speed() * RPM == pytest.approx(hover_rpm, rel=0.03)
    assert cf.number("published", "hover_speed_rpm") == pytest.approx(hover_rpm, abs=1)
    # Thrust-to-weight: "at 93.75 % PWM the thrust is about 58 g".
    assert cf.thrust_to_weight() == pytest.approx(57.9 / 27.0, rel=2e-3)
    # A pure quadratic fitted to the table's upper half agrees with the factor within 3 %.
    thrust = np.array(BITCRAZE_THRUST_G[8:]) * 1e-3 * 9.81 / 4
    w = np.array(BITCRAZE_RPM[8:]) / RPM
    assert (thrust @ w**2) / (w**2 @ w**2) == pytest.approx(p.thrust_factor, rel=0.03)


def test_f450_reproduces_rflysims_hover_throttle():
    f = vehicles.vehicle("f450")
    # RflySim: w = 1148 sigma - 141.4 rad/s; BattHoverThr = 0.609.
    throttle = (f.hover_speed() + 141.4) / 1148.0
    assert throttle == pytest.approx(0.609, abs=0.001)
    assert f.number("actuator", "max_speed") == pytest.approx(1148.0 - 141.4)


def test_x500_from_its_sdf_numbers():
    x = vehicles.vehicle("x500")
    mass = 2.0 + 4 * 0.016076923076923075
    assert x.params.mass == pytest.approx(mass)
    assert x.params.arm_length == pytest.approx(math.hypot(0.174, 0.174))
    assert x.params.torque_factor == pytest.approx(0.016 * 8.54858e-06)
    assert x.hover_speed() == pytest.approx(math.sqrt(mass * 9.81 / (4 * 8.54858e-06)))
    assert x.thrust_to_weight() == pytest.approx(4 * 8.54858e-06 * 1000.0**2 / (mass * 9.81))
    # The composite inertia exceeds the base link's by the rotor links, as it must.
    assert 0.02166666666666667 < x.params.Ix < 0.0245
    assert 0.04 < x.params.Iz < 0.0445


@pytest.mark.parametrize("name", REAL)
def test_a_scenario_flies_the_vehicle_with_its_frame_rotors_and_drag(name):
    v = vehicles.vehicle(name)
    spec = run_spec_from_dict({"vehicle": {"preset": name}})
    assert spec.preset.vehicle == v.params
    assert spec.options.frame == v.frame
    assert spec.options.actuator.model == "rotors"
    assert spec.options.actuator.max_speed == v.number("actuator", "max_speed")
    assert spec.options.actuator.time_constant == v.number("actuator", "time_constant")
    assert spec.options.aerodynamics.linear_drag == v.number("aerodynamics", "linear_drag")
    # Any key can still be overridden.
    changed = run_spec_from_dict(
        {"vehicle": {"preset": name, "mass": 2 * v.params.mass, "frame": "+"},
         "actuator": {"model": "ideal"}, "aerodynamics": {"linear_drag": [0.0, 0.0, 0.0]}}
    )  # fmt: skip
    assert changed.preset.vehicle.mass == 2 * v.params.mass
    assert changed.preset.vehicle.Ix == v.params.Ix
    assert changed.options.frame == "+"
    assert changed.options.actuator.model == "ideal"
    assert changed.options.aerodynamics.linear_drag == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", REAL)
def test_each_vehicle_hovers_with_its_gains(name):
    still = {"step_time": 1.0}  # no step: every setpoint stays 0
    spec = run_spec_from_dict(
        {"vehicle": {"preset": name}, "setpoints": still, "simulation": {"duration": 5.0}}
    )
    result = quadsim.simulate(spec.preset, spec.scenario, spec.options)
    assert result.success
    assert np.max(np.abs(result.states)) < 1e-9
    w = result["w1"]
    assert w[-1] == pytest.approx(vehicles.vehicle(name).hover_speed(), rel=1e-9)


def _recorded_tunes(name: str) -> dict[str, tuple[str, str]]:
    """Channel -> (scenario file, targets) of each ``quadsim tune`` command in the file."""
    path = ROOT / "src/quadsim/physics/vehicle_data" / f"{name}.toml"
    gains = tomllib.loads(path.read_text(encoding="utf-8"))["gains"]
    tunes = {}
    for entry in gains.values():
        words = shlex.split(entry["conversion"])
        assert words[:2] == ["quadsim", "tune"]
        channel = words[words.index("--channel") + 1]
        tunes[channel] = (words[2], words[words.index("--target") + 1])
    return tunes


@pytest.mark.parametrize("name", REAL)
def test_each_vehicle_settles_its_steps_as_its_recorded_tunes_say(name):
    tunes = _recorded_tunes(name)
    assert set(tunes) == {"altitude", "roll", "pitch", "yaw"}
    files = {file for file, _ in tunes.values()}
    assert files == {f"scenarios/{name}_step.toml"}
    spec = load_scenario(ROOT / files.pop())
    assert spec.preset.name == name
    result = quadsim.simulate(spec.preset, spec.scenario, spec.options)
    assert result.success
    state = {"altitude": "z", "roll": "phi", "pitch": "theta", "yaw": "psi"}
    for channel, (_, text) in tunes.items():
        metrics = quadsim.step_metrics(
            result.t, result[state[channel]], step_time=spec.scenario.step_time
        )
        for target in text.split(","):
            metric, bound = target.split("<=")
            value = getattr(metrics, metric)
            assert value is not None and value <= float(bound), (channel, target, value)


def test_quadsim_vehicles_lists_and_shows():
    listed = run_cli("vehicles")
    assert listed.returncode == 0, listed.stderr
    for name in vehicles.library():
        assert re.search(rf"^{name}\s", listed.stdout, re.MULTILINE)
    shown = run_cli("vehicles", "crazyflie2")
    assert shown.returncode == 0
    assert "thrust_factor = 2.27e-08 N s²   [bitcraze-thrust]" in shown.stdout
    assert "23882 rpm" in shown.stdout
    assert "hover speed sqrt(m g / 4 b) = 1707.9 rad/s" in shown.stdout


def test_an_unknown_vehicle_is_one_line_with_a_suggestion(tmp_path):
    shown = run_cli("vehicles", "crazyflie")
    assert shown.returncode == 2
    assert stderr_lines(shown) == [
        "quadsim: error: no vehicle 'crazyflie' (did you mean 'crazyflie2'?); vehicles: "
        + ", ".join(vehicles.library())
    ]
    scenario = tmp_path / "s.toml"
    scenario.write_text('[vehicle]\npreset = "x5000"\n')
    ran = run_cli("run", str(scenario), "--out", str(tmp_path / "out"))
    assert ran.returncode == 2
    (line,) = stderr_lines(ran)
    assert "vehicle.preset" in line and "'x500'" in line
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["vehicle"].pop("mass"), "[vehicle] misses 'mass'"),
        (lambda d: d["vehicle"]["mass"].update(source="nowhere"), "not in [sources]"),
        (lambda d: d["vehicle"]["mass"].update(value=-1.0), "value must be"),
        (lambda d: d["actuator"]["max_speed"].update(value=500.0), "cannot carry the weight"),
        (lambda d: d.update(frame="h"), "frame must be one of"),
        (lambda d: d["vehicle"]["mass"].update(unit="kg"), "unknown key 'unit'"),
    ],
)
def test_a_broken_vehicle_file_names_the_key(change, message):
    path = ROOT / "src/quadsim/physics/vehicle_data/x500.toml"
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    change(document)
    with pytest.raises(ValueError, match=re.escape(message)):
        vehicles.parse_vehicle("x500", document)


def test_docs_vehicles_md_is_current():
    text = (ROOT / "docs/vehicles.md").read_text(encoding="utf-8")
    assert DOC_MARKER in text
    assert text[text.index(DOC_MARKER) :] == markdown(), "run `make docs`"
