"""quadsim._jit.resolved: calls that skip numba's typing of arguments seen before."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadsim._jit.resolved import KEPT, ResolvedCall


class Pair(NamedTuple):
    left: np.ndarray
    right: np.ndarray


@njit(cache=False)
def _weighted(pair, scale):
    """sum(left * right) * scale, in the arrays' own types."""
    total = pair.left[0] * pair.right[0]
    for i in range(1, pair.left.size):
        total += pair.left[i] * pair.right[i]
    return total * scale


def _pair(dtype, n=5):
    values = np.arange(1, n + 1, dtype=dtype)
    return Pair(left=values, right=values[::-1].copy())


def test_the_same_objects_go_to_the_machine_code_numba_picked_for_them():
    call = ResolvedCall(_weighted)
    pair, scale = _pair(np.float64), 2.0
    expected = 2.0 * float(np.dot(pair.left, pair.right))  # 2 * 35
    assert call(pair, scale) == expected == 70.0
    assert len(call._known) == 1
    (args, entry), = call._known.values()  # fmt: skip
    assert args[0] is pair and entry is _weighted.get_overload(
        tuple(_weighted.typeof_pyval(a) for a in (pair, scale))
    )
    pair.left[:] = 1.0  # new values, the same objects: the same machine code reads them
    assert call(pair, scale) == 2.0 * float(pair.right.sum()) == 30.0
    assert len(call._known) == 1


def test_other_objects_and_types_are_typed_again():
    call = ResolvedCall(_weighted)
    results = []
    for dtype in (np.float64, np.int64, np.float32, np.int64):
        pair = _pair(dtype)
        results.append((call(pair, 3), type(call(pair, 3))))
    assert [value for value, _ in results] == [105.0, 105, 105.0, 105]
    # float32 times an int64 scale is float64 in numba, the int64 pairs stay integers
    assert [kind for _, kind in results] == [float, int, float, int]
    assert len(call._known) <= KEPT


def test_an_identity_freed_and_taken_by_an_object_of_another_type_is_not_mistaken():
    # The entries hold their arguments, so that an id is not given to another object while
    # its entry lasts: CPython reuses a freed object's memory (and id) for the next one.
    call = ResolvedCall(_weighted)
    for _ in range(50):
        pair = _pair(np.float64, 3)
        assert call(pair, 1.0) == 10.0
        del pair
        other = _pair(np.int64, 4)
        assert call(other, 1.0) == 20.0
        del other
    assert len(call._known) <= KEPT


def test_a_call_numba_converts_for_is_not_kept():
    # Machine code for float64 run on an int32 scale (numba converts it): not an exact
    # match, so it is typed at each call, never kept.
    @njit(cache=False)
    def doubled(x):
        return 2.0 * x

    doubled.compile("float64(float64)")
    doubled.disable_compile()
    call = ResolvedCall(doubled)
    value = np.int32(4)
    assert call(value) == 8.0
    assert call._known == {}
