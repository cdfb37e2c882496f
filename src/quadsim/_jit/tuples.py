"""Element-wise arithmetic on fixed-length float tuples for compiled code.

The equations are pure functions of tuples of floats (state, inputs,
parameters) rather than of arrays: compiled callers then keep every value in
registers, with no array views and no reference counting inside the time loop,
and the same functions can later serve a GPU backend, whose device functions
work on scalars. numba has no element-wise operators for tuples, so the few
needed are provided here, each specialised to the tuple's length at compile
time. Their plain-Python bodies are what runs with ``NUMBA_DISABLE_JIT=1``.
"""

from __future__ import annotations

import math

from numba import types
from numba.extending import overload
from numba.np.unsafe.ndarray import to_fixed_tuple

from quadsim._jit.fused import fma


def add_scaled(base, scale, step):
    """Return ``base + scale * step`` element by element (tuples of equal length).

    Each element is one fused multiply-add (:func:`quadsim._jit.fused.fma`): one rounding.
    """
    return tuple(fma(scale, s, b) for b, s in zip(base, step, strict=True))


def _unrolled(expression: str, length: int, arguments: str):
    """Compile ``lambda arguments: (expression(i) for i in range(length))`` as a tuple builder."""
    items = ", ".join(expression.format(i=i) for i in range(length))
    namespace: dict = {"fma": fma}
    exec(f"def impl({arguments}):\n    return ({items},)\n", namespace)
    return namespace["impl"]


@overload(add_scaled, inline="always")
def _add_scaled_compiled(base, scale, step):
    if isinstance(base, types.UniTuple) and isinstance(step, types.UniTuple):
        if base.count != step.count:
            raise TypeError(f"add_scaled: tuples of length {base.count} and {step.count}")
        return _unrolled("fma(scale, step[{i}], base[{i}])", base.count, "base, scale, step")
    return None


def add_scaled_where(mask, base, scale, step):
    """``base + scale * step`` where ``mask`` is 1, ``base`` where it is 0 (element-wise).

    Written as ``base + mask * (scale * step)`` (one fused multiply-add), exact
    for finite steps, so the compiled version has no branches.
    """
    return tuple(fma(m, scale * s, b) for m, b, s in zip(mask, base, step, strict=True))


@overload(add_scaled_where, inline="always")
def _add_scaled_where_compiled(mask, base, scale, step):
    if isinstance(base, types.UniTuple) and isinstance(step, types.UniTuple):
        length = base.count
        if step.count != length or len(mask) != length:
            raise TypeError("add_scaled_where: tuples of different lengths")
        return _unrolled(
            "fma(mask[{i}], scale * step[{i}], base[{i}])",
            length,
            "mask, base, scale, step",
        )
    return None


def rk4_combination(base, h, k1, k2, k3, k4):
    """The classic Runge-Kutta update ``base + h/6 (k1 + 2 k2 + 2 k3 + k4)`` (fused
    multiply-adds)."""
    return tuple(
        fma(h / 6.0, fma(2.0, d, fma(2.0, c, a)) + e, b)
        for b, a, c, d, e in zip(base, k1, k2, k3, k4, strict=True)
    )


@overload(rk4_combination, inline="always")
def _rk4_combination_compiled(base, h, k1, k2, k3, k4):
    if isinstance(base, types.UniTuple):
        return _unrolled(
            "fma(h / 6.0, fma(2.0, k3[{i}], fma(2.0, k2[{i}], k1[{i}])) + k4[{i}], base[{i}])",
            base.count,
            "base, h, k1, k2, k3, k4",
        )
    return None


def as_tuple(array, length):
    """Return the first ``length`` entries of a 1-D array as a tuple of floats.

    In compiled code ``length`` must be a compile-time constant (a module-level
    name imported directly, not an attribute).
    """
    return tuple(array[:length].tolist())


@overload(as_tuple, inline="always", prefer_literal=True)
def _as_tuple_compiled(array, length):
    if isinstance(array, types.Array) and array.ndim == 1:
        if isinstance(length, types.IntegerLiteral):
            # One load per entry. numba's to_fixed_tuple rebuilds the tuple at every
            # entry: 6.8 us for the 106 controller constants, paid per vehicle and call
            # by the stepper (benchmarks/bench_step.py).
            return _unrolled("array[{i}]", length.literal_value, "array, length")

        def impl(array, length):
            return to_fixed_tuple(array, length)

        return impl
    return None


def as_rows(array, rows, columns):
    """A 2-D array's first ``rows`` x ``columns`` block as a tuple of row tuples.

    In compiled code ``rows`` and ``columns`` must be compile-time constants.
    """
    return tuple(tuple(array[i, :columns].tolist()) for i in range(rows))


@overload(as_rows, inline="always")
def _as_rows_compiled(array, rows, columns):
    if (
        isinstance(array, types.Array)
        and array.ndim == 2
        and isinstance(rows, types.IntegerLiteral)
    ):
        count = rows.literal_value
        items = ", ".join(f"to_fixed_tuple(array[{i}], columns)" for i in range(count))
        namespace = {"to_fixed_tuple": to_fixed_tuple}
        exec(f"def impl(array, rows, columns):\n    return ({items},)\n", namespace)
        return namespace["impl"]
    return None


def all_finite(values):
    """True if every float of the tuple is finite.

    Compiled as a sum of ``v * 0.0`` (0 for finite v, NaN otherwise), one
    fused multiply-add per value: no branches, so loops over vehicles that
    check their state still vectorise.
    """
    return all(math.isfinite(v) for v in values)


