"""A ULog's GPS samples without a 3D fix are no fixes: the import leaves them out.

PX4 logs ``vehicle_gps_position`` from the start, whatever the receiver reports: before
its first 3D fix (``fix_type`` < 3) the latitude, longitude and altitude are the receiver's
guesses, and with no receiver at all (an indoor flight in motion capture) they are
placeholders, latitude and longitude 0 and altitude -17 m, which an import would take for
fixes in the Gulf of Guinea. The committed PX4 simulation's log has 146 samples with no
fix and 14 with a 2D one before its first 3D fix; the expected values here are read from
the log with pyulog directly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from quadsim.logs import ulog
from quadsim.logs.importing import import_log

NEW = Path(__file__).parent / "data" / "ulog" / "sample_px4_events.ulg"


@pytest.fixture(scope="module")
def gps():
    pyulog = pytest.importorskip("pyulog", reason="reading a ULog needs pyulog (the logs extra)")
    log = pyulog.ULog(str(NEW))
    data = log.get_dataset("vehicle_gps_position").data
    fixed = data["fix_type"] >= 3
    return log, data, fixed


def test_only_samples_with_a_3d_fix_are_read(gps):
    log, data, fixed = gps
    assert 0 < fixed.sum() < fixed.size  # the log has samples both ways
    read = ulog.read_ulog(NEW)
    expected = (data["timestamp"][fixed].astype(np.int64) - log.start_timestamp) / 1e6
    for name in ("gps", "gps_velocity"):
        np.testing.assert_array_equal(read.series[name].t, expected)
    np.testing.assert_array_equal(read.series["gps"].values[:, 0], data["latitude_deg"][fixed])


def test_the_origin_is_the_first_3d_fix(gps, tmp_path):
    _, data, fixed = gps
    import_log(NEW, tmp_path)
    origin = json.loads((tmp_path / "run.json").read_text())["gps_origin"]
    first = np.flatnonzero(fixed)[0]
    assert origin == {
        "latitude": float(data["latitude_deg"][first]),
        "longitude": float(data["longitude_deg"][first]),
        "altitude": float(data["altitude_msl_m"][first]),
    }
