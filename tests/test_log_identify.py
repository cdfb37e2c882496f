"""The model against a flight log (``quadsim.logs.model_replay``) and system identification
(``quadsim identify``), held against flights whose parameters are known.

- A simulated flight of the x500 (known parameters, its IMU's datasheet noise) written as the
  PX4 ULog an autopilot keeps (the IMU at 200 Hz, the attitude at 50 Hz, the position and the
  motors at 10 Hz) and imported by ``quadsim log``, the whole way a real log goes: the fit
  recovers the full thrust, the moments of inertia, the torque factor and the linear drag
  within their reported uncertainties (three standard deviations) and within a few percent,
  the curve factor within its uncertainty, and says it cannot see the motors' 12.5 ms lag
  between 10 Hz samples. With the motors logged at 250 Hz it finds the lag within three
  standard deviations and 20 %.
- PX4's SITL log (pyulog's sample, flown by jMAVSim, whose iris is public:
  tests/data/vehicles/jmavsim_iris.toml): the fitted full thrust is jMAVSim's 4.0 N within its
  uncertainty; the take-off's few seconds do not determine the inertias, and it says so.
- The replay: the true vehicle predicts the simulated flight to within the IMU's noise; a
  thrust 10 % low gives the acceleration error that 10 % of the thrust makes, m f_z / 10.
- The command: the file it writes flies (``[vehicle] file``) and ``quadsim vehicles --file``
  reads it; bad input is one line, exit 2, nothing written.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from log_flights import write_log_folder
from quadsim.cli import main
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.logs.actuation import Actuation
from quadsim.logs.identify import identify
from quadsim.logs.importing import import_log
from quadsim.logs.logged_flight import read_logged_flight
from quadsim.logs.model_replay import replay_model
from quadsim.logs.thrust_curve import command_for, thrust_fraction
from quadsim.physics.vehicles import parse_vehicle, read_vehicle_file, vehicle, vehicle_toml

DATA = Path(__file__).parent / "data"
SITL = DATA / "ulog" / "sample_px4_events.ulg"
JMAVSIM = DATA / "vehicles" / "jmavsim_iris.toml"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """The x500's flight as a log, its motors at 10 Hz, and the same at 250 Hz."""
    root = tmp_path_factory.mktemp("identify")
    write_log_folder(root / "slow", motor_rate=10.0)
    write_log_folder(root / "fast", motor_rate=250.0)
    return root


def _within(estimate, truth, sigmas=3.0, percent=3.0):
    assert estimate.determined, estimate
    assert abs(estimate.value - truth) <= sigmas * estimate.std, (estimate, truth)
    assert abs(estimate.value - truth) <= percent / 100 * abs(truth), (estimate, truth)


def test_the_fit_recovers_the_simulated_vehicle(simulated):
    x500 = vehicle("x500")
    truth = x500.params
    found = identify(read_logged_flight(simulated / "slow"), x500)
    e = found.estimates
    _within(e["vehicle.thrust_factor"], truth.thrust_factor, percent=1.0)
    _within(e["vehicle.Ix"], truth.Ix)
    _within(e["vehicle.Iy"], truth.Iy)
    _within(e["vehicle.torque_factor"], truth.torque_factor)
    for axis in range(2):
        _within(
            e[f"aerodynamics.linear_drag[{axis}]"], x500.number("aerodynamics", "linear_drag")[axis]
        )
    curve = e["actuator.thrust_curve"]
    assert curve.determined and abs(curve.value - 0.0) <= 3 * curve.std + 1e-12
    lag = e["actuator.time_constant"]
    assert not lag.determined and "10 Hz" in lag.reason
    assert lag.value == x500.number("actuator", "time_constant")  # kept
    assert not e["vehicle.mass"].determined and "--mass" in e["vehicle.mass"].reason
    # The held-out part is what the fit did not use.
    fit_end = found.fit_span[1]
    held = read_logged_flight(simulated / "slow").t[found.held_out]
    assert held.size > 0 and held.min() > fit_end


