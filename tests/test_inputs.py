"""The named bundles of the compiled loops: one declaration, filled by field name."""

import numpy as np

from quadsim.engine.inputs import FlightInputs, vehicle_inputs
from quadsim.sim.batch import BatchInputs
from quadsim.sim.flight_arrays import FlightArrays


def test_vehicle_inputs_cuts_each_field_to_its_own_row():
    # Every field of three vehicles holds values no other field or vehicle holds, so a
    # field swapped with another, or a wrong row, shows as a mismatch.
    shapes = {
        "x0": (16,), "initial_euler": (12,), "options": (9,), "par": (10,), "gains": (8,),
        "phys": (14,), "mixer": (4, 4), "mixer_inv": (4, 4), "ctrl": (30,), "sensors": (2, 12),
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
    assert per_flight <= set(FlightArrays._fields)
    assert per_flight | {"steps"} <= set(BatchInputs.__dataclass_fields__)
