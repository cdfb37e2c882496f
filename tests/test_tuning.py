"""Tuning: strict targets, gains that really meet them when flown again, honest failure, the CLI.

Every tuned result is checked by flying it again here, independently of quadsim.analysis.tuning:
quadsim.simulate with the gains put into the preset by hand, measured with step_metrics.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import control
import pytest

import quadsim
from cli_helpers import run_cli, stderr_lines
from quadsim.analysis.tuning import (
    TARGET_METRICS,
    Target,
    default_bounds,
    parse_targets,
    select_channel,
    tunable_controller,
    tune,
)
from quadsim.io.scenario_file import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SINGLE_ROLL = SCENARIOS / "single_roll.toml"


def fly_again(spec, gains: dict[str, float], state_name: str) -> quadsim.StepMetrics:
    """Fly ``spec`` with ``gains`` put into its preset, and measure ``state_name``'s step."""
    chosen = dataclasses.replace(spec.preset, gains=dataclasses.replace(spec.preset.gains, **gains))
    result = quadsim.simulate(chosen, spec.scenario, spec.options)
    assert result.success
    return quadsim.step_metrics(result.t, result[state_name], step_time=spec.scenario.step_time)


# --- targets --------------------------------------------------------------------------------
def test_targets_parse_strictly():
    parsed = parse_targets(" settling_time <= 1.5 ,overshoot<=5,rise_time>=0.2")
    assert parsed == (
        Target("settling_time", "<=", 1.5),
        Target("overshoot", "<=", 5.0),
        Target("rise_time", ">=", 0.2),
    )
    assert [str(t) for t in parsed] == ["settling_time<=1.5", "overshoot<=5", "rise_time>=0.2"]
    assert parse_targets({"settling_time": 1.5, "rise_time": (">=", 0.2)}) == (
        Target("settling_time", "<=", 1.5),
        Target("rise_time", ">=", 0.2),
    )
    # Every quantity of python-control's step_info (MATLAB's stepinfo) may be named, under
    # its snake-case name; the list is written out here, not read from the code.
    step_info_names = {
        "RiseTime": "rise_time", "SettlingTime": "settling_time",
        "SettlingMin": "settling_min", "SettlingMax": "settling_max",
        "Overshoot": "overshoot", "Undershoot": "undershoot", "Peak": "peak",
        "PeakTime": "peak_time", "SteadyStateValue": "steady_state",
    }  # fmt: skip
    assert set(step_info_names) == set(control.step_info(control.tf([1], [1, 1])))
    for name in step_info_names.values():
        assert name in TARGET_METRICS
        assert parse_targets(f"{name}<=1")[0].metric == name
    assert parse_targets("peak<=1.02,steady_state>=0.99")[1].metric == "steady_state"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("overshot<=5", r"unknown metric 'overshot'; did you mean 'overshoot'\?"),
        ("settling<=1", r"unknown metric 'settling'"),
        ("overshoot<5", r"target 'overshoot<5': the comparison must be <= or >="),
        ("overshoot=5", r"the comparison must be <= or >="),
        ("overshoot 5", r"expected METRIC<=VALUE or METRIC>=VALUE"),
        ("settling_time<=1.5,", r"empty target"),
        ("", r"empty target"),
        ("settling_time<=fast", r"'fast' is not a number"),
        ("settling_time<=nan", r"must be finite"),
        ("settling_time<=inf", r"must be finite"),
        ("overshoot<=-1", r"overshoot is never negative, so it cannot be <= -1"),
        ("settling_time<=-0.5", r"settling_time is never negative"),
        ("overshoot<=5,overshoot<=3", r"overshoot<= given twice"),
        ("rise_time>=2,rise_time<=1", r"rise_time>=2 and rise_time<=1 cannot both be met"),
    ],
)
def test_bad_targets_are_refused_with_their_name(text, message):
    with pytest.raises(ValueError, match=message):
        parse_targets(text)


def test_bad_target_containers():
    with pytest.raises(ValueError, match="give at least one target"):
        parse_targets({})
    with pytest.raises(ValueError, match="targets must be a string"):
        parse_targets(1.5)
    with pytest.raises(ValueError, match="unknown metric 'speed'"):
        parse_targets({"speed": 3.0})


