"""Every key of docs/scenarios.md is loaded from a file by a test.

The keys are read from the doc's key tables (not from the loader), so a key documented
without a case here fails :func:`test_every_documented_key_has_a_case`; each case is a
minimal file that sets the key and loads, and must give another run than the same file
without it (the key is read, not ignored). The effects of the physical keys are asserted
against hand derivations elsewhere: tests/test_scenario_physics.py for the cascade and
geometric gains, PID filter and anti-windup, trajectory yaw, rotational damping, gimbal
limit and rotor inertia; the other test files for the rest (vehicle, wind, sensors, ...).
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pytest

from quadsim.control import registry
from quadsim.io.scenario_file import load_scenario
from quadsim.sweep.spec import schema_paths

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
PID_CHANNELS = ("altitude", "roll", "pitch", "yaw")
STATES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")


def documented_keys() -> set[str]:
    """Dotted keys of the tables under docs/scenarios.md's "Keys" section."""
    text = DOC.read_text()
    section = text[text.index("\n## Keys\n") : text.index("\n## What `quadsim run` writes")]
    keys: set[str] = set()
    prefixes: list[str] = []
    for line in section.splitlines():
        heading = re.match(r"### (?:Root|`\[(.+?)\]`)", line)
        if heading:
            prefixes = [heading.group(1) or ""]
            continue
        if line.startswith("`["):  # a paragraph naming sub-tables, maybe with their keys
            tables = re.findall(r"`\[\[?([a-z_.-]+)\]\]?`", line.split(":")[0])
            prefixes = [t for t in tables if not t.startswith("controller.pid.")]
            if any(t.startswith("controller.pid.") for t in tables):
                prefixes = ["controller.pid.*"]
            if "):" in line and line.split("):", 1)[1].strip():
                # "`[controller.cascade]` (`cascade` only): `kp_xy`, ..."
                listed = line.split("):", 1)[1]
                keys.update(f"{prefixes[0]}.{k}" for k in re.findall(r"`([a-z_]+)`", listed))
                prefixes = ["+" + prefixes[0]]  # its keys continue on the next lines
            continue
        if prefixes and prefixes[0].startswith("+"):
            if not line.strip():
                prefixes = []
                continue
            keys.update(f"{prefixes[0][1:]}.{k}" for k in re.findall(r"`([a-z_]+)`", line))
            continue
        row = re.match(r"\| (.+?) \|", line)
        if row and prefixes and not set(row.group(1)) <= set("-"):
            if row.group(1) == "key":
                continue
            for name in re.findall(r"`\[?([A-Za-z_.]+)\]?`", row.group(1)):
                # A sub-table in a row (`[sensors.noise]`) is named in full.
                keys.add(f"{prefixes[0]}.{name}" if prefixes[0] and "." not in name else name)
    return keys


# --- A minimal TOML writer (tomllib only reads) -------------------------------------
def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(value)


