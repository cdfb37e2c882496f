"""Controllers carried over to other vehicles: gains scaled by mass and inertia, and
every example scenario flown on every vehicle (``quadsim run --vehicle``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli, stderr_lines
from quadsim.control.config import CascadeController, GeometricController, PIDController
from quadsim.control.lqr import LQRController
from quadsim.io.scenario_file import load_scenario, run_spec_from_dict
from quadsim.physics.vehicles import library

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "scenarios").glob("*.toml"))
VEHICLES = tuple(library())
#: The script preset, for which the controllers' defaults are written (kg, kg m^2).
MASS, INERTIA = 0.65, (7.5e-3, 7.5e-3, 1.3e-2)
#: A vehicle 2.5 times as heavy with 4 times each moment of inertia.
M_RATIO, J_RATIO = 2.5, 4.0

#: A small manoeuvre of each controller (its tables, beyond [vehicle]).
FLIGHTS = {
    "cascade": {"controller": {"type": "cascade"},
                "trajectory": {"type": "hover", "position": [0.5, -0.3, 1.0]}},
    "geometric": {"controller": {"type": "geometric"}, "simulation": {"attitude": "quaternion"},
                  "trajectory": {"type": "figure-eight", "size": 1.0, "period": 6.0,
                                 "center": [0.0, 0.0, 1.0], "ramp_time": 2.0}},
    "pid": {"controller": {"type": "pid"},
            "setpoints": {"z": 0.5, "phi": 0.1, "theta": -0.1, "psi": 0.2}},
    "lqr": {"controller": {"type": "lqr"},
            "setpoints": {"z": 0.5, "phi": 0.1, "theta": -0.1, "psi": 0.2}},
}  # fmt: skip
CONFIGS = {"cascade": CascadeController, "geometric": GeometricController,
           "pid": PIDController, "lqr": LQRController}  # fmt: skip


def _table(config) -> dict:
    """A controller configuration as its scenario table (finite keys only)."""
    if isinstance(config, PIDController):
        return {
            name: _table(getattr(config, name)) for name in ("altitude", "roll", "pitch", "yaw")
        }
    values = {k: list(v) if isinstance(v, tuple) else v for k, v in vars(config).items()}
    return {k: v for k, v in values.items() if not (isinstance(v, float) and math.isinf(v))}


def _flight(controller: str, scale: bool):
    document = {
        **FLIGHTS[controller],
        "simulation": {
            **FLIGHTS[controller].get("simulation", {}),
            "duration": 4.0,
            "integrator": "rk4",
        },
    }
    if scale:
        document["vehicle"] = {
            "preset": "script", "mass": MASS * M_RATIO,
            **{axis: j * J_RATIO for axis, j in zip(("Ix", "Iy", "Iz"), INERTIA, strict=True)},
        }  # fmt: skip
        config = CONFIGS[controller]().scaled(M_RATIO, (J_RATIO,) * 3)
        document["controller"] = {**document["controller"], controller: _table(config)}
    return run_spec_from_dict(document, source=f"<{controller}>").simulate()


@pytest.mark.parametrize("controller", sorted(FLIGHTS))
def test_scaled_gains_fly_a_heavier_vehicle_through_the_same_closed_loop(controller):
    # m a = U1 R e3 - m g e3 and J w' = tau - w x J w: with U1 and tau scaled as m and J
    # (an ideal actuator, no drag), the accelerations, and so the flights, are the same.
    light, heavy = _flight(controller, False), _flight(controller, True)
    assert light.success and heavy.success
    moved = np.ptp(light.states[:, :9], axis=0).max()
    assert moved > 0.09  # the manoeuvre is not nothing
    np.testing.assert_allclose(heavy.states, light.states, rtol=0, atol=1e-9 * max(moved, 1.0))


#: Three different inertia ratios (x, y, z): a scaling that swapped two axes flies otherwise.
#: (The heavy moments 0.0225, 0.015, 0.0325 kg m^2 are a rigid body's: each <= the others' sum.)
AXIS_RATIOS = (3.0, 2.0, 2.5)
#: One channel stepped at a time, so that the body turns about one axis alone and
#: w x J w = 0: each axis's loop is then exactly that of the lighter vehicle.
SINGLE_AXIS = {"phi": 0.2, "theta": -0.2, "psi": 0.3}


@pytest.mark.parametrize("channel", sorted(SINGLE_AXIS))
def test_pid_gains_scale_per_axis_with_three_different_inertia_ratios(channel):
    setpoints = {"z": 0.0, "phi": 0.0, "theta": 0.0, "psi": 0.0, channel: SINGLE_AXIS[channel]}
    base = {"controller": {"type": "pid"}, "setpoints": setpoints,
            "simulation": {"duration": 2.0, "integrator": "rk4"}}  # fmt: skip
    light = run_spec_from_dict(base, source="<light>").simulate()
    heavy_vehicle = {"preset": "script", "mass": MASS * M_RATIO,
                     **{axis: j * r for axis, j, r in
                        zip(("Ix", "Iy", "Iz"), INERTIA, AXIS_RATIOS, strict=True)}}  # fmt: skip
    config = PIDController().scaled(M_RATIO, AXIS_RATIOS)
    # Typed by hand: the roll, pitch and yaw gains times 3, 2 and 2.5 (Table 2's 0.4, 0.6, 0.3).
    assert (config.roll.kp, config.pitch.kp, config.yaw.kp) == pytest.approx((1.2, 1.2, 0.75))
    heavy = run_spec_from_dict(
        {**base, "vehicle": heavy_vehicle,
         "controller": {"type": "pid", "pid": _table(config)}}, source="<heavy>",
    ).simulate()  # fmt: skip
    assert light.success and heavy.success
    angle = {"phi": 6, "theta": 7, "psi": 8}[channel]
    assert np.ptp(light.states[:, angle]) > 0.1  # it turned
    np.testing.assert_allclose(heavy.states, light.states, rtol=0, atol=1e-9)


def test_a_library_vehicle_carries_a_scenario_over_per_axis():
    # --vehicle scales the controller by each axis's own ratio (crazyflie2 over script).
    from quadsim.io.vehicle_swap import carried_over

    written = run_spec_from_dict(FLIGHTS["pid"], source="<pid>")
    flown = run_spec_from_dict(FLIGHTS["pid"], source="<pid>", vehicle="crazyflie2")
    cf = library()["crazyflie2"].params
    ratios = (cf.Ix / INERTIA[0], cf.Iy / INERTIA[1], cf.Iz / INERTIA[2])
    assert len(set(ratios)) == 3  # three different ratios
    pid = flown.options.pid
    old = written.options.pid
    assert (pid.roll.kp, pid.pitch.kp, pid.yaw.kp) == pytest.approx(
        (old.roll.kp * ratios[0], old.pitch.kp * ratios[1], old.yaw.kp * ratios[2]), rel=1e-12
    )
    assert pid.altitude.kp == pytest.approx(old.altitude.kp * cf.mass / MASS, rel=1e-12)
    assert carried_over(written, flown.preset, flown.options).pid == pid


def test_the_lqr_gain_of_scaled_weights_is_the_gain_with_its_rows_scaled():
    # Riccati: with B' = B S^-1 and R' = S^-1 R S^-1, P is unchanged and K' = S K.
    from quadsim.physics.params import VehicleParams, preset

    seed = preset("script").vehicle
    # Three different inertia ratios that keep Iz <= Ix + Iy (the triangle inequality).
    ratios = (M_RATIO, 3.0, 5.0, 4.0)
    scaled = {"mass": seed.mass * M_RATIO, "Ix": seed.Ix * 3.0, "Iy": seed.Iy * 5.0,
              "Iz": seed.Iz * 4.0}  # fmt: skip
    heavy = VehicleParams(**{**vars(seed), **scaled})
    light_gain = LQRController().gain(seed.to_array())
    heavy_gain = LQRController().scaled(M_RATIO, ratios[1:]).gain(heavy.to_array())
    np.testing.assert_allclose(heavy_gain, np.diag(ratios) @ light_gain, rtol=1e-8, atol=1e-12)


def _tilt_demand(run) -> float:
    """Thrust over weight that holds altitude at the setpoints' roll and pitch."""
    amplitudes = dict(zip(("z", "phi", "theta", "psi"), run.scenario.amplitudes, strict=True))
    return 1.0 / (math.cos(amplitudes["phi"]) * math.cos(amplitudes["theta"]))