# --- channels and gains ---------------------------------------------------------------------
def test_channel_selection():
    roll = load_scenario(SINGLE_ROLL)
    assert select_channel(roll, None) == "roll"
    assert select_channel(roll, "roll") == "roll"
    with pytest.raises(ValueError, match="does not step it"):
        select_channel(roll, "yaw")
    with pytest.raises(ValueError, match="channel must be one of"):
        select_channel(roll, "heave")
    seed = load_scenario(SCENARIOS / "seed.toml")
    with pytest.raises(ValueError, match="steps altitude, roll, pitch, yaw: choose the channel"):
        select_channel(seed, None)
    assert select_channel(seed, "pitch") == "pitch"
    open_loop = load_scenario(SCENARIOS / "open_loop_table.toml")
    with pytest.raises(ValueError, match="no gains to tune"):
        tune(open_loop, "settling_time<=1")


def test_gains_are_listed_per_controller_and_channel():
    seed_pd = tunable_controller("seed-pd")
    assert seed_pd.gains("roll") == (("kp_phi", "p"), ("kd_phi", "d"))
    assert seed_pd.gains("altitude") == (("kp_z", "p"), ("kd_z", "d"))
    spec = load_scenario(SINGLE_ROLL)
    assert default_bounds(spec, "roll") == {
        "kp_phi": pytest.approx((0.004, 40.0)),
        "kd_phi": pytest.approx((0.002, 20.0)),
    }
    # A gain of 0 is centred on the critically damped loop at wn = 1 rad/s: Kd = 2 Ix.
    no_d = dataclasses.replace(
        spec, preset=dataclasses.replace(spec.preset, gains=dataclasses.replace(
            spec.preset.gains, kd_phi=0.0))
    )  # fmt: skip
    low, high = default_bounds(no_d, "roll")["kd_phi"]
    assert (low * high) ** 0.5 == pytest.approx(2.0 * spec.preset.vehicle.Ix)


# --- tune -------------------------------------------------------------------------------------
def test_tuned_roll_gains_meet_the_target_when_flown_again():
    spec = load_scenario(SINGLE_ROLL)
    result = tune(spec, "settling_time<=1.5,overshoot<=5")
    assert result.met and result.channel == "roll" and result.controller == "seed-pd"
    assert set(result.gains) == {"kp_phi", "kd_phi"}
    assert result.initial_gains == {"kp_phi": 0.4, "kd_phi": 0.2}
    assert result.initial_metrics.settling_time > 1.5  # the scenario's gains miss it
    again = fly_again(spec, result.gains, "phi")
    assert again.settling_time <= 1.5 and again.overshoot <= 5.0
    assert again == result.metrics
    # The scenario with the gains in it flies the same.
    flown = result.spec.simulate()
    assert quadsim.step_metrics(flown.t, flown["phi"], step_time=0.999) == again
    # Deterministic: the same call finds the same gains.
    assert tune(spec, "settling_time<=1.5,overshoot<=5").gains == result.gains


def test_tuned_altitude_of_a_coupled_flight_meets_the_target():
    spec = load_scenario(SCENARIOS / "seed.toml")
    result = tune(spec, {"overshoot": 1.0, "settling_time": 3.0}, channel="altitude")
    assert result.met and set(result.gains) == {"kp_z", "kd_z"}
    again = fly_again(spec, result.gains, "z")
    assert again.overshoot <= 1.0 and again.settling_time <= 3.0
    # Only the altitude gains changed.
    assert result.spec.preset.gains.kp_phi == spec.preset.gains.kp_phi


def test_gains_that_already_meet_the_target_are_kept():
    spec = load_scenario(SINGLE_ROLL)
    result = tune(spec, "settling_time<=2.5")
    assert result.met and result.evaluations == 1
    assert result.gains == {"kp_phi": 0.4, "kd_phi": 0.2}


def test_an_impossible_target_is_not_met_and_gives_the_best_found():
    spec = load_scenario(SINGLE_ROLL)
    result = tune(spec, "settling_time<=0.01", max_evaluations=600)
    assert not result.met
    assert 1 < result.evaluations <= 600
    # The best found is far faster than the scenario's gains, and flies as reported.
    assert result.metrics.settling_time < result.initial_metrics.settling_time
    assert fly_again(spec, result.gains, "phi") == result.metrics


def test_bad_arguments_are_refused_before_flying():
    spec = load_scenario(SINGLE_ROLL)
    with pytest.raises(ValueError, match="bounds: 'kp_z' is not a gain of this channel"):
        tune(spec, "settling_time<=1", bounds={"kp_z": (1.0, 2.0)})
    with pytest.raises(ValueError, match=r"bounds\.kd_phi: high"):
        tune(spec, "settling_time<=1", bounds={"kd_phi": (2.0, 1.0)})
    with pytest.raises(ValueError, match="max_evaluations must be at least 1"):
        tune(spec, "settling_time<=1", max_evaluations=0)
    with pytest.raises(ValueError, match="span must exceed 1"):
        tune(spec, "settling_time<=1", span=0.5)
    with pytest.raises(ValueError, match="spec must be a RunSpec"):
        tune("scenarios/single_roll.toml", "settling_time<=1")


