"""Parameters reach the kernel at the indices the kernel reads."""

from __future__ import annotations

from dataclasses import fields
from fractions import Fraction

import numpy as np
import pytest

from quadsim import PDGains, VehicleParams, preset
from quadsim._jit import layout
from quadsim._util.validation import require_float, require_floats


def test_vehicle_array_layout():
    vehicle = preset("script").vehicle
    packed = vehicle.to_array()
    assert sorted(layout.PARAM_FIELDS) == sorted(f.name for f in fields(VehicleParams))
    assert packed[layout.PAR_MASS] == 0.65
    assert packed[layout.PAR_ARM] == 0.23
    assert packed[layout.PAR_B] == 3.13e-5
    assert packed[layout.PAR_D] == 7.5e-7
    assert packed[layout.PAR_IX] == packed[layout.PAR_IY] == 7.5e-3
    assert packed[layout.PAR_IZ] == 1.3e-2
    assert packed[layout.PAR_G] == 9.81
    # The reciprocals the equations of motion multiply by.
    assert packed.size == layout.N_PARAM
    assert packed[layout.PAR_INV_MASS] * 0.65 == pytest.approx(1.0, rel=1e-16)
    assert packed[layout.PAR_INV_IX] == packed[layout.PAR_INV_IY] == 1.0 / 7.5e-3
    assert packed[layout.PAR_INV_IZ] == 1.0 / 1.3e-2


def test_gain_array_layout():
    gains = preset("report").gains
    packed = gains.to_array()
    assert sorted(layout.GAIN_FIELDS) == sorted(f.name for f in fields(PDGains))
    expected = {
        layout.KP_Z: 1.8, layout.KP_PHI: 0.4, layout.KP_THETA: 0.6, layout.KP_PSI: 0.3,
        layout.KD_Z: 2.0, layout.KD_PHI: 0.2, layout.KD_THETA: 0.2, layout.KD_PSI: 0.2,
    }  # fmt: skip
    for index, value in expected.items():
        assert packed[index] == value


def test_presets_differ_only_where_the_script_differs():
    script, report = preset("script"), preset("report")
    assert script.gains == report.gains
    assert script.vehicle.Iz == 1.3e-2 and report.vehicle.Iz == 7.5e-3
    assert script.thrust_law.value == "acceleration" and report.thrust_law.value == "force"


def test_parameters_are_immutable():
    vehicle = preset("script").vehicle
    with pytest.raises(AttributeError):
        vehicle.mass = 1.0


def test_gains_refuse_negative_values():
    values = dict(zip(layout.GAIN_FIELDS, preset("script").gains.to_array(), strict=True))
    with pytest.raises(ValueError, match=r"PDGains\.kd_psi"):
        PDGains(**{**values, "kd_psi": -0.1})


@pytest.mark.parametrize(
    ("value", "kwargs", "match"),
    [
        ("1", {}, "must be a number"),
        (True, {}, "must be a number"),
        (float("inf"), {}, "must be finite"),
        (0.0, {"positive": True}, "must be positive"),
        (-1e-9, {"nonnegative": True}, "must be non-negative"),
    ],
)
def test_require_float_names_the_key(value, kwargs, match):
    with pytest.raises(ValueError, match=f"^key {match}"):
        require_float("key", value, **kwargs)


def test_require_float_takes_any_real_number_but_a_boolean():
    # The fast path for float and int must not narrow what is accepted.
    for value in (2.5, 3, np.float64(2.5), np.int64(3), np.float32(0.5), Fraction(1, 4)):
        number = require_float("key", value)
        assert type(number) is float and number == float(value)
    for value in (True, np.bool_(True), "1", None):
        with pytest.raises(ValueError, match=r"^key must be a number"):
            require_float("key", value)
    assert require_floats("pair", np.array([1.0, 2.0]), ("a", "b")) == (1.0, 2.0)
    assert require_floats("pair", [np.float64(1.0), 2], ("a", "b")) == (1.0, 2.0)
    with pytest.raises(ValueError, match=r"pair.a must be a number"):
        require_floats("pair", [False, 2.0], ("a", "b"))


def test_require_floats_names_the_entry():
    assert require_floats("pair", (1, 2.5), ("a", "b")) == (1.0, 2.5)
    with pytest.raises(ValueError, match=r"pair.b must be finite"):
        require_floats("pair", (1.0, float("nan")), ("a", "b"))
    with pytest.raises(ValueError, match=r"pair must have 2 entries \(a, b\), got 3"):
        require_floats("pair", (1.0, 2.0, 3.0), ("a", "b"))