def to_toml(data: dict, prefix: str = "") -> str:
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict) and not _tables(v)}
    lines = [f"[{prefix}]"] if prefix and scalars else []
    lines += [f"{k} = {_value(v)}" for k, v in scalars.items()]
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            lines.append(to_toml(value, name))
        elif _tables(value):
            for table in value:
                lines.append(f"[[{name}]]")
                lines += [f"{k} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines)


def _tables(value) -> bool:
    return isinstance(value, list) and bool(value) and isinstance(value[0], dict)


def merged(base: dict, key: str, value) -> dict:
    data = copy.deepcopy(base)
    *tables, last = key.split(".")
    node = data
    for table in tables:
        node = node.setdefault(table, {})
    node[last] = value
    return data


# --- The cases: (base file, key, value) -------------------------------------------
DRAG = {"aerodynamics": {"linear_drag": [0.1, 0.1, 0.1]}}
CASCADE = {"controller": {"type": "cascade"}, "trajectory": {"type": "hover"}}
GEOMETRIC = {"controller": {"type": "geometric"}, "trajectory": {"type": "hover"}}
PID = {"controller": {"type": "pid"}}
LQR = {"controller": {"type": "lqr"}}
RATE_PID = {"controller": {"type": "rate-pid"}}
#: A file outside the package that registers a controller (docs/control.md).
PLUGIN = str(Path(__file__).resolve().parents[1] / "examples" / "user_controller.py")
WAYPOINTS = {
    "controller": {"type": "cascade"},
    "trajectory": {
        "type": "waypoints",
        "times": [0.0, 1.0],
        "points": [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]],
    },
}
CIRCLE = {
    "controller": {"type": "cascade"},
    "trajectory": {"type": "circle", "radius": 1.0, "period": 5.0},
}
EIGHT = {
    "controller": {"type": "cascade"},
    "trajectory": {"type": "figure-eight", "size": 1.0, "period": 5.0},
}
LISSAJOUS = {
    "controller": {"type": "cascade"},
    "trajectory": {
        "type": "lissajous",
        "semi_axes": [1.0, 0.5, 0.2],
        "harmonics": [1.0, 2.0, 1.0],
        "period": 6.0,
    },
}
OPEN = {
    "controller": {"type": "none"},
    "open_loop": {"kind": "rotor_speeds", "values": [225.7, 225.7, 225.7, 225.7]},
}
ROTORS = {"actuator": {"model": "rotors"}}
#: A flight on the ESKF: an IMU at the plant rate (the seed PD runs at every step) and mocap.
ESKF = {
    "sensors": {"imu": {"rate": 1000.0}, "mocap": {"rate": 100.0}},
    "estimator": {"type": "eskf"},
}
#: A flight on an attitude filter: the IMU alone.
ATTITUDE_FILTER = {"sensors": {"imu": {"rate": 1000.0}}, "estimator": {"type": "mahony"}}
STEP = {**DRAG, "wind": {"step": [{"time": 1.0, "velocity": [1.0, 0.0, 0.0]}]}}
GUST = {**DRAG, "wind": {"gust": [{"start": 1.0, "duration": 1.0, "amplitude": [1.0, 0.0, 0.0]}]}}
TURBULENCE = {
    **DRAG,
    "wind": {
        "turbulence": {"sigma": [1.0, 1.0, 0.5], "length_scale": [10.0, 10.0, 5.0], "airspeed": 5.0}
    },
}
FULL_VEHICLE = {
    "vehicle": {
        "mass": 0.65,
        "arm_length": 0.23,
        "thrust_factor": 3.13e-5,
        "torque_factor": 7.5e-7,
        "Ix": 7.5e-3,
        "Iy": 7.5e-3,
        "Iz": 1.3e-2,
        "g": 9.81,
    }
}