# --- quadsim tune -------------------------------------------------------------------------
def test_cli_tune_met_exits_0_and_writes_nothing(tmp_path):
    completed = run_cli(
        "tune", str(SINGLE_ROLL), "--target", "settling_time<=1.5,overshoot<=5", cwd=tmp_path
    )
    assert completed.returncode == 0, completed.stderr
    assert "kp_phi" in completed.stdout and "kd_phi" in completed.stdout
    assert "specification met" in completed.stdout
    assert "settling_time<=1.5 s" in completed.stdout
    assert stderr_lines(completed) == []
    assert list(tmp_path.iterdir()) == []


def test_cli_tune_out_writes_the_gains_and_metrics(tmp_path):
    out = tmp_path / "sub" / "tuned.json"
    completed = run_cli(
        "tune", str(SINGLE_ROLL), "--target", "settling_time<=1.5", "--out", str(out)
    )
    assert completed.returncode == 0, completed.stderr
    document = json.loads(out.read_text())
    assert document["met"] is True and document["channel"] == "roll"
    assert document["targets"] == ["settling_time<=1.5"]
    again = fly_again(load_scenario(SINGLE_ROLL), document["gains"], "phi")
    assert again.settling_time == document["metrics"]["settling_time"] <= 1.5
    assert not [p for p in out.parent.iterdir() if p.name.endswith(".tmp")]


def test_cli_tune_unreachable_exits_2_with_the_best_found():
    completed = run_cli(
        "tune", str(SINGLE_ROLL), "--target", "settling_time<=0.01", "--channel", "roll"
    )
    assert completed.returncode == 2
    assert "NOT met" in completed.stdout and "kp_phi" in completed.stdout
    assert completed.stderr.count("\n") == 1
    assert completed.stderr.startswith("quadsim: specification not met: settling_time<=0.01")


@pytest.mark.parametrize(
    ("target", "extra", "message"),
    [
        ("overshoot<=-1", (), "overshoot is never negative"),
        ("overshot<=5", (), "unknown metric 'overshot'"),
        ("settling_time<1.5", (), "must be <= or >="),
        ("settling_time<=1.5", ("--channel", "yaw"), "does not step it"),
        ("settling_time<=1.5", ("--channel", "heave"), "invalid choice"),
        ("settling_time<=1.5", ("--out", "."), "is a directory"),
    ],
)
def test_cli_tune_bad_input_is_one_line_and_exit_2(tmp_path, target, extra, message):
    completed = run_cli("tune", str(SINGLE_ROLL), "--target", target, *extra, cwd=tmp_path)
    assert completed.returncode == 2
    assert completed.stdout == ""
    assert completed.stderr.count("\n") == 1 and "Traceback" not in completed.stderr
    assert completed.stderr.startswith("quadsim: error: ") and message in completed.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_tune_needs_a_channel_when_several_step():
    completed = run_cli("tune", str(SCENARIOS / "seed.toml"), "--target", "settling_time<=2")
    assert completed.returncode == 2
    assert "choose the channel" in completed.stderr and completed.stderr.count("\n") == 1


def test_tuned_pid_altitude_gains_meet_the_target_when_flown_again():
    """The PID's kp, ki and kd are tuned together; the result is checked by flying it anew."""
    spec = load_scenario(SCENARIOS / "pid_mass_error.toml")
    # 300 flights, not the default 2000: the search meets the specification within them;
    # the rest would bring the three gains closer to the scenario's (15 s of flying).
    result = tune(spec, "settling_time<=4,overshoot<=5", max_evaluations=300)
    assert result.met and result.controller == "pid" and result.channel == "altitude"
    assert set(result.gains) == {"altitude_kp", "altitude_ki", "altitude_kd"}
    assert result.initial_metrics.overshoot > 5.0  # the scenario's gains miss it
    pid = spec.options.pid
    altitude = dataclasses.replace(
        pid.altitude,
        kp=result.gains["altitude_kp"],
        ki=result.gains["altitude_ki"],
        kd=result.gains["altitude_kd"],
    )
    options = dataclasses.replace(spec.options, pid=dataclasses.replace(pid, altitude=altitude))
    flown = quadsim.simulate(spec.preset, spec.scenario, options)
    again = quadsim.step_metrics(flown.t, flown["z"], step_time=spec.scenario.step_time)
    assert again.settling_time <= 4.0 and again.overshoot <= 5.0
