"""The import's round trip: a simulated flight written as a PX4 ULog (quadsim.logs.ulog_write),
read back by ``quadsim log``, against what was written.

- The values: at each logged instant the run folder's value is the flight's, to float32 (the
  log's precision), and between instants the linear interpolation of pyulog's own timestamps
  (an independent reader of the times): a clock shifted, scaled or in the wrong unit parts them.
- The clocks: each topic's own rate in run.json; the duration.
- A dropout cut out of the position stays a gap (NaN); a second instance (multi_id 1) of the
  attitude, subscribed first, is not taken for the first.
- The frames: NED/FRD undone exactly; the rotors' geometry in PX4's order and frame against
  quadsim's mixer.
- The same flight as a table (CSV, NED, µs) with a column map.
- Bad input: a log cut in half (imported, said so), corrupt bytes in the header, a non-ULog,
  a fixed-wing or VTOL log, a log without attitude and position: one line, exit 2, nothing
  written; a log without motors imports and says what is missing.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from quadsim.cli import main
from quadsim.logs import ulog
from quadsim.logs.thrust_curve import thrust_fraction
from quadsim.logs.ulog_write import Topic, ULogContent, flight_log, write_flight
from quadsim.physics.mixer import frame_mixer, rotor_positions
from scenario_helpers import run_of, scenario_data

pyulog = pytest.importorskip("pyulog")

#: The position's dropout (s): its samples in this span are cut out.
DROPOUT = (1.5, 2.15)
#: PX4's THR_MDL_FAC written: a curve between linear and quadratic.
FACTOR = 0.4


@pytest.fixture(scope="module")
def flight():
    """The x500 stepping on its rotors, with its IMU's noise, and what was flown."""
    data = scenario_data("x500_step", duration=3.0)
    data["sensors"] = {"seed": 3, "imu": {"rate": 1000.0}}
    spec = run_of(data)
    result = spec.simulate()
    assert result.success
    return spec, result


def _with_dropout_and_instance(content: ULogContent) -> ULogContent:
    """The position with its samples in :data:`DROPOUT` cut out, and a second attitude (the
    first turned by 90° of yaw, as another estimator would not give) subscribed before it."""
    topics = []
    for topic in content.topics:
        if topic.name == "vehicle_local_position":
            t = (topic.timestamp.astype(np.int64) - content.start) / 1e6
            kept = (t < DROPOUT[0]) | (t > DROPOUT[1])
            values = {k: v[kept] for k, v in topic.values.items()}
            topic = dataclasses.replace(topic, timestamp=topic.timestamp[kept], values=values)
        if topic.name == "vehicle_attitude":
            q = topic.values["q"]
            turned = np.column_stack([q[:, 0] - q[:, 3], q[:, 1] - q[:, 2], q[:, 2] + q[:, 1],
                                      q[:, 3] + q[:, 0]]) / np.sqrt(2.0)  # fmt: skip
            topics.append(dataclasses.replace(topic, values={"q": turned}, multi_id=1))
        topics.append(topic)
    return dataclasses.replace(content, topics=topics)


@pytest.fixture(scope="module")
def imported(flight, tmp_path_factory):
    spec, result = flight
    folder = tmp_path_factory.mktemp("roundtrip")
    content = _with_dropout_and_instance(flight_log(result, spec, thr_mdl_fac=FACTOR))
    path = write_flight(content, folder / "flight.ulg")
    out = folder / "run"
    assert main(["log", str(path), "--out", str(out)]) == 0
    return path, out, content


def _csv(path: Path) -> dict:
    names = path.read_text().split("\n", 1)[0].split(",")
    return dict(zip(names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T, strict=True))


def _logged(path: Path, topic: str, multi_id: int = 0):
    """pyulog's own reading of a topic: its times (s from the header's start) and its data."""
    log = pyulog.ULog(str(path))
    data = log.get_dataset(topic, multi_id).data
    return (data["timestamp"].astype(np.int64) - log.start_timestamp) / 1e6, data


def _truth(result, name: str) -> np.ndarray:
    """The flight's quantity in quadsim's frames, by the run folder's columns."""
    columns = {"position": ("x", "y", "z"), "velocity": ("vx", "vy", "vz"),
               "rates": ("p", "q", "r")}  # fmt: skip
    if name == "attitude":
        return result.quaternion
    if name in ("accelerometer", "gyroscope"):
        kind = "accel" if name == "accelerometer" else "gyro"
        return np.column_stack([result.sensors[f"{kind}_{a}"] for a in "xyz"])
    return np.column_stack([result[c] for c in columns[name]])