CASES: dict[str, tuple[dict, object]] = {
    "name": ({}, "renamed"),
    "description": ({}, "a description"),
    "vehicle.preset": ({}, "report"),
    # A vehicle file (absolute here: a relative one is the scenario file's folder's).
    "vehicle.file": ({}, str(Path(__file__).parent / "data" / "vehicles" / "jmavsim_iris.toml")),
    "vehicle.mass": ({}, 0.7),
    "vehicle.arm_length": ({}, 0.25),
    "vehicle.thrust_factor": ({}, 3.2e-5),
    "vehicle.torque_factor": ({}, 8e-7),
    "vehicle.Ix": ({}, 8e-3),
    "vehicle.Iy": ({}, 8e-3),
    "vehicle.Iz": ({}, 1.4e-2),
    "vehicle.g": ({}, 9.8),
    "vehicle.frame": ({}, "x"),
    "controller.type": ({}, "pid"),
    "controller.assumed_mass": ({}, 0.6),
    "controller.thrust_law": ({}, "force"),
    "controller.rate": ({}, 250.0),
    **{
        f"controller.gains.{k}": ({}, 1.234)
        for k in ("kp_z", "kd_z", "kp_phi", "kp_theta", "kp_psi", "kd_phi", "kd_theta", "kd_psi")
    },
    **{
        f"controller.cascade.{k}": (CASCADE, v)
        for k, v in {
            "kp_xy": 1.1,
            "kp_z": 1.6,
            "kv_xy": 2.1,
            "kv_z": 3.1,
            "ki_xy": 0.4,
            "ki_z": 0.6,
            "integral_limit": 2.0,
            "max_tilt_deg": 25.0,
            "thrust_min": 1.0,
            "thrust_max": 20.0,
            "kp_attitude": [1.1, 1.1, 0.4],
            "kd_attitude": [0.2, 0.2, 0.25],
        }.items()
    },
    **{
        f"controller.geometric.{k}": (GEOMETRIC, v)
        for k, v in {"kx": 4.0, "kv": 3.0, "kr": 0.7, "kw": 0.12, "thrust_max": 15.0}.items()
    },
    "controller.lqr.q": (LQR, [0.0, 0.0, 50.0, 0.0, 0.0, 2.0, 80.0, 80.0, 80.0, 1.0, 1.0, 1.0]),
    "controller.lqr.r": (LQR, [0.5, 100.0, 100.0, 400.0]),
    "controller.rate-pid.kp_z": (RATE_PID, 3.0),
    "controller.rate-pid.kd_z": (RATE_PID, 2.5),
    "controller.rate-pid.angle_gain": (RATE_PID, [5.0, 5.0, 2.0]),
    "controller.rate-pid.rate_kp": (RATE_PID, [15.0, 15.0, 8.0]),
    "controller.rate-pid.rate_ki": (RATE_PID, [1.0, 1.0, 1.0]),
    "controller.rate-pid.rate_kd": (RATE_PID, [0.01, 0.01, 0.01]),
    "controller.rate-pid.integral_limit": (RATE_PID, 5.0),
    "controller.plugin": ({}, PLUGIN),
    "trajectory.type": (CASCADE, "circle"),  # with radius and period, below
    "trajectory.yaw": (CASCADE, 0.3),
    "trajectory.position": (CASCADE, [1.0, 0.0, 2.0]),
    "trajectory.times": (WAYPOINTS, [0.0, 2.0]),
    "trajectory.points": (WAYPOINTS, [[0.0, 0.0, 1.0], [0.0, 1.0, 1.0]]),
    "trajectory.radius": (CIRCLE, 2.0),
    "trajectory.size": (EIGHT, 2.0),
    "trajectory.period": (CIRCLE, 6.0),
    "trajectory.center": (CIRCLE, [0.0, 0.0, 2.0]),
    "trajectory.ramp_time": (EIGHT, 1.0),
    "trajectory.semi_axes": (LISSAJOUS, [1.5, 0.5, 0.2]),
    "trajectory.harmonics": (LISSAJOUS, [3.0, 2.0, 1.0]),
    "trajectory.phase": (LISSAJOUS, [0.0, 1.5, 0.0]),
    "setpoints.step_time": ({"setpoints": {"z": 1.0}}, 0.5),
    "setpoints.z": ({"setpoints": {"phi": 0.1}}, 1.0),
    "setpoints.phi": ({"setpoints": {"z": 1.0}}, 0.1),
    "setpoints.theta": ({"setpoints": {"z": 1.0}}, 0.1),
    "setpoints.psi": ({"setpoints": {"z": 1.0}}, 0.1),
    "open_loop.kind": (OPEN, "inputs"),
    "open_loop.values": (OPEN, [226.0, 225.0, 226.0, 225.0]),
    "open_loop.table": (
        OPEN,
        [[0.0, 225.7, 225.7, 225.7, 225.7], [1.0, 226.0, 225.0, 226.0, 225.0]],
    ),  # no values
    "simulation.duration": ({}, 5.0),
    "simulation.dt": ({}, 0.0005),
    "simulation.integrator": ({}, "rk4"),
    "simulation.attitude": ({}, "quaternion"),
    "simulation.gimbal_limit_deg": ({}, 60.0),
    "initial.position": ({}, [0.0, 0.0, 1.0]),
    "initial.velocity": ({}, [1.0, 0.0, 0.0]),
    "initial.euler": ({}, [0.1, 0.0, 0.0]),
    "initial.quaternion": ({}, [0.99, 0.1, 0.0, 0.0]),
    "initial.body_rates": ({}, [0.1, 0.0, 0.0]),
    "actuator.model": ({}, "rotors"),
    "actuator.min_speed": (ROTORS, 10.0),
    "actuator.max_speed": (ROTORS, 800.0),
    "actuator.time_constant": (ROTORS, 0.02),
    "actuator.gyroscopic": ({}, True),
    "actuator.rotor_inertia": ({"actuator": {"gyroscopic": True}}, 1e-4),
    "aerodynamics.linear_drag": ({}, [0.1, 0.1, 0.2]),
    "aerodynamics.quadratic_drag": ({}, [0.01, 0.01, 0.02]),
    "aerodynamics.rotational_damping": ({}, [0.001, 0.001, 0.002]),
    "wind.constant": (DRAG, [1.0, 0.0, 0.0]),
    "wind.step.time": (STEP, "wind.step[0].time=2.0"),
    "wind.step.velocity": (STEP, "wind.step[0].velocity=[0.0, 1.0, 0.0]"),
    "wind.gust.start": (GUST, "wind.gust[0].start=2.0"),
    "wind.gust.duration": (GUST, "wind.gust[0].duration=0.5"),
    "wind.gust.amplitude": (GUST, "wind.gust[0].amplitude=[0.0, 0.0, 1.0]"),
    "wind.turbulence.sigma": (TURBULENCE, [0.5, 0.5, 0.5]),
    "wind.turbulence.length_scale": (TURBULENCE, [20.0, 20.0, 5.0]),
    "wind.turbulence.airspeed": (TURBULENCE, 8.0),
    "wind.turbulence.seed": (TURBULENCE, 7),
    "sensors.seed": ({"sensors": {"noise": {"z": 0.01}}}, 3),
    "sensors.noise": ({}, {"z": 0.01, "phi": 0.001}),
    "sensors.bias": ({}, {"theta": 0.01}),
    "estimator.type": ({"sensors": ESKF["sensors"]}, "eskf"),
    **{
        f"estimator.{k}": (ESKF, v)
        for k, v in {
            "initial_position_std": 0.02,
            "initial_velocity_std": 0.02,
            "initial_attitude_std": 0.02,
            "initial_accel_bias_std": 0.1,
            "initial_gyro_bias_std": 0.01,
        }.items()
    },
    **{
        f"estimator.{k}": (ATTITUDE_FILTER, v)
        for k, v in {"mahony_kp": 2.0, "mahony_ki": 0.1, "gravity_std": 0.05}.items()
    },
    "ground.enabled": ({}, True),
    "ground.touchdown_speed": ({}, 0.5),
    "ground.friction": ({}, 0.3),
    "output.figures": ({}, False),
    "output.record_every": ({}, 10),
}
# The PID keys of each channel's table.
PID_VALUES = {
    "kp": 1.5,
    "ki": 0.3,
    "kd": 0.7,
    "derivative_filter": 0.02,
    "output_min": -100.0,
    "output_max": 100.0,
    "anti_windup": "back-calculation",
    "tracking_time": 0.5,
}
CASES.update(
    {f"controller.pid.{c}.{k}": (PID, v) for c in PID_CHANNELS for k, v in PID_VALUES.items()}
)
#: A value other than the default for each key of the onboard sensors' tables (each case
#: fits its sensor: an empty table).
SENSOR_VALUES = {
    "imu": {"rate": 250.0, "lever_arm": [0.01, 0.0, 0.02], "cutoff": 80.0},
    "barometer": {"rate": 25.0, "noise": 0.1, "bias_walk": 0.01, "time_constant": 0.05},
    "magnetometer": {"rate": 50.0, "field": [20.0, 0.0, -40.0], "noise": 0.3,
                     "hard_iron": [1.0, 0.0, 0.0], "soft_iron": [1.0, 1.1, 1.0]},
    "gps": {"rate": 5.0, "latency": 0.1, "position_noise": [1.0, 1.0, 2.0],
            "position_error": [0.5, 0.5, 1.0], "error_time": 30.0, "velocity_noise": 0.05},
    "mocap": {"rate": 200.0, "latency": 0.01, "position_noise": 0.001, "attitude_noise": 0.002,
              "dropout": 0.05},
    "rangefinder": {"rate": 20.0, "noise": 0.01, "min_range": 0.1, "max_range": 4.0},
}  # fmt: skip
TRIAD_VALUES = {
    "noise_density": 1e-3, "bias_instability": 1e-4, "bias_time": 50.0, "random_walk": 1e-5,
    "turn_on_bias": 0.01, "scale_factor": [0.01, 0.0, 0.0], "misalignment": [0.0, 0.001, 0.0],
    "range": 100.0, "resolution": 1e-4, "vibration": [0.1, 0.0, 0.2],
}  # fmt: skip
CASES.update(
    {
        f"sensors.{sensor}.{key}": ({"sensors": {sensor: {}}}, value)
        for sensor, values in SENSOR_VALUES.items()
        for key, value in values.items()
    }
)
CASES.update(
    {
        f"sensors.imu.{triad}.{key}": ({"sensors": {"imu": {triad: {}}}}, value)
        for triad in ("accelerometer", "gyroscope")
        for key, value in TRIAD_VALUES.items()
    }
)


