"""The sensor presets of the library's vehicles: their datasheet figures, converted to SI units
as each file says, are the defaults of a scenario's sensor tables on that vehicle (docs/sensors.md,
"Presets of the library's vehicles")."""

from __future__ import annotations

import copy
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.io.table_reader import ScenarioFileError
from quadsim.physics import vehicles
from quadsim.physics.sensor_config import (
    Accelerometer,
    Barometer,
    Gps,
    Gyroscope,
    Imu,
    Magnetometer,
)
from quadsim.report.vehicles import SENSOR_DOC_MARKERS, sensor_markdown

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src/quadsim/physics/vehicle_data"
REAL = [name for name, v in vehicles.library().items() if not v.ideal]

#: Standard gravity (m/s²), the g of the datasheets' µg (CGPM 1901, as ISO 80000-3).
STANDARD_G = 9.80665
DEGREE = math.pi / 180.0
#: The ISA's sea-level density (kg/m³): dp/dh = -ρ g turns a pressure into an altitude.
ISA_DENSITY = 1.225
#: The 50 % radius (CEP50) of a circular Gaussian per unit of its per-axis std: the radius r
#: within which 1 - exp(-r² / 2σ²) = 1/2 of the points lie.
CEP50 = math.sqrt(-2.0 * math.log(0.5))
#: The NEO-M8N's figures (u-blox UBX-15031086 R14, Table 1), per axis as the files take them.
NEO_M8N_POSITION = 2.5 / CEP50
NEO_M8N_VELOCITY = 0.05 / CEP50

#: (vehicle, section, key): (the figure as the source prints it, the value in SI units worked
#: out here from that figure), typed from the datasheets and firmware (not from the files).
DATASHEET = {
    # Bosch BMI088 datasheet, Table 4: 190 µg/√Hz on z (160 on x, y); one density, the larger.
    ("crazyflie2", "sensors.imu.accelerometer", "noise_density"): (
        "190 µg/√Hz", 190e-6 * STANDARD_G,
    ),
    # Table 5: 0.014 °/s/√Hz.
    ("crazyflie2", "sensors.imu.gyroscope", "noise_density"): ("0.014 °/s/√Hz", 0.014 * DEGREE),
    # The Crazyflie firmware: read at 1 kHz; ±24 g and ±2000 °/s over 16 bits.
    ("crazyflie2", "sensors.imu", "rate"): ("SENSORS_READ_RATE_HZ 1000", 1000.0),
    ("crazyflie2", "sensors.imu.accelerometer", "range"): ("RANGE_24G", 24 * STANDARD_G),
    ("crazyflie2", "sensors.imu.accelerometer", "resolution"): (
        "(2.0f * 24) / 65536.0f", 2 * 24 / 2**16 * STANDARD_G,
    ),
    ("crazyflie2", "sensors.imu.gyroscope", "range"): ("RANGE_2000_DPS", 2000 * DEGREE),
    ("crazyflie2", "sensors.imu.gyroscope", "resolution"): (
        "(2.0f *2000.0f) / 65536.0f", 2 * 2000 / 2**16 * DEGREE,
    ),
    # TDK ICM-42688-P datasheet, page 1: 70 µg/√Hz, 2.8 mdps/√Hz.
    **{
        (name, "sensors.imu.accelerometer", "noise_density"): ("70 µg/√Hz", 70e-6 * STANDARD_G)
        for name in ("x500", "f450")
    },
    **{
        (name, "sensors.imu.gyroscope", "noise_density"): ("2.8 mdps/√Hz", 2.8e-3 * DEGREE)
        for name in ("x500", "f450")
    },
    # TE MS5611-01BA03, p. 4: 0.012 mbar RMS at OSR 4096; 1 mbar = 100 Pa.
    **{
        (name, "sensors.barometer", "noise"): (
            "0.012 mbar at OSR 4096", 0.012 * 100.0 / (ISA_DENSITY * STANDARD_G),
        )
        for name in ("x500", "f450")
    },
    # Bosch BMP388 in the Crazyflie firmware's mode (×8, IIR coefficient 3, 50 Hz): Table 8's
    # 0.9 Pa RMS; the IIR recursion y += (x - y) / (c + 1) once per 20 ms as a first-order lag.
    ("crazyflie2", "sensors.barometer", "noise"): (
        "noise in pressure 0.9 Pa", 0.9 / (ISA_DENSITY * STANDARD_G),
    ),
    ("crazyflie2", "sensors.barometer", "time_constant"): (
        "/ (filter_coefficient + 1)", -(1 / 50) / math.log(1 - 1 / (3 + 1)),
    ),
    ("crazyflie2", "sensors.barometer", "rate"): ("SENSORS_READ_BARO_HZ 50", 50.0),
    # PX4's IST8310 driver: one read 20 ms after each single measurement.
    **{
        (name, "sensors.magnetometer", "rate"): ("ScheduleDelayed(20_ms)", 1 / 20e-3)
        for name in ("x500", "f450")
    },
    # u-blox NEO-M8N: 2.5 m CEP50 horizontal, 0.05 m/s (50 %), 5 Hz with GPS & GLONASS.
    **{
        (name, "sensors.gps", key): figure
        for name in ("x500", "f450")
        for key, figure in {
            "rate": ("5 Hz with GPS & GLONASS", 5.0),
            "position_error": ("accuracy 2.5 m", (NEO_M8N_POSITION, NEO_M8N_POSITION, 0.0)),
            "velocity_noise": ("Velocity accuracy 0.05 m/s", NEO_M8N_VELOCITY),
        }.items()
    },
}  # fmt: skip


