"""The tuple helpers of compiled code against their plain-Python bodies."""

import numpy as np
from numba import njit

from quadsim._jit.tuples import lane, strided_lane, total

_BLOCK = (0,) * 4  # four vehicles per row
_THREE = (0.0,) * 3


@njit(cache=True)
def _compiled_lanes(table, j):
    return lane(table, 1, j, _THREE, _BLOCK), strided_lane(table, 1, 2, j, _THREE, _BLOCK)


@njit(cache=True)
def _compiled_totals(values):
    return total(values), total((values[0],)), total(())


def test_strided_lane_reads_every_stride_th_row_of_one_vehicle():
    table = np.arange(8.0 * len(_BLOCK))  # entry (row, j) holds 4 row + j
    for j in range(len(_BLOCK)):
        rows, strided = _compiled_lanes(table, j)
        assert rows == (4.0 + j, 8.0 + j, 12.0 + j)
        assert strided == (4.0 + j, 12.0 + j, 20.0 + j)
        # The plain-Python body (what NUMBA_DISABLE_JIT=1 runs) reads the same entries.
        assert strided_lane(table, 1, 2, j, _THREE, _BLOCK) == strided


def test_total_adds_left_to_right():
    # Left to right, 1e16 + 1 + 1 rounds twice to 1e16; pairing the ones first would not.
    values = (1e16, 1.0, 1.0, -1e16)
    assert _compiled_totals(values) == (0.0, 1e16, 0.0)
    assert total(values) == 0.0
    assert total(()) == 0.0