def case_files(key: str) -> tuple[dict, dict]:
    """(file without the key, file with it)."""
    base, value = CASES[key]
    base = copy.deepcopy(base)
    if isinstance(value, str) and "[0]." in value:  # an entry of an array of tables
        path, literal = value.split("=", 1)
        table, rest = path.split("[0].")
        data = copy.deepcopy(base)
        node = data
        for part in table.split("."):
            node = node[part]
        node[0][rest] = json.loads(literal)
        return base, data
    data = merged(base, key, value)
    if key == "trajectory.type":
        data["trajectory"].update(radius=1.0, period=5.0)
    if key == "open_loop.table":
        del data["open_loop"]["values"]
    if key == "initial.quaternion":
        base = merged(base, "simulation.attitude", "quaternion")
        data = merged(data, "simulation.attitude", "quaternion")
    return base, data


def test_the_doc_parser_finds_the_tables():
    keys = documented_keys()
    # Spot checks of each form the doc uses: tables, shared rows, paragraphs, arrays of tables.
    for key in (
        "name",
        "vehicle.Iz",
        "controller.gains.kd_theta",
        "controller.pid.*.kp",
        "controller.cascade.kd_attitude",
        "controller.geometric.thrust_max",
        "trajectory.ramp_time",
        "wind.gust.amplitude",
        "wind.turbulence.seed",
        "sensors.noise",
        "output.figures",
        "simulation.gimbal_limit_deg",
    ):
        assert key in keys, key
    assert len(keys) > 80


