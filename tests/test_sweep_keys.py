"""The sweep spec's own keys are declared once (``quadsim.sweep.data.SWEEP_SPEC``): the reader,
the doc tables and the key lists come from that declaration.

A key added to the declaration is read (its range refused naming it) and documented without
another edit; the declared values reach the checked spec. Nothing here flies: ``load_sweep``
checks flights with the scenario loader, which compiles nothing.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib

import pytest

from quadsim._util.declare import Key
from quadsim.cli import main
from quadsim.io import doc_tables
from quadsim.sweep import data
from quadsim.sweep.spec import SweepSpecError, load_sweep
from sweep_helpers import write_spec

GOOD = '[grid]\n"vehicle.mass" = [0.6, 0.7]\n'


def _with_root_key(key: Key):
    """The declaration with ``key`` added to the root, as one edit of data.py would."""
    return dataclasses.replace(data.SWEEP_SPEC, entries=(*data.SWEEP_SPEC.entries, key))


def test_a_key_added_to_the_declaration_reaches_the_reader_and_the_docs(tmp_path, monkeypatch):
    spec = write_spec(tmp_path, "retries = 9\n" + GOOD)
    with pytest.raises(SweepSpecError) as caught:
        load_sweep(spec)
    assert caught.value.key == "retries" and "unknown key in [root]" in caught.value.reason

    retries = Key("retries", "integer", "attempts per chunk", default=1, low=1, high=3)
    declared = _with_root_key(retries)
    monkeypatch.setattr(data, "SWEEP_SPEC", declared)
    with pytest.raises(SweepSpecError) as caught:
        load_sweep(spec)
    assert caught.value.key == "retries"
    assert caught.value.reason == "9 is more than the 3 allowed"
    assert load_sweep(write_spec(tmp_path, "retries = 2\n" + GOOD)).n_flights == 2

    row = "| `retries` | integer in [1, 3] |  | 1 | attempts per chunk |"
    assert row in doc_tables.markdown_table("root", declared)
    assert row not in doc_tables.markdown_table("root", data.DOC_TABLES["root"])


def test_the_key_lists_are_the_declarations():
    assert data.SWEEP_SPEC.names == data.SPEC_KEYS
    assert data.SPEC_KEYS == ("name", "description", "scenario", "chunk_size", "precision",
                              "grid", "random", "plots")  # fmt: skip
    assert data.PLOT_KEYS == ("figures", "heatmap")
    assert data.RANDOM_SETTINGS == ("samples", "seed")
    assert data.LINSPACE_KEYS == ("start", "stop", "num")
    assert data.DISTRIBUTIONS == ("uniform", "normal", "integers")
    assert (*data.DISTRIBUTIONS, "relative") == data.RANDOM_PARAMETER_KEYS
    chunk_size = data.SWEEP_SPEC["chunk_size"]
    assert (chunk_size.default, chunk_size.high) == (data.DEFAULT_CHUNK_SIZE, data.MAX_CHUNK_SIZE)
    assert data.SWEEP_SPEC["scenario"].required and data.RANDOM["samples"].required
    # [grid] and [random] take parameter paths besides their declared keys.
    assert data.GRID.open and data.RANDOM.open and not data.PLOTS.open


def test_the_declared_values_reach_the_spec(tmp_path):
    spec = load_sweep(write_spec(tmp_path, GOOD))
    assert (spec.chunk_size, spec.figures, spec.heatmap) == (data.DEFAULT_CHUNK_SIZE, True, None)
    assert (spec.samples, spec.seed, spec.description, spec.name) == (1, 0, "", "spec")
    body = ('name = "n"\ndescription = "d"\nchunk_size = 3\n[plots]\nfigures = false\n'
            'heatmap = "altitude_overshoot"\n[random]\nsamples = 2\nseed = 5\n'
            '"vehicle.Ix" = { uniform = [-0.1, 0.1], relative = true }\n' + GOOD)  # fmt: skip
    spec = load_sweep(write_spec(tmp_path, body))
    assert (spec.name, spec.description, spec.chunk_size) == ("n", "d", 3)
    assert (spec.figures, spec.heatmap) == (False, "altitude_overshoot")
    assert (spec.samples, spec.seed, spec.n_flights) == (2, 5, 4)


@pytest.mark.parametrize(
    ("body", "key", "reason"),
    [
        ("[plots]\nfigures = 1\n", "plots.figures", "must be true or false, got 1"),
        ('[plots]\nheatmap = "altitude_overshot"\n', "plots.heatmap",
         "did you mean 'altitude_overshoot'?"),
        ("[plots]\nfigure = true\n", "plots.figure", "unknown key in [plots]; did you mean"),
        ('description = 1\n', "description", "must be a string, got 1"),
        ("[random]\nseed = 1\n", "random.samples", "missing (required)"),
        ("chunk_size = 2097152\n", "chunk_size", "2097152 is more than the 1048576 allowed"),
    ],
    ids=["figures", "heatmap", "plots-key", "description", "samples-missing", "chunk-size"],
)  # fmt: skip
def test_the_declared_keys_are_checked_naming_them(tmp_path, body, key, reason):
    with pytest.raises(SweepSpecError) as caught:
        load_sweep(write_spec(tmp_path, body + GOOD))
    assert caught.value.key == key and reason in caught.value.reason, caught.value


def test_quadsim_schema_sweep_is_the_declarations_json_schema_and_doc_tables(capsys):
    from test_schema import ROOT, violations

    assert main(["schema", "--sweep"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["title"] == "quadsim sweep spec"
    assert document["properties"]["chunk_size"]["maximum"] == data.MAX_CHUNK_SIZE
    assert document["properties"]["random"]["required"] == ["samples"]
    # [grid] and [random] are open (parameter paths); the root and [plots] are not.
    assert "additionalProperties" not in document["properties"]["grid"]
    assert document["properties"]["plots"]["additionalProperties"] is False
    for path in sorted((ROOT / "sweeps").glob("*.toml")):
        assert violations(tomllib.loads(path.read_text()), document) == [], path
    refused = violations({"scenario": "a.toml", "chunk_size": 0, "plot": {}}, document)
    assert refused == [".chunk_size: 0 breaks exclusiveMinimum 0", ".plot: unknown key"]

    assert main(["schema", "--sweep", "--markdown"]) == 0
    assert capsys.readouterr().out == doc_tables.markdown(data.DOC_TABLES) + "\n"
