"""The named bundles of the compiled loops: one declaration, filled by field name."""

import dataclasses
import re
from pathlib import Path

import numpy as np

import quadsim
from quadsim.engine.inputs import PER_FLIGHT, FlightInputs, flight_record, vehicle_inputs
from quadsim.physics.params import preset
from quadsim.sim.batch import BatchInputs
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sim.options import ModelOptions
from quadsim.sim.scenario import StepScenario


def test_vehicle_inputs_cuts_each_field_to_its_own_row():
    # Every field of three vehicles holds values no other field or vehicle holds, so a
    # field swapped with another, or a wrong row, shows as a mismatch.
    shapes = {
        "x0": (16,), "initial_euler": (12,), "options": (9,), "par": (10,), "gains": (8,),
        "phys": (14,), "mixer": (4, 4), "mixer_inv": (4, 4), "ctrl": (30,), "sensors": (2, 12),
        "sensor_block": (20,), "estimator_block": (7,),
        "step": (4,),
    }  # fmt: skip
    assert set(shapes) == set(FlightInputs._fields)
    stacked = {}
    for offset, name in enumerate(FlightInputs._fields):
        values = 1000.0 * offset + np.arange(3 * np.prod(shapes[name])).reshape(3, *shapes[name])
        stacked[name] = values.astype(np.int64) if name == "options" else values
    inputs = FlightInputs(**stacked)
    for v in range(3):
        row = vehicle_inputs(inputs, v)
        assert row._fields == FlightInputs._fields
        for name in FlightInputs._fields:
            np.testing.assert_array_equal(getattr(row, name), stacked[name][v], err_msg=name)


def test_single_and_batched_flights_fill_the_bundle_from_fields_of_the_same_names():
    # One declaration: the per-flight record and the batch's stacked arrays carry every
    # field of FlightInputs under its name (the batch's step table is ``steps``).
    per_flight = set(FlightInputs._fields) - {"step"}
    # A flight's arrays keep them in one record (FlightArrays.row), read by name.
    arrays = flight_arrays(preset("script"), StepScenario.seed(), ModelOptions())
    assert per_flight <= set(arrays.row.dtype.names)
    for name in per_flight:
        assert getattr(arrays, name) is not None
    assert per_flight | {"steps"} <= set(BatchInputs.__dataclass_fields__)


def test_the_batched_bundle_has_the_single_bundles_fields_by_construction():
    # BatchInputs and a flight's record are made from PER_FLIGHT, not from lists of their own.
    assert {f.name for f in dataclasses.fields(BatchInputs)} == {
        *PER_FLIGHT,
        "first",
        "n",
        "k0",
        "steps",
    }
    values = {name: np.zeros((2, 3)) for name in PER_FLIGHT}
    assert flight_record(values).dtype.names == PER_FLIGHT


def test_no_module_lists_the_per_flight_fields_again():
    # A module that declares or passes most of the per-flight fields by name (``par:`` as a
    # field, ``par=`` as a keyword) keeps a second list, which a new field would miss.
    # engine/inputs.py declares them once: each name once, as a field of FlightInputs.
    # (The compiled loops' own FlightSetup, of tuples, is another bundle: engine/kernels.py.)
    package = Path(quadsim.__file__).parent
    listed = {}
    for path in [package / "engine" / "inputs.py", *(package / "sim").glob("*.py")]:
        text = path.read_text()
        names = {
            name: len(re.findall(rf"^\s+{name}:|\b{name}=(?!=)", text, flags=re.MULTILINE))
            for name in PER_FLIGHT
        }
        if sum(count > 0 for count in names.values()) > len(PER_FLIGHT) // 2:
            listed[path.relative_to(package).as_posix()] = names
    assert list(listed) == ["engine/inputs.py"]
    assert set(listed["engine/inputs.py"].values()) == {1}