#: Examples that end early on purpose (their descriptions say so).
DESIGNED_STOPS = {"crash.toml": "crashed", "takeoff_land.toml": "landed"}


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_every_example_flies_on_every_vehicle_or_stops_where_physics_says(vehicle):
    thrust_to_weight = (
        math.inf if library()[vehicle].ideal else library()[vehicle].thrust_to_weight()
    )
    finished = 0
    for path in EXAMPLES:
        run = load_scenario(path, vehicle=vehicle)  # never refused
        # (The seed PD's thrust law a file sets makes a preset "<name>-modified".)
        assert run.preset.name.startswith(vehicle) and run.name.endswith(f"-{vehicle}")
        result = run.simulate()
        if result.success:
            finished += 1
        elif path.name in DESIGNED_STOPS:
            assert result.status == DESIGNED_STOPS[path.name], path.name
        elif path.name == "geometric_flip_recovery.toml":
            # Upside down at 1 m: the ground comes within the free-fall time sqrt(2 h / g),
            # before these rotors (their lag, their torque) can turn the vehicle over.
            assert result.status == "crashed" and result.t[-1] < math.sqrt(2 / 9.81) + 0.05
        else:
            # A setpoint tilt the rotors cannot hold altitude at: the vehicle sinks to the
            # ground it starts on (or, on the Euler body, tumbles into gimbal lock).
            assert run.closed_loop, f"{path.name}: {result.message}"
            assert _tilt_demand(run) > thrust_to_weight, f"{path.name}: {result.message}"
            assert result.status in ("landed", "crashed", "gimbal_lock"), path.name
    assert finished >= (len(EXAMPLES) if thrust_to_weight == math.inf else 21)


def test_cli_run_vehicle_writes_the_run_under_its_own_name(tmp_path):
    out = tmp_path / "run"
    done = run_cli("run", str(ROOT / "scenarios/cascade_step.toml"), "--vehicle", "crazyflie2",
                   "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr
    document = json.loads((out / "run.json").read_text())
    assert (document["name"], document["preset"]) == ("cascade_step-crazyflie2", "crazyflie2")
    assert document["status"] == "success"


def test_cli_run_with_an_unknown_vehicle_is_one_line_and_exit_2(tmp_path):
    out = tmp_path / "r"
    done = run_cli("run", str(ROOT / "scenarios/seed.toml"), "--vehicle", "x50", "--out", str(out))
    assert done.returncode == 2 and done.stdout == ""
    (line,) = stderr_lines(done)
    assert "--vehicle" in line and "did you mean 'x500'" in line
    assert not out.exists()