def test_every_documented_key_has_a_case():
    documented = {
        key.replace("controller.pid.*", f"controller.pid.{c}")
        for key in documented_keys()
        for c in (PID_CHANNELS if "controller.pid.*" in key else ("",))
    }
    missing = documented - set(CASES)
    assert not missing, f"documented keys without a case in {__file__}: {sorted(missing)}"
    assert not set(CASES) - documented, "cases for keys docs/scenarios.md does not list"


def test_the_doc_lists_every_key_of_the_loader():
    # The loader's schema (also the sweeps' parameter paths), with arrays of tables and
    # the per-state sensor tables folded as the doc writes them.
    loader = set()
    for path in schema_paths():
        path = re.sub(r"\[0\]", "", path)
        path = re.sub(r"^sensors\.(noise|bias)\.\w+$", r"sensors.\1", path)
        loader.add(path)
    documented = {
        key.replace("controller.pid.*", f"controller.pid.{c}")
        for key in documented_keys()
        for c in (PID_CHANNELS if "controller.pid.*" in key else ("",))
    }
    # name, description and [output] are not flight parameters, so not in the schema.
    only_documented = documented - loader
    assert {"name", "description", "output.figures"} <= only_documented
    assert all(
        k in ("name", "description", "controller.plugin", "vehicle.file") or k.startswith("output.")
        for k in only_documented
    )
    assert loader <= documented


