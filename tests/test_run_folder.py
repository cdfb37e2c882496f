"""One owner for each format: the run folder (quadsim.io.run_folder) and the status
(quadsim._jit.status.Status).

- the run folder's file names are written in one module only;
- a folder ``quadsim run`` wrote is read by the one reader, which the report and the
  animation both use;
- every Status member has a code, a name and a message, the kernels' layout.STATUS_*
  are its codes, and single and batched flights name each status alike.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim.io import run_folder
from quadsim.sim.batch import fly_batch
from quadsim.sim.result import CSV_COLUMNS
from report_helpers import fly_seed
from scenario_helpers import run_of, scenario_data

PACKAGE = Path(run_folder.__file__).resolve().parents[1]
#: The names of a run folder's files, as run_folder declares them.
FILE_NAMES = (
    run_folder.TRAJECTORY_FILE,
    run_folder.RUN_FILE,
    run_folder.METRICS_FILE,
    run_folder.METRICS_TABLE_FILE,
    run_folder.OVERVIEW_FILE,
    run_folder.REPORT_FILE,
    run_folder.ANIMATION_FILE,
)


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the string constants that are docstrings (of modules, classes, functions)
    or the bare strings after an assignment that document it (``#:`` style's sibling)."""
    found = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if not isinstance(body, list):
            continue
        for statement in body:
            if isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant):
                found.add(id(statement.value))
    return found


def _literals(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every string constant in a module's code, docstrings left out."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _docstrings(tree)
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip
    ]


def _names_a_file(text: str) -> bool:
    """Whether a string is one of the files' names as a path (``"run.json"``, the
    ``"/run.json"`` of an f-string): prose that mentions one (a command's help) is not."""
    return any(text.lstrip("/") == name or text.endswith("/" + name) for name in FILE_NAMES)


def test_the_run_folders_file_names_are_written_in_one_module():
    owner = Path(run_folder.__file__).resolve()
    assert {text for _, text in _literals(owner)} >= set(FILE_NAMES)
    assert _names_a_file("run.json") and _names_a_file("/trajectory.csv")
    assert not _names_a_file("write trajectory.csv and run.json")
    elsewhere = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.resolve() == owner:
            continue
        for line, text in _literals(path):
            if _names_a_file(text):
                elsewhere.append(f"{path.relative_to(PACKAGE)}:{line}: {text!r}")
    assert elsewhere == []


def test_a_folder_quadsim_run_wrote_is_read_by_the_one_reader(tmp_path):
    from quadsim.report.scene import load_run

    folder = fly_seed(tmp_path / "seed")
    read = run_folder.read_run_folder(folder)
    document = json.loads((folder / run_folder.RUN_FILE).read_text(encoding="utf-8"))
    assert read.run == document and read.name == "seed" == document["name"]
    assert read.trajectory.columns == CSV_COLUMNS
    assert len(read.trajectory) == document["samples"] == 10001
    metrics = (folder / run_folder.METRICS_FILE).read_text(encoding="utf-8")
    assert read.metrics == json.loads(metrics)
    assert read.scenario_file == document["scenario_file"]
    assert set(document["files"]) <= {entry.name for entry in folder.iterdir()}
    vehicle = read.vehicle()
    assert (vehicle.frame, vehicle.arm_length, vehicle.notes) == ("+", 0.23, ())
    assert read.waypoints() is None
    # The animation's view of the same folder comes from the same reader.
    drawn = load_run(folder)
    np.testing.assert_array_equal(drawn.t, read.trajectory["t"])
    np.testing.assert_array_equal(drawn.quaternion, read.trajectory.attitude()[0])
    assert drawn.name == read.name and drawn.arm_length == vehicle.arm_length


def test_body_to_earth_is_the_physics_rotation_for_either_attitude():
    from quadsim.physics.dynamics import (
        quaternion_from_euler,
        quaternion_to_rotation,
        rotation_earth_to_body,
    )

    angles = np.array([[0.3, -0.2, 1.1], [0.0, 0.0, 0.0], [-1.0, 0.7, -2.5]])
    quaternions = np.array([quaternion_from_euler(*row) for row in angles])
    # Scaled, as a file's rounded quaternion may be: the rotation normalises it first.
    from_quaternion = run_folder.body_to_earth(quaternion=1.5 * quaternions)
    from_angles = run_folder.body_to_earth(angles=angles)
    for k, row in enumerate(angles):
        np.testing.assert_array_equal(from_angles[k], np.array(rotation_earth_to_body(*row)).T)
        q = quaternions[k] / np.sqrt(np.sum(quaternions[k] ** 2))
        np.testing.assert_allclose(from_quaternion[k], quaternion_to_rotation(*q), atol=1e-15)
    np.testing.assert_allclose(from_quaternion, from_angles, atol=1e-14)
    assert run_folder.body_to_earth() is None


def test_every_status_has_a_code_a_name_and_a_message():
    codes = [int(status) for status in Status]
    labels = [status.label for status in Status]
    assert len(set(codes)) == len(codes) and len(set(labels)) == len(labels)
    for status in Status:
        assert status.label == status.name.lower() and status.label.isidentifier()
        assert isinstance(status.message, str) and status.message.strip()
        assert Status.label_of(np.int64(int(status))) == status.label
    kernel = {
        layout.STATUS_OK: Status.SUCCESS,
        layout.STATUS_NONFINITE: Status.NONFINITE,
        layout.STATUS_GIMBAL_LOCK: Status.GIMBAL_LOCK,
        layout.STATUS_LANDED: Status.LANDED,
        layout.STATUS_CRASHED: Status.CRASHED,
    }
    for code, status in kernel.items():
        assert type(code) is int and code == status.value


def test_single_and_batched_flights_name_each_status_alike():
    seed = scenario_data("seed")
    runs = [
        run_of(seed),
        run_of(seed, **{"setpoints.theta": 1.6, "controller.gains.kp_theta": 20.0}),
        run_of(scenario_data("crash", 15.0)),
        run_of(scenario_data("takeoff_land", 15.0)),
    ]
    single = [run.simulate().status for run in runs]
    assert single == ["success", "gimbal_lock", "crashed", "landed"]
    assert list(fly_batch(runs, threads=1).status) == single
    assert set(single) <= {status.label for status in Status}
