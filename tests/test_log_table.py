"""Flight logs as tables (CSV, Parquet) read by a TOML column map (``quadsim log --map``),
against values computed independently (scipy's rotations, the units by hand)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.cli import main
from quadsim.io.run_folder import read_run_folder
from quadsim.logs.importing import import_log
from quadsim.logs.table import MapError, read_map

#: A Crazyflie client's log: ms, metres, degrees (its legacy pitch of the opposite sign),
#: motors' PWM of 0-65535.
CRAZYFLIE_MAP = """
time = "timestamp"
time_unit = "ms"
angles = "deg"
[columns]
x = "stateEstimate.x"
y = "stateEstimate.y"
z = "stateEstimate.z"
phi = "stabilizer.roll"
theta = {column = "stabilizer.pitch", scale = -1.0}
psi = "stabilizer.yaw"
motor_0 = {column = "motor.m1", scale = 1.5259021896696422e-05}
"""


def _crazyflie(tmp_path, rows=200):
    t = np.arange(rows) * 10.0 + 1234.0  # ms
    s = t / 1000.0
    table = {
        "timestamp": t, "stateEstimate.x": np.cos(s), "stateEstimate.y": np.sin(s),
        "stateEstimate.z": 1.0 + 0.1 * s, "stabilizer.roll": 5.0 * np.sin(3 * s),
        "stabilizer.pitch": -3.0 * np.cos(2 * s), "stabilizer.yaw": 170.0 * np.sin(s),
        "motor.m1": 30000.0 + 1000.0 * np.sin(s),
    }  # fmt: skip
    path = tmp_path / "cf.csv"
    header = ",".join(table)
    np.savetxt(path, np.column_stack(list(table.values())), delimiter=",", header=header,
               comments="")  # fmt: skip
    (tmp_path / "cf.toml").write_text(CRAZYFLIE_MAP)
    return path, tmp_path / "cf.toml", table


def _csv(path):
    names = path.read_text().split("\n", 1)[0].split(",")
    return dict(zip(names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T, strict=True))


def test_a_crazyflie_table_is_read_by_its_map(tmp_path):
    path, mapping, table = _crazyflie(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    import_log(path, out, column_map=mapping)
    state, inputs = _csv(out / "trajectory.csv"), _csv(out / "inputs.csv")
    np.testing.assert_allclose(state["t"], (table["timestamp"] - 1234.0) / 1000.0, atol=1e-12)
    np.testing.assert_allclose(state["x"], table["stateEstimate.x"], atol=1e-12)
    np.testing.assert_allclose(state["phi"], np.radians(table["stabilizer.roll"]), atol=1e-12)
    np.testing.assert_allclose(state["theta"], -np.radians(table["stabilizer.pitch"]), atol=1e-12)
    np.testing.assert_allclose(inputs["motor_0"], table["motor.m1"] / 65535.0, atol=1e-12)
    # The quaternion of the angles: yaw, then pitch, then roll (scipy's intrinsic ZYX).
    q = np.column_stack([state[c] for c in ("qw", "qx", "qy", "qz")])
    angles = np.column_stack([state["psi"], state["theta"], state["phi"]])
    expected = Rotation.from_euler("ZYX", angles).as_quat(scalar_first=True)
    np.testing.assert_allclose(np.abs(np.sum(q * expected, axis=1)), 1.0, atol=1e-12)
    run = json.loads((out / "run.json").read_text())
    assert run["kind"] == "flight log" and run["log"]["format"] == "csv"
    assert run["map"]["columns"]["theta"] == {"column": "stabilizer.pitch", "scale": -1.0}
    assert read_run_folder(out).trajectory.values.shape[0] == 200


def test_a_ned_table_is_turned_into_quadsims_frames(tmp_path):
    rng = np.random.default_rng(5)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    position = rng.normal(size=(50, 3))
    rates = rng.normal(size=(50, 3))
    names = ["time", "n", "e", "d", "q0", "q1", "q2", "q3", "wx", "wy", "wz"]
    data = np.column_stack([np.arange(50) * 0.01, position, q, rates])
    np.savetxt(tmp_path / "mocap.csv", data, delimiter=",", header=",".join(names), comments="")
    (tmp_path / "map.toml").write_text("""