def _rows(times: np.ndarray, logged: np.ndarray) -> np.ndarray:
    """The rows of ``times`` at the logged instants (µs apart at most)."""
    rows = np.searchsorted(times, logged - 5e-7)
    np.testing.assert_allclose(times[rows], logged, rtol=0, atol=5e-7)
    return rows


def _px4_rotors(frame: str) -> np.ndarray:
    """quadsim's rotor of each of PX4's quad-x indices (front right, rear left, front left,
    rear right), by the signs of its position (forward, left)."""
    xy = rotor_positions(frame, 1.0)
    wanted = ((1, -1), (-1, 1), (1, 1), (-1, -1))
    return np.array([int(np.flatnonzero((np.sign(xy) == w).all(axis=1))[0]) for w in wanted])


QUANTITIES = ("position", "velocity", "attitude", "rates", "accelerometer", "gyroscope")


@pytest.mark.parametrize("name", QUANTITIES)
def test_the_logged_values_are_the_flights(flight, imported, name):
    """At each logged instant the reader's value is the flight's, rounded to float32 (the
    frames' reflections change signs only, so the round trip is exact)."""
    _, result = flight
    path, _, _ = imported
    series = ulog.read_ulog(path).series[name]
    times = result.sensors["t"] if name in ("accelerometer", "gyroscope") else result.t
    rows = _rows(times, series.t)
    expected = _truth(result, name)[rows].astype(np.float32).astype(float)
    np.testing.assert_array_equal(series.values, expected)


def test_the_motors_are_the_rotor_speeds_commands(flight, imported):
    """actuator_motors' commands in PX4's rotor order: the thrust fraction PX4's curve gives
    each is the rotor's requested (w / max_speed)², w² within the rotors' limits, to float32."""
    spec, result = flight
    path, out, _ = imported
    t, data = _logged(path, "actuator_motors")
    rows = _rows(result.t, t)
    actuator = spec.options.actuator
    requested = result.motor_speed_sq[rows][:, _px4_rotors(spec.options.frame)]
    for i in range(4):
        fraction = thrust_fraction(data[f"control[{i}]"].astype(float), FACTOR)
        squared = np.clip(requested[:, i], actuator.min_speed**2, actuator.max_speed**2)
        expected = squared / actuator.max_speed**2
        np.testing.assert_allclose(fraction, expected, rtol=2e-6, atol=1e-7)
    run = json.loads((out / "run.json").read_text())
    vehicle, top = spec.preset.vehicle, spec.options.actuator.max_speed
    hover = vehicle.mass * vehicle.g / (4 * vehicle.thrust_factor * top**2)
    logged_hover = thrust_fraction(run["parameters"]["MPC_THR_HOVER"], FACTOR)
    assert logged_hover == pytest.approx(hover, rel=1e-6)
    assert run["parameters"]["THR_MDL_FAC"] == pytest.approx(FACTOR, rel=1e-7)


def test_the_rotors_geometry_in_px4s_order_and_frame(flight, imported):
    """CA_ROTOR{i}_PX, _PY, _KM against quadsim's mixer: its roll row is y b, its pitch row
    -x b, its yaw row the reaction torque about z up; PX4's PY is right and its KM (torque
    per thrust) + about z down, for a counter-clockwise rotor."""
    spec, _ = flight
    _, out, _ = imported
    parameters = json.loads((out / "run.json").read_text())["parameters"]
    vehicle = spec.preset.vehicle
    b = vehicle.thrust_factor
    mixer = frame_mixer(spec.options.frame, b, vehicle.torque_factor, vehicle.arm_length)
    assert parameters["CA_ROTOR_COUNT"] == 4 and parameters["CA_AIRFRAME"] == 0
    for i, rotor in enumerate(_px4_rotors(spec.options.frame)):
        assert parameters[f"CA_ROTOR{i}_PX"] == pytest.approx(-mixer[2, rotor] / b, rel=1e-6)
        assert parameters[f"CA_ROTOR{i}_PY"] == pytest.approx(-mixer[1, rotor] / b, rel=1e-6)
        assert parameters[f"CA_ROTOR{i}_KM"] == pytest.approx(-mixer[3, rotor] / b, rel=1e-6)
    # PX4's rotor 0 is the front right one.
    assert parameters["CA_ROTOR0_PX"] > 0.0 and parameters["CA_ROTOR0_PY"] > 0.0


