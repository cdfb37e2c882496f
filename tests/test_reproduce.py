"""The reproduction of the seed report: numbers, their formatting, their explanation."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest

from quadsim import StepScenario, simulate
from quadsim.report.reproduce import format_overshoot, format_table, metrics_document, reproduce
from quadsim.sim.scenario import CHANNEL_STATE_INDEX, CHANNELS


@pytest.fixture(scope="module")
def outcomes():
    return reproduce(("script", "report"))


def test_overshoot_formatting_follows_matlab_format_short():
    assert format_overshoot(2.9683345697592456) == "2.9683"
    assert format_overshoot(0.024808835929412965) == "0.0248"
    assert format_overshoot(-1.3728191305961701e-05) == "-1.3728e-05"
    assert format_overshoot(-9.651365376894816e-05) == "-9.6514e-05"
    assert format_overshoot(0.0) == "0.0000"
    assert format_overshoot(math.nan) == "n/a"


def test_table_shows_published_and_both_presets(outcomes):
    table = format_table(outcomes)
    header = table.splitlines()[0].split()
    assert header[-3:] == ["published", "script", "report"]
    altitude_t98 = next(line for line in table.splitlines() if line.startswith("altitude  t98"))
    assert altitude_t98.split()[-3:] == ["2.510", "2.510", "2.989"]


def test_metrics_document_uses_null_for_missing_values(outcomes):
    # The reproduction has every metric; give roll an undefined settling time and yaw no
    # metrics at all, as a channel that does not step has, and read them back as null.
    script = outcomes[0]
    roll, yaw = script.channel("roll"), script.channel("yaw")
    nan_roll = dataclasses.replace(
        roll, step=dataclasses.replace(roll.step, settling_time=math.nan)
    )
    nan_yaw = dataclasses.replace(
        yaw,
        seed=dataclasses.replace(yaw.seed, t98=math.nan, overshoot_pct=math.nan),
        step=dataclasses.replace(yaw.step, **dict.fromkeys(yaw.step.as_dict(), math.nan)),
    )
    channels = (script.channels[0], script.channels[1], nan_roll, nan_yaw)
    channels = tuple(sorted(channels, key=lambda c: CHANNELS.index(c.channel)))
    document = metrics_document((dataclasses.replace(script, channels=channels),))
    text = json.dumps(document, allow_nan=False)  # strict JSON: NaN would be refused
    loaded = json.loads(text)["script"]
    assert loaded["roll"]["settling_time"] is None
    assert round(loaded["roll"]["t98"], 3) == 1.933
    assert set(loaded["yaw"].values()) == {None}
    assert round(loaded["altitude"]["t98"], 3) == 2.510
    assert round(loaded["altitude"]["overshoot_pct"], 4) == 2.9683


@pytest.mark.parametrize(
    ("preset", "kp", "kd", "per_mass"),
    [("script", 1.8, 2.0, False), ("report", 1.8, 2.0, True)],
)
def test_altitude_settling_time_matches_the_continuous_closed_loop(
    outcomes, preset, kp, kd, per_mass
):
    """Tilt compensation makes altitude linear: z'' = Kp e - Kd z' (script) or (...)/m (report).

    python-control's stepinfo of that continuous loop gives the 2 % settling
    time that the seed's t98 is not; the simulated value agrees within the
    explicit-Euler error of a few samples.
    """
    mass = 0.65
    scale = 1.0 / mass if per_mass else 1.0
    loop = control.tf([kp * scale], [1.0, kd * scale, kp * scale])
    response = control.step_response(loop, T=np.arange(0.0, 9.0005, 0.0005))
    expected = control.step_info(response.outputs, response.time, yfinal=1.0)
    outcome = next(o for o in outcomes if o.preset.name == preset)
    measured = outcome.channel("altitude").step
    assert measured.settling_time == pytest.approx(expected["SettlingTime"], abs=0.02)
    assert measured.rise_time == pytest.approx(expected["RiseTime"], abs=0.01)
    assert measured.overshoot == pytest.approx(expected["Overshoot"], abs=0.05)


def test_damping_ratio_of_each_thrust_law(outcomes):
    """zeta = Kd / (2 sqrt(Kp)) ~ 0.745 for the script, Kd / (2 sqrt(Kp m)) ~ 0.925 for eq. (25)."""
    script_loop = control.tf([1.8], [1.0, 2.0, 1.8])
    report_loop = control.tf([1.8 / 0.65], [1.0, 2.0 / 0.65, 1.8 / 0.65])
    _, zeta_script, _ = control.damp(script_loop, doprint=False)
    _, zeta_report, _ = control.damp(report_loop, doprint=False)
    assert zeta_script[0] == pytest.approx(0.745, abs=5e-4)
    assert zeta_report[0] == pytest.approx(0.925, abs=5e-4)
    # The underdamped script loop overshoots visibly; the report's barely does.
    script, report = outcomes
    assert script.channel("altitude").seed.overshoot_pct > 2.0
    assert report.channel("altitude").seed.overshoot_pct < 0.1


def test_seed_t98_is_not_a_settling_time(outcomes):
    """The script's altitude t98 (2.510 s) is well short of its 2 % settling time (~4.3 s)."""
    script = outcomes[0].channel("altitude")
    assert script.seed.t98 == pytest.approx(2.510, abs=1e-9)
    assert script.step.settling_time == pytest.approx(4.3, abs=0.05)
    assert script.step.settling_time - script.seed.t98 > 1.5


def test_yaw_inertia_not_the_thrust_law_separates_the_attitude_numbers(outcomes):
    """With the script's Iz, eq. (25)'s thrust law gives the script's attitude numbers exactly."""
    script, report = outcomes
    report_law_script_inertia = dataclasses.replace(
        report.preset, vehicle=dataclasses.replace(report.preset.vehicle, Iz=1.3e-2)
    )
    mixed = simulate(report_law_script_inertia, StepScenario.seed())
    for channel, index in zip(CHANNELS, CHANNEL_STATE_INDEX, strict=True):
        if channel == "altitude":
            continue
        np.testing.assert_array_equal(mixed.states[:, index], script.result.states[:, index])
        assert script.channel(channel).seed.t98 != report.channel(channel).seed.t98
    # ... and the altitude only through the thrust law: tilt compensation divides by
    # cos(phi) cos(theta) and eq. (16) multiplies by it again, equal up to rounding.
    np.testing.assert_allclose(mixed["z"], report.result["z"], rtol=0, atol=1e-12)
