"""Simulated flights written as imported flight logs, for the replay and identification tests.

:func:`write_log_folder` flies a scenario and writes the run folder ``quadsim log`` would write
of a PX4 log of it: the state on a uniform clock at the IMU's rate, the IMU's readings, and the
motor commands that PX4 would log, sampled at ``motor_rate`` and resampled to the clock by
linear interpolation, as the import does; ``run.json`` of kind "flight log" with the parameters
and the motors' rate.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.logs.thrust_curve import command_for
from quadsim.physics.mixer import YAW_SIGNS

#: x500: a take-off, then roll, pitch and yaw steps held (the vehicle drifts, and drags).
STEPS = {
    "vehicle": {"preset": "x500"},
    "setpoints": {"step_time": 1.0, "z": 1.5, "phi": 0.15, "theta": -0.1, "psi": 0.4},
    "simulation": {"duration": 8.0, "dt": 0.001},
    "sensors": {"seed": 3, "imu": {"rate": 200.0}},
}


def write_log_folder(folder: Path, data: dict = STEPS, *, motor_rate: float = 10.0,
                     curve: float = 0.0) -> object:  # fmt: skip
    """Fly ``data`` and write it as an imported log into ``folder``; return the RunSpec."""
    spec = run_spec_from_dict(data, source="<log flight>", name="log")
    result = spec.simulate()
    folder.mkdir(parents=True, exist_ok=True)
    sensors = result.sensors
    t_imu = sensors["t"][np.isfinite(sensors["accel_x"])]
    t = result.t
    clock = t_imu
    states = np.column_stack([np.interp(clock, t, result.states[:, i]) for i in range(12)])
    max_speed = spec.options.actuator.max_speed
    low = spec.options.actuator.min_speed
    requested = np.clip(result.motor_speed_sq, low**2, max_speed**2) / max_speed**2
    commands = command_for(requested, curve)
    motor_t = np.arange(0.0, t[-1], 1.0 / motor_rate)
    held = np.column_stack([np.interp(motor_t, t, commands[:, i]) for i in range(4)])
    motors = np.column_stack([np.interp(clock, motor_t, held[:, i]) for i in range(4)])
    # PX4's motor order (front right, back left, front left, back right) from quadsim's x frame
    # (M1 back right, M2 front right, M3 front left, M4 back left).
    motors = motors[:, [1, 3, 2, 0]]
    names = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r")
    _write(folder / "trajectory.csv", {"t": clock, **dict(zip(names, states.T, strict=True))})
    readings = {}
    for column in ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z"):
        values = sensors[column]
        sampled = np.isfinite(values)
        readings[column] = np.interp(clock, sensors["t"][sampled], values[sampled])
    _write(folder / "sensors.csv", {"t": clock, **readings})
    _write(folder / "inputs.csv", {"t": clock, **{f"motor_{i}": motors[:, i] for i in range(4)}})
    # Their positions forward-right-down, and PX4's moment sign (+ counter-clockwise, whose
    # torque is − about quadsim's up axis): quadsim's M2, M4, M3, M1 turn the body by YAW_SIGNS.
    x500_geometry = {}
    for i, (px, py, rotor) in enumerate(((1, 1, 1), (-1, -1, 3), (1, -1, 2), (-1, 1, 0))):
        x500_geometry.update({f"CA_ROTOR{i}_PX": 0.174 * px, f"CA_ROTOR{i}_PY": 0.174 * py,
                              f"CA_ROTOR{i}_KM": -0.05 * YAW_SIGNS[rotor]})  # fmt: skip
    document = {
        "kind": "flight log",
        "parameters": {"THR_MDL_FAC": curve, "CA_ROTOR_COUNT": 4, **x500_geometry},
        "quantities": {"motors": {"rate": motor_rate}},
    }
    (folder / "run.json").write_text(json.dumps(document), encoding="utf-8")
    return spec


def _write(path: Path, columns: dict) -> None:
    names = list(columns)
    np.savetxt(path, np.column_stack([columns[n] for n in names]), delimiter=",",
               header=",".join(names), comments="")  # fmt: skip