@pytest.mark.parametrize(
    "name, topic, fields",
    [("x", "vehicle_local_position", "x"), ("y", "vehicle_local_position", "y"),
     ("vz", "vehicle_local_position", "vz"), ("p", "vehicle_angular_velocity", "xyz[0]"),
     ("r", "vehicle_angular_velocity", "xyz[2]"), ("accel_z", "sensor_combined",
     "accelerometer_m_s2[2]"), ("qy", "vehicle_attitude", "q[2]")],
)  # fmt: skip
def test_the_run_folder_is_the_log_on_one_clock(imported, name, topic, fields):
    """The run folder's columns are pyulog's samples (its own timestamps), linearly
    interpolated onto the clock, NaN before the first, after the last and across the
    dropout; with the frames undone (a sign for y, z, and FRD's y and z)."""
    path, out, _ = imported
    t, data = _logged(path, topic)
    sign = -1.0 if name[-1] in "yz" or name in ("r", "qy") else 1.0
    values = sign * data[fields].astype(float)
    folder = {**_csv(out / "trajectory.csv"), **_csv(out / "sensors.csv")}
    clock = folder["t"]
    inside = (clock >= t[0]) & (clock <= t[-1])
    expected = np.interp(clock, t, values)
    after = np.searchsorted(t, clock, side="right").clip(1, t.size - 1)
    gap = (t[after] - t[after - 1]) > 3.0 * np.median(np.diff(t))
    kept = inside & ~(gap & (clock > t[after - 1]))
    if name == "qy":  # the attitude is normalised after interpolating its components
        q = np.column_stack([np.interp(clock, t, data[f"q[{i}]"]) for i in range(4)])
        expected = -q[:, 2] / np.linalg.norm(q, axis=1)
    np.testing.assert_allclose(folder[name][kept], expected[kept], rtol=1e-6, atol=1e-7)
    assert np.all(np.isnan(folder[name][~kept]))
    if topic == "vehicle_local_position":
        dropped = (clock > DROPOUT[0]) & (clock < DROPOUT[1])
        assert dropped.sum() > 50 and np.all(np.isnan(folder[name][dropped]))


def test_the_clocks_and_the_instances_in_run_json(flight, imported):
    _, result = flight
    _, out, content = imported
    run = json.loads((out / "run.json").read_text())
    quantities = run["quantities"]
    for name, rate in (("accelerometer", 200.0), ("attitude", 50.0), ("rates", 50.0),
                       ("motors", 10.0), ("position", 10.0)):  # fmt: skip
        assert quantities[name]["rate"] == pytest.approx(rate, rel=1e-6), name
    assert run["clock"]["rate"] == pytest.approx(200.0, rel=1e-9)
    assert quantities["position"]["gaps"] == 1 and quantities["attitude"]["gaps"] == 0
    # The second attitude is counted, not read (the values test reads the first).
    assert quantities["attitude"]["instances"] == 2
    assert quantities["accelerometer"]["samples"] == round(result.t[-1] * 200.0) + 1
    last = max(int(topic.timestamp[-1]) for topic in content.topics)
    assert run["log"]["duration"] == pytest.approx((last - content.start) / 1e6, abs=1e-9)
    assert run["log"]["sys_name"] == "quadsim" and run["integrity"] == {"complete": True}
    missing = {"barometer", "magnetometer", "gps", "gps_velocity", "mocap", "mocap_attitude",
               "position_setpoint", "thrust_setpoint"}  # fmt: skip
    assert set(run["missing"]) == missing
    # The flight's frames undone: it climbs 1 m (z up), and the IMU reads about +g up.
    trajectory = _csv(out / "trajectory.csv")
    z = trajectory["z"][np.isfinite(trajectory["z"])]
    assert z.max() - z[0] > 0.8
    sensors = _csv(out / "sensors.csv")
    assert np.nanmedian(sensors["accel_z"][sensors["t"] < 0.9]) == pytest.approx(9.81, abs=0.1)


