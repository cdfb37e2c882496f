"""Tests for quadsim.analysis.tracking: position errors against a reference.

References are closed forms: a constant offset, a linear error whose RMS over time is
1/sqrt(3).
"""

import math

import numpy as np
import pytest

from quadsim.analysis.tracking import TrackingMetrics, tracking_errors
from quadsim.control.trajectories import Circle

# --- Tracking metrics ----------------------------------------------------------------


def test_tracking_errors_of_a_constant_offset():
    circle = Circle(1.0, 4.0)
    t = np.linspace(0.0, 8.0, 801)
    table = circle.reference_table(t)
    offset = np.array([0.06, 0.0, -0.08])  # 0.1 m long
    for reference in (table, circle.sample(t)):
        metrics = tracking_errors(t, table[:, :3] + offset, reference)
        assert isinstance(metrics, TrackingMetrics)
        assert metrics.rms == pytest.approx(0.1, rel=1e-12)
        assert metrics.max == pytest.approx(0.1, rel=1e-12)
        assert metrics.final == pytest.approx(0.1, rel=1e-12)
        np.testing.assert_allclose(metrics.rms_axis, np.abs(offset), rtol=1e-12, atol=1e-15)


def test_tracking_errors_rms_is_over_time():
    """e_x(t) = t on [0, 1]: RMS 1/sqrt(3), max 1, also on unevenly spaced samples."""
    t = np.sort(np.concatenate(([0.0, 1.0], np.random.default_rng(1).uniform(0, 1, 4000))))
    reference = np.zeros((t.size, 3))
    flown = np.column_stack((t, np.zeros_like(t), np.zeros_like(t)))
    metrics = tracking_errors(t, flown, reference)
    assert metrics.rms == pytest.approx(1.0 / math.sqrt(3.0), rel=1e-4)
    assert metrics.max == pytest.approx(1.0)
    assert metrics.final == pytest.approx(1.0)
    assert metrics.rms_axis[1] == metrics.rms_axis[2] == 0.0


def test_tracking_errors_refuses_bad_input():
    t = np.linspace(0.0, 1.0, 5)
    good = np.zeros((5, 3))
    with pytest.raises(ValueError, match="position"):
        tracking_errors(t, np.zeros((4, 3)), good)
    with pytest.raises(ValueError, match="reference"):
        tracking_errors(t, good, np.zeros((5, 4)))
    with pytest.raises(ValueError, match="increasing"):
        tracking_errors(t[::-1], good, good)
    with pytest.raises(ValueError, match="reference must be finite"):
        tracking_errors(t, good, np.full((5, 10), np.nan))