time = "time"
frame = "ned"
[columns]
x = "n"
y = "e"
z = "d"
qw = "q0"
qx = "q1"
qy = "q2"
qz = "q3"
p = "wx"
q = "wy"
r = "wz"
""")
    out = tmp_path / "out"
    out.mkdir()
    import_log(tmp_path / "mocap.csv", out, column_map=tmp_path / "map.toml")
    state = _csv(out / "trajectory.csv")
    T = np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(np.column_stack([state[c] for c in "xyz"]), position @ T,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(np.column_stack([state[c] for c in "pqr"]), rates @ T, atol=1e-12)
    ours = Rotation.from_quat(np.column_stack([state[c] for c in ("qw", "qx", "qy", "qz")]),
                              scalar_first=True).as_matrix()  # fmt: skip
    theirs = Rotation.from_quat(q, scalar_first=True).as_matrix()
    np.testing.assert_allclose(ours, T @ theirs @ T, atol=1e-12)
    # Quadsim's Euler angles of that attitude (yaw of the z-up frame: atan2(R10, R00)).
    np.testing.assert_allclose(state["psi"], np.arctan2(ours[:, 1, 0], ours[:, 0, 0]), atol=1e-9)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('time = "t"\n[columns]\nx = "a"\nwind = "b"\n', "columns.wind: not one of"),
        ('time = "t"\nunits = "si"\n[columns]\nx = "a"\n', "unknown key 'units'"),
        ('time = "t"\ntime_unit = "min"\n[columns]\nx = "a"\n', "time_unit: 'min'"),
        ('time = "t"\nframe = "enu"\n[columns]\nx = "a"\n', "frame: 'enu'"),
        ('time = "t"\n[columns]\nx = {column = "a", scale = "2"}\n', "columns.x: give"),
        ('time = "t"\n[columns]\n', "map at least one"),
        ('[columns]\nx = "a"\n', "time: give"),
    ],
)
def test_a_bad_map_is_refused_naming_the_key(tmp_path, text, message):
    (tmp_path / "map.toml").write_text(text)
    with pytest.raises(MapError, match=message):
        read_map(tmp_path / "map.toml")


def test_the_command_and_its_refusals(tmp_path, capsys):
    path, mapping, _ = _crazyflie(tmp_path)
    out = tmp_path / "flight"
    assert main(["log", str(path), "--map", str(mapping), "--out", str(out)]) == 0
    assert "wrote 3 files" in capsys.readouterr().out
    backwards = tmp_path / "back.csv"
    backwards.write_text("timestamp,stateEstimate.x\n0,1\n10,2\n5,3\n")
    (tmp_path / "x.toml").write_text('time = "timestamp"\n[columns]\nx = "stateEstimate.x"\n')
    missing = tmp_path / "x_missing.toml"
    missing.write_text('time = "timestamp"\n[columns]\nx = "pos.x"\n')
    for argv, text in (
        (["log", str(path), "--out", str(tmp_path / "a")], "read with --map"),
        (["log", str(backwards), "--map", str(tmp_path / "x.toml"), "--out", str(tmp_path / "b")],
         "does not increase at line 4"),
        (["log", str(path), "--map", str(missing), "--out", str(tmp_path / "c")],
         "no column 'pos.x'"),
        (["log", str(path), "--map", str(mapping), "--rate", "50", "--out", str(tmp_path / "d")],
         "own rows' times"),
    ):  # fmt: skip
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert text in err and err.count("\n") == 1, err
        assert not (tmp_path / argv[-1].rsplit("/", 1)[-1]).exists()