def test_the_same_flight_as_a_table(flight, tmp_path):
    """The flight's state as a PX4-style table (µs, NED, the FRD attitude) by a column map:
    its rows as they are, in quadsim's frames."""
    _, result = flight
    q = result.quaternion * np.array([1.0, 1.0, -1.0, -1.0])
    table = {"time_us": np.round(result.t * 1e6), "n": result["x"], "e": -result["y"],
             "d": -result["z"], **{f"q{i}": q[:, i] for i in range(4)}}  # fmt: skip
    path = tmp_path / "flight.csv"
    np.savetxt(path, np.column_stack(list(table.values())), delimiter=",",
               header=",".join(table), comments="", fmt="%.17g")  # fmt: skip
    (tmp_path / "map.toml").write_text(
        'time = "time_us"\ntime_unit = "us"\nframe = "ned"\n[columns]\n'
        'x = "n"\ny = "e"\nz = "d"\nqw = "q0"\nqx = "q1"\nqy = "q2"\nqz = "q3"\n'
    )
    out = tmp_path / "run"
    assert main(["log", str(path), "--map", str(tmp_path / "map.toml"), "--out", str(out)]) == 0
    trajectory = _csv(out / "trajectory.csv")
    np.testing.assert_allclose(trajectory["t"], result.t - result.t[0], rtol=0, atol=1e-12)
    for name in ("x", "y", "z", "phi", "theta", "psi"):
        np.testing.assert_allclose(trajectory[name], result[name], rtol=0, atol=1e-12)


# --- Bad input ------------------------------------------------------------------------------