def test_fast_motor_logs_show_the_lag(simulated):
    x500 = vehicle("x500")
    found = identify(read_logged_flight(simulated / "fast"), x500, mass=x500.params.mass)
    lag = found.estimates["actuator.time_constant"]
    assert lag.determined, lag
    # Fitted on the thrust, lagged; 14.2 ± 0.8 ms when written: the accelerometer's sample is
    # taken a plant step (1 ms) after the command it answers.
    assert abs(lag.value - 0.0125) <= 3 * lag.std and abs(lag.value - 0.0125) <= 0.2 * 0.0125, lag
    _within(found.estimates["vehicle.Ix"], x500.params.Ix)


def test_a_wrong_mass_is_a_wrong_thrust(simulated):
    """The thrust is fitted from m f_z: a mass given 20 % high gives a thrust 20 % high."""
    x500 = vehicle("x500")
    flight = read_logged_flight(simulated / "slow")
    heavy = identify(flight, x500, mass=1.2 * x500.params.mass)
    ratio = heavy.value("vehicle.thrust_factor") / x500.params.thrust_factor
    assert ratio == pytest.approx(1.2, rel=0.01)


def test_the_sitl_log_gives_jmavsims_thrust(tmp_path):
    import_log(SITL, tmp_path)
    flight = read_logged_flight(tmp_path)
    iris = read_vehicle_file(JMAVSIM)
    found = identify(flight, iris, mass=0.8)
    thrust = found.estimates["vehicle.thrust_factor"]
    assert thrust.determined
    max_speed = iris.number("actuator", "max_speed")
    assert abs(thrust.value * max_speed**2 - 4.0) <= 3 * thrust.std * max_speed**2
    assert abs(thrust.value * max_speed**2 - 4.0) <= 0.1 * 4.0
    for key in ("vehicle.Ix", "vehicle.Iy", "actuator.time_constant"):
        assert not found.estimates[key].determined, found.estimates[key]
        assert found.estimates[key].reason


def test_the_replay_is_within_noise_on_the_true_vehicle_and_sees_a_wrong_thrust(
    simulated, tmp_path
):
    flight = read_logged_flight(simulated / "slow")
    x500 = vehicle("x500")
    act = Actuation.of_vehicle(x500, flight.rotors, 0.0)
    true = replay_model(flight, "x500", act, horizons=(0.02, 0.2, 1.0), stride=0.5)
    rms = true.rms()
    assert true.horizons.tolist() == pytest.approx([0.02, 0.2, 1.0])
    assert rms["attitude"][1] < 0.1 and rms["velocity"][1] < 0.01, rms
    # 10 % less thrust: every rotor's, in the vehicle file that the replay flies.
    weak = dataclasses.replace(x500, values={**x500.values, "vehicle": {
        **x500.values["vehicle"],
        "thrust_factor": dataclasses.replace(x500.values["vehicle"]["thrust_factor"],
                                             value=0.9 * x500.params.thrust_factor),
    }})  # fmt: skip
    path = tmp_path / "weak.toml"
    path.write_text(vehicle_toml(weak))
    weak_act = Actuation.of_vehicle(read_vehicle_file(path), flight.rotors, 0.0)
    low = replay_model(flight, path, weak_act, horizons=(0.02, 0.2, 1.0), stride=0.5)
    # Airborne the specific force is near g: a tenth of it missing, about 0.98 m/s².
    expected = 0.1 * np.median(np.abs(flight.specific_force[flight.airborne, 2]))
    assert low.rms()["acceleration"][0] == pytest.approx(expected, rel=0.15)
    assert np.all(np.diff(low.rms()["velocity"]) > 0)  # the error grows with the horizon
    assert low.rms()["velocity"][-1] == pytest.approx(expected * 1.0, rel=0.25)


def test_library_vehicles_round_trip_through_their_file_text():
    for name in ("x500", "f450", "crazyflie2"):
        v = vehicle(name)
        assert parse_vehicle(name, tomllib.loads(vehicle_toml(v, header="a\nb"))) == v