def _spec(document: dict):
    return run_spec_from_dict(copy.deepcopy(document), source="test.toml", name="test")


def _file(name: str) -> dict:
    return tomllib.loads((DATA / f"{name}.toml").read_text(encoding="utf-8"))


@pytest.mark.parametrize("where", sorted(DATASHEET), ids=lambda w: ".".join(w))
def test_each_value_is_its_datasheet_figure_in_si_units(where):
    name, section, key = where
    printed, expected = DATASHEET[where]
    entry = vehicles.vehicle(name).values[section][key]
    assert printed in entry.published, (entry.published, printed)
    assert entry.conversion, where
    assert entry.value == pytest.approx(expected, rel=1e-9, abs=0.0), (where, entry.value)


def test_every_sensor_value_of_the_files_is_checked_against_its_datasheet():
    given = {
        (name, section, key)
        for name in REAL
        for section, entries in vehicles.vehicle(name).values.items()
        if section in vehicles.SENSOR_SECTIONS
        for key in entries
    }
    assert given == set(DATASHEET)


@pytest.mark.parametrize("name", REAL)
def test_each_vehicle_carries_an_imu_with_its_noise_densities(name):
    imu = vehicles.vehicle(name).sensor("imu")
    assert isinstance(imu, Imu)
    assert imu.accelerometer.noise_density > 0.0 and imu.gyroscope.noise_density > 0.0
    # What no datasheet prints is left at the declared default, not guessed.
    for part in (imu.accelerometer, imu.gyroscope):
        assert part.bias_instability == 0.0 and part.random_walk == 0.0
    assert imu.rate == (1000.0 if name == "crazyflie2" else Imu().rate)


def test_an_empty_imu_table_on_the_crazyflie_takes_exactly_the_files_values():
    sensors = _spec({"vehicle": {"preset": "crazyflie2"}, "sensors": {"imu": {}}}).options.sensors
    table = _file("crazyflie2")["sensors"]["imu"]
    accelerometer = {k: e["value"] for k, e in table["accelerometer"].items()}
    gyroscope = {k: e["value"] for k, e in table["gyroscope"].items()}
    assert sensors.imu == Imu(
        rate=table["rate"]["value"],
        accelerometer=Accelerometer(**accelerometer),
        gyroscope=Gyroscope(**gyroscope),
    )
    assert sensors.imu.gyroscope.noise_density == 0.014 * DEGREE
    # Only the table the scenario gives is fitted.
    assert sensors.fitted.keys() == {"imu"}


