"""Every file a user can name: one line on stderr, exit status 2, no traceback, nothing written.

The inputs of issue 13 that concern reading files and values: special files
(FIFO, device, directory), a file over the size limit, encodings (a UTF-8
byte-order mark is accepted, UTF-16 and other non-UTF-8 bytes are refused by
name), nesting beyond the limit, numbers out of range, NaN and infinities in a
sweep's distributions, counts over their documented limits, a path component
over 255 characters, and the wrong kind of file for the command.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadsim.cli import main
from quadsim.io import checks, schema, toml_input
from quadsim.io.scenario_file import ScenarioFileError, load_scenario
from quadsim.sweep import spec as sweep_spec
from quadsim.sweep.spec import SweepSpecError, load_sweep
from sweep_helpers import BASE, write_spec

SEED = Path(__file__).resolve().parents[1] / "scenarios" / "seed.toml"
#: A spec over BASE that loads (two flights).
GOOD_SPEC = '[grid]\n"vehicle.mass" = [0.6, 0.7]\n'
#: A target ``quadsim tune`` accepts, so that only the file is wrong.
TUNE = ("--target", "settling_time<=1.5")


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty current folder: a command that refuses its input must leave it empty."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    yield cwd
    assert list(cwd.iterdir()) == [], "a refused command wrote into the current folder"


def refused(capsys, argv: list[str], path: str, key: str | None, reason: str) -> str:
    """Run ``quadsim ARGV`` in-process: exit 2, one stderr line ``path: key: ...reason...``."""
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    where = f"{path}: {key}: " if key else f"{path}: "
    assert lines[0].startswith(f"quadsim: error: {where}"), lines[0]
    assert reason in lines[0], lines[0]
    return lines[0]


def refused_in_child(argv: list[str], path: str, reason: str) -> None:
    """As :func:`refused`, in a child process (a FIFO that blocked would hang the tests)."""
    ran = subprocess.run(
        [sys.executable, "-m", "quadsim", *argv],
        capture_output=True,
        text=True,
        cwd=os.getcwd(),
        timeout=120,  # a hang fails the test instead of stopping the suite
        check=False,
    )
    assert ran.returncode == 2, ran.stderr
    assert ran.stdout == "" and "Traceback" not in ran.stderr
    lines = ran.stderr.splitlines()
    assert len(lines) == 1, ran.stderr
    assert lines[0].startswith(f"quadsim: error: {path}: "), lines[0]
    assert reason in lines[0], lines[0]


def scenario_commands(path: Path) -> list[list[str]]:
    """Every command that reads a scenario file, given ``path``."""
    return [["run", str(path)], ["linearize", str(path)], ["tune", str(path), *TUNE]]


# --- Special files --------------------------------------------------------------------------
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this platform")
def test_a_fifo_is_refused_without_opening_it(workdir, tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for argv in [*scenario_commands(fifo), ["sweep", str(fifo)]]:
        refused_in_child(argv, str(fifo), "is a FIFO (named pipe), not a")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this platform")
def test_a_fifo_as_the_base_scenario_of_a_sweep_is_refused(workdir, tmp_path):
    spec = write_spec(tmp_path, GOOD_SPEC)
    (tmp_path / "base.toml").unlink()
    os.mkfifo(tmp_path / "base.toml")
    refused_in_child(["sweep", str(spec)], f"{spec}: scenario", "base.toml: is a FIFO")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero on this platform")
def test_a_device_is_refused(workdir):
    for argv in [*scenario_commands(Path("/dev/zero")), ["sweep", "/dev/zero"]]:
        refused_in_child(argv, "/dev/zero", "is a character device, not a")


def test_a_directory_is_refused(workdir, tmp_path, capsys):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for argv in scenario_commands(folder):
        refused(capsys, argv, str(folder), None, "is a directory, not a scenario file")
    refused(capsys, ["sweep", str(folder)], str(folder), None, "is a directory, not a sweep spec")


def test_a_file_over_the_size_limit_is_refused(workdir, tmp_path, capsys):
    big = tmp_path / "big.toml"
    # Valid TOML (a comment), one byte over the limit.
    big.write_bytes(b"#" * toml_input.MAX_FILE_BYTES + b"\n")
    for argv in [*scenario_commands(big), ["sweep", str(big)]]:
        refused(capsys, argv, str(big), None, f"{toml_input.MAX_FILE_BYTES + 1} bytes, more than")


def test_a_file_at_the_size_limit_is_read(tmp_path):
    path = tmp_path / "padded.toml"
    text = SEED.read_bytes()
    path.write_bytes(text + b"#" * (toml_input.MAX_FILE_BYTES - len(text) - 1) + b"\n")
    assert path.stat().st_size == toml_input.MAX_FILE_BYTES
    assert load_scenario(path).scenario == load_scenario(SEED).scenario


def test_a_path_component_over_255_characters_is_one_line(workdir, capsys):
    long_name = "a" * 300 + ".toml"
    for argv in [*scenario_commands(Path(long_name)), ["sweep", long_name]]:
        refused(capsys, argv, long_name, None, "cannot read: ")


# --- Encodings ------------------------------------------------------------------------------
def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    plain = tmp_path / "plain.toml"
    plain.write_text('name = "bom"\n[setpoints]\nz = 0.5\n', encoding="utf-8")
    marked = tmp_path / "marked.toml"
    marked.write_text(plain.read_text(encoding="utf-8"), encoding="utf-8-sig")
    assert marked.read_bytes()[:3] == b"\xef\xbb\xbf"
    spec = load_scenario(marked)
    assert spec.name == "bom"
    assert spec.scenario.amplitudes == (0.5, 0.0, 0.0, 0.0)
    assert main(["linearize", str(marked)]) == 0  # the command reads it too
    # A spec with one too, over a base scenario with one.
    path = write_spec(tmp_path, GOOD_SPEC)
    for file in (path, tmp_path / "base.toml"):
        file.write_text(file.read_text(encoding="utf-8"), encoding="utf-8-sig")
    assert load_sweep(path).grid[0].values == (0.6, 0.7)


@pytest.mark.parametrize(
    ("encoding", "name"), [("utf-16", "UTF-16"), ("utf-16-be", "UTF-16"), ("utf-32", "UTF-32")]
)
def test_utf16_and_utf32_are_refused_by_name(workdir, tmp_path, capsys, encoding, name):
    path = tmp_path / "wide.toml"
    path.write_text("\ufeff" * encoding.endswith("be") + 'name = "x"\n', encoding=encoding)
    assert path.read_bytes()[:2] in (b"\xff\xfe", b"\xfe\xff")  # a byte-order mark
    for argv in [*scenario_commands(path), ["sweep", str(path)]]:
        refused(capsys, argv, str(path), None, f"not UTF-8 text: starts with a {name} byte-order")


def test_bytes_that_are_not_utf8_are_refused_with_their_place(workdir, tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes('description = "x"\nname = "Sch\xf6n"\n'.encode("latin-1"))
    # 18 bytes of line 1, then 'name = "Sch' (11 bytes): the 0xf6 is at offset 29.
    reason = "not UTF-8 text: byte 0xf6 at offset 29 (line 2)"
    for argv in [*scenario_commands(path), ["sweep", str(path)]]:
        refused(capsys, argv, str(path), None, reason)


# --- Nesting --------------------------------------------------------------------------------
def test_a_document_nested_100000_deep_is_refused(workdir, tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 100_000 + "\n")
    for argv in [*scenario_commands(path), ["sweep", str(path)]]:
        refused(capsys, argv, str(path), None, f"nested deeper than {toml_input.MAX_NESTING}")


def test_table_headers_nested_beyond_the_limit_are_refused(workdir, tmp_path, capsys):
    # A header nests without recursion in the parser; the depth of the document counts.
    path = tmp_path / "headers.toml"
    depth = toml_input.MAX_NESTING
    path.write_text("[" + ".".join(["vehicle"] * depth) + "]\n")
    refused(capsys, ["run", str(path)], str(path), None, f"nested {depth + 1} deep; at most")


def test_nesting_at_the_limit_is_parsed(tmp_path):
    # The root table is level 1: MAX_NESTING - 1 arrays inside it are allowed.
    depth = toml_input.MAX_NESTING - 1
    path = tmp_path / "arrays.toml"
    path.write_text("x = " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == "x" and "unknown key" in caught.value.reason


# --- Numbers out of range -------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "key", "samples"),
    [
        ("[simulation]\ndt = 1e-300\n", "simulation.dt", "1e+301 samples"),
        ("[simulation]\nduration = 1e9\n", "simulation.duration", "1e+12 samples"),
        ("[simulation]\nduration = 1e308\ndt = 1e-10\n", "simulation.dt", "inf samples"),
    ],
    ids=["dt-1e-300", "duration-1e9", "ratio-beyond-float"],
)
def test_an_absurd_number_of_samples_is_refused_naming_the_keys(
    workdir, tmp_path, capsys, text, key, samples
):
    path = tmp_path / "samples.toml"
    path.write_text(text)
    for argv in scenario_commands(path):
        line = refused(capsys, argv, str(path), key, samples)
        assert "simulation.duration" in line and "simulation.dt" in line
        assert f"more than the {checks.MAX_SAMPLES} a flight may have" in line


def test_the_largest_number_of_samples_is_accepted_and_one_more_refused(tmp_path):
    # dt = 0.5 s and these durations are exact in binary: (10^9 - 1) steps of 0.5 s are
    # 10^9 samples (0 to duration inclusive), 10^9 steps one more. Loading allocates
    # nothing per sample for a setpoint flight (only flying it would); decimated, its log
    # (1000 rows) fits any memory budget.
    assert checks.MAX_SAMPLES == 10**9
    path = tmp_path / "longest.toml"
    path.write_text(
        "[simulation]\nduration = 499999999.5\ndt = 0.5\n[output]\nrecord_every = 1000000\n"
    )
    assert load_scenario(path).scenario.n_samples == 10**9
    path.write_text("[simulation]\nduration = 500000000.0\ndt = 0.5\n")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == "simulation.dt" and "1e+09 samples" in caught.value.reason


@pytest.mark.parametrize(
    ("kind", "limit"),
    [("waypoints", schema.MAX_WAYPOINTS),
     ("minimum-snap", schema.MAX_MINIMUM_SNAP_POINTS)],
)  # fmt: skip
def test_too_many_trajectory_points_are_refused(workdir, tmp_path, capsys, kind, limit):
    n = limit + 1
    times = ", ".join(str(i) for i in range(n))
    points = ", ".join(f"[{i}, 0, 1]" for i in range(n))
    path = tmp_path / "points.toml"
    path.write_text(
        f'[controller]\ntype = "geometric"\n[trajectory]\ntype = "{kind}"\n'
        f"times = [{times}]\npoints = [{points}]\n"
    )
    refused(
        capsys, ["run", str(path)], str(path), "trajectory.points",
        f"{n} entries, more than the {limit} a {kind!r} trajectory may have",
    )  # fmt: skip


# --- The wrong kind of file -----------------------------------------------------------------
def test_a_sweep_spec_given_to_a_scenario_command_points_to_quadsim_sweep(
    workdir, tmp_path, capsys
):
    spec = write_spec(tmp_path, GOOD_SPEC)
    for argv in scenario_commands(spec):
        refused(capsys, argv, str(spec), "scenario", "looks like a sweep spec (docs/sweeps.md), "
                "which `quadsim sweep` reads")  # fmt: skip
    # A spec without its scenario key: its [grid] gives it away.
    path = tmp_path / "grid_only.toml"
    path.write_text(GOOD_SPEC)
    refused(capsys, ["run", str(path)], str(path), "grid", "`quadsim sweep` reads")


def test_a_sweep_spec_as_the_base_scenario_of_a_sweep_is_refused(workdir, tmp_path, capsys):
    spec = write_spec(tmp_path, GOOD_SPEC)
    (tmp_path / "base.toml").write_text('scenario = "other.toml"\n' + GOOD_SPEC)
    reason = f"{tmp_path / 'base.toml'}: is a sweep spec (it has 'scenario'), not a scenario file"
    refused(capsys, ["sweep", str(spec)], str(spec), "scenario", reason)


def test_a_scenario_given_to_quadsim_sweep_points_to_quadsim_run(workdir, tmp_path, capsys):
    path = tmp_path / "flight.toml"
    path.write_text(BASE)
    refused(capsys, ["sweep", str(path)], str(path), "setpoints",
            "looks like a scenario (docs/scenarios.md), which `quadsim run` flies; a sweep spec "
            'names its base scenario with scenario = "flight.toml"')  # fmt: skip


@pytest.mark.parametrize("key", ["scenario", "chunk_size", "grid", "random", "plots"])
def test_each_key_only_sweep_specs_have_marks_a_sweep_spec(tmp_path, key):
    # The root keys of docs/sweeps.md that docs/scenarios.md does not have.
    path = tmp_path / "spec.toml"
    path.write_text(f"{key} = 1\n")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == key and "`quadsim sweep` reads" in caught.value.reason


# --- Sweep specs: NaN, infinities and counts -------------------------------------------------
NAN_AND_INF = [
    ('"vehicle.mass" = { uniform = [nan, 0.7] }', 'random."vehicle.mass"',
     "uniform = [low, high]: low is nan: NaN and infinities are not allowed"),
    ('"vehicle.mass" = { uniform = [0.5, inf] }', 'random."vehicle.mass"',
     "uniform = [low, high]: high is inf: NaN and infinities are not allowed"),
    ('"vehicle.mass" = { normal = [0.6, nan] }', 'random."vehicle.mass"',
     "normal = [mean, std]: std is nan: NaN and infinities are not allowed"),
    ('"vehicle.mass" = { normal = [-inf, 0.1] }', 'random."vehicle.mass"',
     "normal = [mean, std]: mean is -inf: NaN and infinities are not allowed"),
    ('"sensors.seed" = { integers = [0, inf] }', 'random."sensors.seed"',
     "integers = [low, high]: high must be an integer, got inf"),
    ('"setpoints.z" = { uniform = [-1e308, 1e308] }', 'random."setpoints.z"',
     "high - low is beyond the float range"),
]  # fmt: skip


@pytest.mark.parametrize(("entry", "key", "reason"), NAN_AND_INF,
                         ids=["uniform-nan", "uniform-inf", "normal-nan-std", "normal-inf-mean",
                              "integers-inf", "uniform-too-wide"])  # fmt: skip
def test_nan_and_infinities_in_distributions_are_refused_naming_the_key(
    workdir, tmp_path, capsys, entry, key, reason
):
    spec = write_spec(tmp_path, f"[random]\nsamples = 2\n{entry}\n")
    refused(capsys, ["sweep", str(spec)], str(spec), key, reason)


def test_nan_in_a_grid_list_is_refused_naming_its_place(workdir, tmp_path, capsys):
    spec = write_spec(tmp_path, '[grid]\n"vehicle.mass" = [0.6, nan]\n')
    refused(capsys, ["sweep", str(spec)], str(spec), 'grid."vehicle.mass"',
            "value [1] is nan: NaN and infinities are not allowed")  # fmt: skip


COUNTS = [
    ('[grid]\n"vehicle.mass" = { start = 0.5, stop = 1, num = 1000000000000 }\n',
     'grid."vehicle.mass"', f"more than the {sweep_spec.MAX_GRID_VALUES} values an axis may have"),
    ('[grid]\n"vehicle.mass" = { start = 0.5, stop = 1, num = 1e12 }\n',
     'grid."vehicle.mass"', "num must be an integer >= 1, got 1000000000000.0"),
    ('[grid]\n"vehicle.mass" = { start = 0.5, stop = 1, num = 100000 }\n'
     '"vehicle.Ix" = { start = 0.004, stop = 0.005, num = 100000 }\n',
     'grid."vehicle.Ix"', f"10000000000 points up to here, more than the {sweep_spec.MAX_FLIGHTS}"),
    ('[random]\nsamples = 1000000000000\n"vehicle.mass" = { uniform = [0.5, 1] }\n',
     "random.samples", f"more than the {sweep_spec.MAX_FLIGHTS} flights a sweep may have"),
    ('[grid]\n"vehicle.mass" = { start = 0.5, stop = 1, num = 100000 }\n'
     '[random]\nsamples = 100000\n"vehicle.Ix" = { uniform = [0.004, 0.005] }\n',
     "grid", f"10000000000 flights is more than {sweep_spec.MAX_FLIGHTS}"),
    ("chunk_size = 1000000000000\n" + GOOD_SPEC, "chunk_size",
     f"more than the {sweep_spec.MAX_CHUNK_SIZE} allowed"),
]  # fmt: skip


@pytest.mark.parametrize(("body", "key", "reason"), COUNTS,
                         ids=["grid-num-1e12", "grid-num-float", "grid-product", "samples-1e12",
                              "flights", "chunk-size"])  # fmt: skip
def test_counts_over_their_limits_are_refused_naming_the_key(
    workdir, tmp_path, capsys, body, key, reason
):
    spec = write_spec(tmp_path, body)
    refused(capsys, ["sweep", str(spec)], str(spec), key, reason)


def test_the_library_raises_the_loaders_own_errors(tmp_path):
    """The same refusals from the library: ScenarioFileError and SweepSpecError, keys set."""
    path = tmp_path / "tiny.toml"
    path.write_text("[simulation]\ndt = 1e-300\n")
    with pytest.raises(ScenarioFileError) as caught:
        load_scenario(path)
    assert caught.value.key == "simulation.dt" and caught.value.path == str(path)
    spec = write_spec(tmp_path, '[random]\nsamples = 2\n"vehicle.mass" = { uniform = [nan, 1] }\n')
    with pytest.raises(SweepSpecError) as caught:
        load_sweep(spec)
    assert caught.value.key == 'random."vehicle.mass"' and "NaN" in caught.value.reason


def test_the_limits_are_those_the_docs_state():
    # docs/scenarios.md (Rules) and docs/sweeps.md state these numbers.
    assert toml_input.MAX_FILE_BYTES == 1_048_576
    assert toml_input.MAX_NESTING == 32
    assert checks.MAX_SAMPLES == 10**9
    assert schema.MAX_WAYPOINTS == 10_000
    assert schema.MAX_MINIMUM_SNAP_POINTS == 200
    assert sweep_spec.MAX_GRID_VALUES == 10**6
    assert sweep_spec.MAX_FLIGHTS == 10**9
    assert sweep_spec.MAX_CHUNK_SIZE == 2**20