@pytest.mark.parametrize("key", sorted(CASES))
def test_each_key_is_loaded_from_a_file(tmp_path, key):
    base, data = case_files(key)
    (tmp_path / "base.toml").write_text(to_toml(base) + "\n")
    (tmp_path / "with.toml").write_text(to_toml(data) + "\n")
    without = load_scenario(tmp_path / "base.toml")
    with_key = load_scenario(tmp_path / "with.toml")
    if key == "name":
        assert with_key.name == "renamed" and without.name == "base"
        return
    if key == "controller.plugin":
        # It flies nothing by itself: the file ran and registered its controller.
        assert "user-pd" in registry.names()
        registry.unregister_all()
        return
    assert with_key.name == "with"
    assert repr(dataclass_view(with_key)) != repr(dataclass_view(without)), key
    # Flown: the file with the key flies to the end or to a stop the model reports.
    result = with_key.simulate()
    assert result.status in ("success", "nonfinite", "gimbal_lock", "landed", "crashed")
    assert result.t.size >= 2 and np.all(np.isfinite(result.states[:-1])), key
    if key in NOT_IN_THE_FLIGHT:
        return
    # And the key reaches what the compiled loop reads (many keys act only when a limit is
    # reached, which a short case flight need not do: their arrays differ all the same).
    assert loop_inputs(with_key) != loop_inputs(without), f"{key} does not reach the loop"


#: Keys that change what is written or kept, not the flight.
NOT_IN_THE_FLIGHT = {"description", "output.figures", "output.record_every"}


def loop_inputs(spec) -> list:
    """Every array and number the compiled loop takes for ``spec``'s flight, as bytes."""
    from quadsim.sim.flight_arrays import flight_arrays

    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    # The steps and the number of samples travel beside the arrays.
    scenario = spec.scenario
    found = [repr((scenario.amplitudes, scenario.step_time, scenario.n_samples))]
    pending = list(arrays)  # a NamedTuple, holding named tuples (the tables) of arrays
    while pending:
        item = pending.pop(0)
        if isinstance(item, tuple):
            pending[:0] = item
        else:
            found.append(np.asarray(item).tobytes() if not callable(item) else repr(item))
    return found


def dataclass_view(spec):
    """The run without its name: what the key may change."""
    return (
        spec.description, spec.preset, spec.scenario, spec.options, spec.figures,
        spec.record_every,
    )  # fmt: skip


def test_an_unknown_key_is_still_refused(tmp_path):
    # The cases above would pass vacuously if the loader ignored keys: it refuses a misspelt one.
    from quadsim.io.scenario_file import ScenarioFileError

    (tmp_path / "bad.toml").write_text(
        to_toml({"controller": {"type": "cascade"}, "trajectory": {"type": "hover", "yaww": 0.3}})
    )
    with pytest.raises(ScenarioFileError, match="yaww"):
        load_scenario(tmp_path / "bad.toml")