def test_a_key_the_scenario_gives_wins_and_the_others_keep_the_vehicles():
    document = {
        "vehicle": {"preset": "crazyflie2"},
        "sensors": {"imu": {"rate": 250.0, "gyroscope": {"noise_density": 1e-3}}},
    }
    imu = _spec(document).options.sensors.imu
    own = vehicles.vehicle("crazyflie2").sensor("imu")
    assert imu.rate == 250.0
    assert imu.gyroscope.noise_density == 1e-3
    assert imu.gyroscope.range == own.gyroscope.range
    assert imu.accelerometer == own.accelerometer


def test_a_barometer_table_on_the_x500_takes_the_ms5611():
    sensors = _spec({"vehicle": {"preset": "x500"}, "sensors": {"barometer": {}}}).options.sensors
    assert sensors.imu is None
    assert sensors.barometer == Barometer(noise=0.012 * 100.0 / (ISA_DENSITY * STANDARD_G))


def test_a_barometer_table_on_the_crazyflie_takes_the_bmp388():
    document = {"vehicle": {"preset": "crazyflie2"}, "sensors": {"barometer": {}}}
    sensors = _spec(document).options.sensors
    table = _file("crazyflie2")["sensors"]["barometer"]
    assert sensors.barometer == Barometer(**{k: e["value"] for k, e in table.items()})
    assert sensors.barometer.rate == 50.0
    assert sensors.barometer.noise == pytest.approx(0.9 / (ISA_DENSITY * STANDARD_G), rel=1e-12)
    # At the preset's rate the model's lag step, 1 - exp(-Δt / τ), is the datasheet's IIR
    # step 1 / (coefficient + 1) with the firmware's coefficient 3.
    step = 1.0 - math.exp(-(1 / sensors.barometer.rate) / sensors.barometer.time_constant)
    assert step == pytest.approx(1 / (3 + 1), rel=1e-12)
    assert sensors.fitted.keys() == {"barometer"}


def test_the_cep50_factor_is_the_circular_gaussians_median_radius():
    # The radius r of a circular Gaussian of per-axis std 1 is Rayleigh distributed; its
    # median, by numerical integration of r exp(-r²/2) from 0, holds half the points.
    r = np.linspace(0.0, CEP50, 200001)
    assert np.trapezoid(r * np.exp(-0.5 * r * r), r) == pytest.approx(0.5, rel=1e-9)
    assert abs(CEP50 - 1.1774) < 5e-5  # CEP50 = 1.1774 σ, as usually quoted


@pytest.mark.parametrize("name", ["x500", "f450"])
def test_empty_gps_and_magnetometer_tables_take_the_neo_m8n_and_the_ist8310(name):
    document = {"vehicle": {"preset": name}, "sensors": {"gps": {}, "magnetometer": {}}}
    sensors = _spec(document).options.sensors
    table = _file(name)["sensors"]
    assert sensors.gps == Gps(**{k: e["value"] for k, e in table["gps"].items()})
    assert sensors.gps == Gps(
        rate=5.0,
        position_error=(NEO_M8N_POSITION, NEO_M8N_POSITION, 0.0),
        velocity_noise=NEO_M8N_VELOCITY,
    )
    # What the datasheet does not print stays declared: no white position noise, no latency,
    # the declared correlation time.
    assert sensors.gps.position_noise == (0.0, 0.0, 0.0) and sensors.gps.latency == 0.0
    assert sensors.gps.error_time == Gps().error_time
    assert sensors.magnetometer == Magnetometer(rate=50.0)
    assert sensors.fitted.keys() == {"gps", "magnetometer"}