@overload(all_finite, inline="always")
def _all_finite_compiled(values):
    if isinstance(values, types.UniTuple):
        total = "0.0"
        for i in range(values.count):
            total = f"fma(values[{i}], 0.0, {total})"
        namespace = {"math": math, "fma": fma}
        exec(f"def impl(values):\n    return math.isfinite({total})\n", namespace)
        return namespace["impl"]
    return None


def first_nonfinite(values):
    """Index of the first non-finite float of the tuple, or -1 if all are finite."""
    return next((i for i, v in enumerate(values) if not math.isfinite(v)), -1)


@overload(first_nonfinite, inline="always")
def _first_nonfinite_compiled(values):
    if isinstance(values, types.UniTuple):
        # Nested selects from the last entry back: no loop, no indexing at run time.
        expression = "-1"
        for i in reversed(range(values.count)):
            expression = f"({i} if not math.isfinite(values[{i}]) else {expression})"
        namespace = {"math": math}
        exec(f"def impl(values):\n    return {expression}\n", namespace)
        return namespace["impl"]
    return None


def column(array, start, j, template):
    """``array[start + i, j]`` for i < len(template), as a tuple of floats.

    A column of a structure-of-arrays table (quantities on rows, vehicles
    along columns); ``template`` is any tuple of the wanted length, whose type
    fixes the length at compile time.
    """
    return tuple(float(array[start + i, j]) for i in range(len(template)))


@overload(column, inline="always")
def _column_compiled(array, start, j, template):
    if isinstance(array, types.Array) and isinstance(template, types.BaseTuple):
        return _unrolled("array[start + {i}, j]", len(template), "array, start, j, template")
    return None


def store_column(array, start, j, values):
    """Write the tuple ``values`` into ``array[start:start + len(values), j]``."""
    for i, v in enumerate(values):
        array[start + i, j] = v


@overload(store_column, inline="always")
def _store_column_compiled(array, start, j, values):
    if isinstance(array, types.Array) and isinstance(values, types.BaseTuple):
        lines = "".join(f"    array[start + {i}, j] = values[{i}]\n" for i in range(len(values)))
        namespace: dict = {}
        exec(f"def impl(array, start, j, values):\n{lines}", namespace)
        return namespace["impl"]
    return None


def lane(array, row, j, template, block):
    """``array[(row + i) * len(block) + j]`` for i < len(template), as a tuple of floats.

    ``array`` is a flat structure-of-arrays scratch table of ``len(block)``
    vehicles per row. ``block`` is a tuple whose length is the block size: a
    compile-time constant, which lets LLVM prove that rows never overlap and
    vectorise a loop over j.
    """
    width = len(block)
    return tuple(float(array[(row + i) * width + j]) for i in range(len(template)))


@overload(lane, inline="always")
def _lane_compiled(array, row, j, template, block):
    if isinstance(array, types.Array) and isinstance(block, types.BaseTuple):
        width = len(block)
        return _unrolled(
            f"array[(row + {{i}}) * {width} + j]", len(template), "array, row, j, template, block"
        )
    return None


def strided_lane(array, row, stride, j, template, block):
    """``array[(row + i * stride) * len(block) + j]`` for i < len(template): vehicle j's
    entry in every ``stride``-th row from ``row`` on, as a tuple (see :func:`lane`)."""
    width = len(block)
    return tuple(float(array[(row + i * stride) * width + j]) for i in range(len(template)))


@overload(strided_lane, inline="always")
def _strided_lane_compiled(array, row, stride, j, template, block):
    if isinstance(array, types.Array) and isinstance(block, types.BaseTuple):
        width = len(block)
        return _unrolled(
            f"array[(row + {{i}} * stride) * {width} + j]", len(template),
            "array, row, stride, j, template, block",
        )  # fmt: skip
    return None


def total(values):
    """The sum of a tuple of floats, left to right (0.0 for an empty one)."""
    result = values[0] if values else 0.0
    for v in values[1:]:
        result += v
    return result


@overload(total, inline="always")
def _total_compiled(values):
    if isinstance(values, types.BaseTuple):
        terms = " + ".join(f"values[{i}]" for i in range(len(values))) or "0.0"
        namespace: dict = {}
        exec(f"def impl(values):\n    return {terms}\n", namespace)
        return namespace["impl"]
    return None


def store_lane(array, row, j, values, block):
    """Write ``values`` into rows ``row``, ``row + 1``, ... of vehicle j (see :func:`lane`)."""
    width = len(block)
    for i, v in enumerate(values):
        array[(row + i) * width + j] = v


@overload(store_lane, inline="always")
def _store_lane_compiled(array, row, j, values, block):
    if isinstance(array, types.Array) and isinstance(block, types.BaseTuple):
        width = len(block)
        lines = "".join(
            f"    array[(row + {i}) * {width} + j] = values[{i}]\n" for i in range(len(values))
        )
        namespace: dict = {}
        exec(f"def impl(array, row, j, values, block):\n{lines}", namespace)
        return namespace["impl"]
    return None


def head(values, template):
    """The first ``len(template)`` entries of the tuple ``values``."""
    return tuple(values[: len(template)])


@overload(head, inline="always")
def _head_compiled(values, template):
    if isinstance(values, types.BaseTuple) and isinstance(template, types.BaseTuple):
        return _unrolled("values[{i}]", len(template), "values, template")
    return None