def _refused(capsys, path: Path, out: Path, message: str) -> None:
    assert main(["log", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_a_log_cut_in_half_is_imported_and_said_so(imported, tmp_path, capsys):
    """pyulog reads a log cut inside a message silently as far as it goes; the import takes
    that part and run.json says the file was cut, where and how much of a message is lost."""
    path, whole, _ = imported
    data = path.read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(data[: len(data) // 2 + 7])
    out = tmp_path / "run"
    assert main(["log", str(cut), "--out", str(out)]) == 0
    capsys.readouterr()
    run = json.loads((out / "run.json").read_text())
    integrity = run["integrity"]
    assert integrity["complete"] is False and 0 < integrity["bytes_unread"] < 100
    assert integrity["truncated_at"] + integrity["bytes_unread"] == len(data) // 2 + 7
    full = json.loads((whole / "run.json").read_text())
    assert 0.3 < run["log"]["duration"] / full["log"]["duration"] < 0.7
    # What was read is the whole log's first part.
    first, second = _csv(out / "trajectory.csv"), _csv(whole / "trajectory.csv")
    rows = min(first["t"].size, second["t"].size) - 10
    np.testing.assert_array_equal(first["qw"][:rows], second["qw"][:rows])


def test_corrupt_data_is_imported_as_far_as_it_reads_and_said_so(imported, tmp_path, capsys):
    """Zeros over 200 bytes of the data: pyulog reads to them (this log has no sync markers to
    resynchronise at); run.json names the byte where the messages were lost."""
    path, _, _ = imported
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 200] = bytes(200)
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(bytes(data))
    out = tmp_path / "run"
    assert main(["log", str(bad), "--out", str(out)]) == 0
    capsys.readouterr()
    integrity = json.loads((out / "run.json").read_text())["integrity"]
    assert integrity["complete"] is False and integrity["in_definitions"] is False
    assert middle - 100 < integrity["corrupt_at"] <= middle + 200


@pytest.mark.parametrize(
    "where, message",
    [("magic", "not a ULog"), ("version", "version 9"), ("start", "corrupt ULog header"),
     ("format", "corrupt ULog: the message at byte"),
     ("parameter", "corrupt ULog: the message at byte")],
)  # fmt: skip
def test_corrupt_bytes_in_the_header_are_refused(imported, tmp_path, capsys, where, message):
    path, _, _ = imported
    data = bytearray(path.read_bytes())
    # Where, and the bytes written there.
    at, written = {
        "magic": (2, b"\x80"), "version": (7, b"\x09"), "start": (8, b"\xff" * 8),
        "format": (data.find(b"vehicle_attitude:") + 20, b"\xff" * 8),
        "parameter": (data.find(b"float THR_MDL_FAC") + 2, b"\x80"),
    }[where]  # fmt: skip
    data[at : at + len(written)] = written
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(bytes(data))
    _refused(capsys, bad, tmp_path / "run", message)


def test_a_file_that_is_no_ulog_is_refused(tmp_path, capsys):
    noise = tmp_path / "noise.ulg"
    noise.write_bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    _refused(capsys, noise, tmp_path / "run", "not a ULog")
    short = tmp_path / "short.ulg"
    short.write_bytes(b"ULog\x01\x12")
    _refused(capsys, short, tmp_path / "run", "not a ULog")


@pytest.mark.parametrize(
    "parameters, message",
    [({"CA_AIRFRAME": 1}, "fixed-wing (CA_AIRFRAME 1)"),
     ({"CA_AIRFRAME": 2}, "standard VTOL (CA_AIRFRAME 2)"),
     ({"CA_AIRFRAME": 5}, "vehicle that is not a multirotor (CA_AIRFRAME 5)"),
     ({"CA_AIRFRAME": None, "MAV_TYPE": 1}, "fixed-wing (MAV_TYPE 1)"),
     ({"CA_AIRFRAME": None, "MAV_TYPE": 22}, "standard VTOL) (MAV_TYPE 22)")],
)  # fmt: skip
def test_a_fixed_wing_or_vtol_log_is_refused(flight, tmp_path, capsys, parameters, message):
    spec, result = flight
    content = flight_log(result, spec)
    for name, value in parameters.items():
        if value is None:
            del content.parameters[name]
        else:
            content.parameters[name] = value
    path = write_flight(content, tmp_path / "plane.ulg")
    _refused(capsys, path, tmp_path / "run", message)


def test_a_log_without_attitude_and_position_is_refused(flight, tmp_path, capsys):
    spec, result = flight
    content = flight_log(result, spec)
    content.topics = [t for t in content.topics
                      if t.name not in ("vehicle_attitude", "vehicle_local_position")]  # fmt: skip
    path = write_flight(content, tmp_path / "imu.ulg")
    _refused(capsys, path, tmp_path / "run", "neither vehicle_local_position nor vehicle_attitude")


def test_a_log_without_motors_imports_and_says_so(flight, tmp_path, capsys):
    spec, result = flight
    content = flight_log(result, spec)
    content.topics = [t for t in content.topics if t.name != "actuator_motors"]
    path = write_flight(content, tmp_path / "nomotors.ulg")
    out = tmp_path / "run"
    assert main(["log", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    run = json.loads((out / "run.json").read_text())
    assert run["missing"]["motors"] == ["actuator_motors", "actuator_outputs"]
    assert "motors" not in run["quantities"] and "inputs.csv" not in run["files"]
    assert "trajectory.csv" in run["files"]


def test_the_motion_capture_is_read_in_quadsims_frames(flight, tmp_path):
    """att_pos_mocap (PX4 before 1.11; NED, q FRD to NED) written with the flight's true
    position and attitude at 20 Hz: the import's mocap_* columns are the flight's in quadsim's
    frames, linearly interpolated between the capture's instants (to float32)."""
    spec, result = flight
    content = flight_log(result, spec)
    rows = np.arange(0, result.t.size, 50)  # 20 Hz of the 1 kHz flight
    position = result.states[rows, :3] * np.array([1.0, -1.0, -1.0])  # NWU -> NED
    q = result.quaternion[rows] * np.array([1.0, 1.0, -1.0, -1.0])  # FLU/NWU -> FRD/NED
    fields = (("float", "x", 0), ("float", "y", 0), ("float", "z", 0), ("float", "q", 4))
    stamps = (content.start + np.round(result.t[rows] * 1e6)).astype(np.uint64)
    values = {"x": position[:, 0], "y": position[:, 1], "z": position[:, 2], "q": q}
    content.topics.append(Topic("att_pos_mocap", fields, stamps, values))
    path = write_flight(content, tmp_path / "mocap.ulg")
    out = tmp_path / "run"
    assert main(["log", str(path), "--out", str(out)]) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["quantities"]["mocap"]["topic"] == "att_pos_mocap"
    assert run["quantities"]["mocap_attitude"]["rate"] == pytest.approx(20.0)
    sensors = _csv(out / "sensors.csv")
    clock, t = sensors["t"], result.t[rows]
    inside = (clock >= t[0]) & (clock <= t[-1])
    assert inside.sum() > 500  # the 200 Hz clock over 3 s
    for i, axis in enumerate("xyz"):
        expected = np.interp(clock[inside], t, result.states[rows, i])
        np.testing.assert_allclose(sensors[f"mocap_{axis}"][inside], expected, atol=1e-5)
    # The quaternion is interpolated on the sphere; between samples 50 ms apart it is within
    # 1e-4 of the linear interpolation of its components.
    for i, part in enumerate("wxyz"):
        expected = np.interp(clock[inside], t, result.quaternion[rows, i])
        np.testing.assert_allclose(sensors[f"mocap_q_{part}"][inside], expected, atol=1e-4)
