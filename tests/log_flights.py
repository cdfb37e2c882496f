"""Simulated flights as imported PX4 logs, for the replay and identification tests.

:func:`write_log_folder` flies a scenario, writes it as the ULog a PX4 autopilot would keep
(:func:`quadsim.logs.ulog_write.write_flight`: the IMU at 200 Hz, the attitude and rates at
50 Hz, the position and the motors' commands at 10 Hz unless ``motor_rate`` says otherwise)
and imports it with ``quadsim log``'s :func:`~quadsim.logs.importing.import_log`: the whole
round trip a real log takes.
"""

from __future__ import annotations

from pathlib import Path

from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.logs.importing import import_log
from quadsim.logs.ulog_write import write_flight

#: x500: a take-off, then roll, pitch and yaw steps held (the vehicle drifts, and drags).
STEPS = {
    "vehicle": {"preset": "x500"},
    "setpoints": {"step_time": 1.0, "z": 1.5, "phi": 0.15, "theta": -0.1, "psi": 0.4},
    "simulation": {"duration": 8.0, "dt": 0.001},
    "sensors": {"seed": 3, "imu": {"rate": 200.0}},
}


def write_log_folder(folder: Path, data: dict = STEPS, *, motor_rate: float = 10.0):
    """Fly ``data``, write it as a ULog beside ``folder`` and import it into ``folder``;
    return the RunSpec."""
    spec = run_spec_from_dict(data, source="<log flight>", name="log")
    result = spec.simulate()
    folder.mkdir(parents=True, exist_ok=True)
    log = folder.with_suffix(".ulg")
    write_flight(result, log, spec, rates={"actuator_motors": motor_rate})
    import_log(log, folder)
    return spec