def test_the_command_writes_a_vehicle_that_flies(simulated, tmp_path, capsys):
    out = tmp_path / "my_x500.toml"
    figure = tmp_path / "replay.png"
    argv = ["identify", str(simulated / "slow"), "--vehicle", "x500", "--out", str(out),
            "--figure", str(figure)]  # fmt: skip
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "fitted vehicle.Ix" in printed and "kept   actuator.time_constant" in printed
    assert "before (the base vehicle)" in printed and figure.exists()
    fitted = read_vehicle_file(out)
    assert fitted.values["vehicle"]["Ix"].source == "log"
    assert (
        f"quadsim identify {simulated / 'slow'} --vehicle x500 --out {out}" in fitted.sources["log"]
    )
    assert "not determined" in fitted.values["actuator"]["time_constant"].note
    # Again onto its own file: replaced.
    assert main(argv) == 0
    capsys.readouterr()
    assert main(["vehicles", "--file", str(out)]) == 0
    assert "identified from a flight log" in capsys.readouterr().out
    scenario = {"vehicle": {"file": out.name}, "setpoints": {"z": 1.0},
                "simulation": {"duration": 1.0}}  # fmt: skip
    spec = run_spec_from_dict(scenario, source=str(tmp_path / "fly.toml"))
    assert spec.preset.vehicle.Ix == fitted.params.Ix
    assert spec.options.actuator.model == "rotors"


def test_bad_input_is_one_line_and_writes_nothing(simulated, tmp_path, capsys):
    foreign = tmp_path / "mine.toml"
    foreign.write_text("keep = 1\n")
    no_motors = tmp_path / "no_motors"
    shutil.copytree(simulated / "slow", no_motors)
    (no_motors / "inputs.csv").unlink()
    hexa = tmp_path / "hexa"
    shutil.copytree(simulated / "slow", hexa)
    run = json.loads((hexa / "run.json").read_text())
    run["parameters"]["CA_ROTOR_COUNT"] = 6
    (hexa / "run.json").write_text(json.dumps(run))
    slow, out = str(simulated / "slow"), str(tmp_path / "a.toml")
    cases = (
        ([str(tmp_path / "none"), "--vehicle", "x500", "--out", out], "no such file"),
        ([slow, "--vehicle", "x500", "--out", str(foreign)], "not written by quadsim identify"),
        ([slow, "--vehicle", "x500", "--out", str(tmp_path / "b.txt")], "must be a .toml file"),
        ([str(no_motors), "--vehicle", "x500", "--out", out], "no motor commands"),
        ([slow, "--vehicle", "x5000", "--out", out], "no vehicle 'x5000'"),
        ([str(hexa), "--vehicle", "x500", "--out", out], "has 6 rotors"),
        ([slow, "--vehicle", "x500", "--mass", "-1", "--out", out], "--mass"),
    )  # fmt: skip
    for argv, message in cases:
        assert main(["identify", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert foreign.read_text() == "keep = 1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hexa", "mine.toml", "no_motors"]


def test_a_scenario_names_its_vehicle_file_relative_to_itself(tmp_path):
    shutil.copy(JMAVSIM, tmp_path / "iris.toml")
    data = {"vehicle": {"file": "iris.toml"}, "simulation": {"duration": 2.0}}
    spec = run_spec_from_dict(data, source=str(tmp_path / "s.toml"))
    assert spec.preset.vehicle.mass == 0.8 and spec.options.frame == "x"
    assert spec.options.actuator.time_constant == 0.005
    with pytest.raises(ValueError, match=r"vehicle\.file: give a preset or a file, not both"):
        run_spec_from_dict({"vehicle": {"file": "iris.toml", "preset": "x500"}},
                           source=str(tmp_path / "s.toml"))  # fmt: skip
    with pytest.raises(ValueError, match=r"vehicle\.file: .*missing\.toml"):
        run_spec_from_dict({"vehicle": {"file": "missing.toml"}}, source=str(tmp_path / "s.toml"))
    assert math.isclose(spec.preset.vehicle.thrust_factor, 4.0e-6)


def test_the_command_curve_and_its_inverse():
    u = np.linspace(0.0, 1.0, 11)
    for factor in (0.0, 0.3, 1.0):
        fraction = thrust_fraction(u, factor)
        assert fraction[0] == 0.0 and fraction[-1] == pytest.approx(1.0)
        assert command_for(fraction, factor) == pytest.approx(u, abs=1e-12)
    assert thrust_fraction(0.5, 1.0) == pytest.approx(0.25)  # thrust ∝ speed², speed ∝ u
    assert thrust_fraction(0.5, 0.0) == pytest.approx(0.5)  # PX4's default: linear
    with pytest.raises(ValueError, match="THR_MDL_FAC"):
        thrust_fraction(0.5, 1.5)