def test_a_gps_key_the_scenario_gives_wins():
    document = {
        "vehicle": {"preset": "x500"},
        "sensors": {"gps": {"position_error": [1.0, 1.0, 3.0], "rate": 10.0}},
    }
    gps = _spec(document).options.sensors.gps
    assert gps.position_error == (1.0, 1.0, 3.0) and gps.rate == 10.0
    assert gps.velocity_noise == NEO_M8N_VELOCITY


@pytest.mark.parametrize(
    "document",
    [
        {"vehicle": {"preset": "crazyflie2"}},
        {"vehicle": {"preset": "crazyflie2"}, "sensors": {"seed": 3}},
        {"vehicle": {"preset": "x500"}, "sensors": {"noise": {"z": 0.01}}},
    ],
    ids=["no-sensors", "sensors-seed-only", "state-noise-only"],
)
def test_without_a_sensor_table_no_sensor_is_fitted(document):
    assert _spec(document).options.sensors.fitted == {}


def test_the_seeds_presets_take_the_declared_defaults():
    assert _spec({"sensors": {"imu": {}}}).options.sensors.imu == Imu()


def test_a_bad_value_in_the_scenario_still_names_its_key():
    document = {
        "vehicle": {"preset": "crazyflie2"},
        "sensors": {"imu": {"gyroscope": {"noise_density": -1.0}}},
    }
    with pytest.raises(ScenarioFileError, match=re.escape("sensors.imu.gyroscope.noise_density")):
        _spec(document)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda d: d["sensors"]["imu"]["gyroscope"]["noise_density"].update(value=-1.0),
            "sensors.imu.gyroscope.noise_density: value must be",
        ),
        (
            lambda d: d["sensors"]["imu"]["gyroscope"].update(noise=1.0),
            "[sensors.imu.gyroscope] has no key 'noise'",
        ),
        (lambda d: d["sensors"].update(sonar={}), "[sensors] has no sensor 'sonar'"),
        (
            lambda d: d["sensors"]["imu"]["gyroscope"]["range"].update(source="nowhere"),
            "not in [sources]",
        ),
        (
            lambda d: d["sensors"]["imu"]["gyroscope"]["range"].update(value=0.0),
            "sensors.imu.gyroscope.range",
        ),
    ],
)
def test_a_broken_sensor_section_names_the_key(change, message):
    document = _file("crazyflie2")
    change(document)
    with pytest.raises(ValueError, match=re.escape(message)):
        vehicles.parse_vehicle("crazyflie2", document)


def test_quadsim_vehicles_shows_the_sensors_with_units_and_sources():
    shown = run_cli("vehicles", "crazyflie2")
    assert shown.returncode == 0, shown.stderr
    assert "[sensors.imu.gyroscope]" in shown.stdout
    assert "noise_density = 0.000244346 (rad/s)/√Hz   [bmi088]" in shown.stdout
    assert "noise density 0.014 °/s/√Hz" in shown.stdout
    assert "BMI088" in shown.stdout
    assert "[sensors.barometer]" in shown.stdout and "BMP388" in shown.stdout
    assert "noise = 0.0749179 m   [bmp388]" in shown.stdout
    x500 = run_cli("vehicles", "x500")
    assert "noise = 0.0998906 m   [ms5611]" in x500.stdout
    assert "ICM-42688-P" in x500.stdout
    assert "[sensors.gps]" in x500.stdout and "NEO-M8" in x500.stdout
    assert "velocity_noise = 0.0424661 m/s   [neo-m8]" in x500.stdout
    assert "[sensors.magnetometer]" in x500.stdout and "IST8310" in x500.stdout


def test_docs_sensors_md_holds_the_current_presets():
    text = (ROOT / "docs/sensors.md").read_text(encoding="utf-8")
    start, end = (text.index(marker) for marker in SENSOR_DOC_MARKERS)
    assert text[start : end + len(SENSOR_DOC_MARKERS[1])] == sensor_markdown(), "run `make docs`"
