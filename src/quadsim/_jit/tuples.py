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
from numba.core import cgutils
from numba.cpython.mathimpl import is_finite
from numba.extending import intrinsic, lower_builtin, overload, type_callable
from numba.np.arrayobj import load_item, store_item
from numba.np.unsafe.ndarray import to_fixed_tuple

from quadsim._jit.fused import fma
from quadsim._jit.precision import float_kind


def add_scaled(base, scale, step):
    """Return ``base + scale * step`` element by element (tuples of equal length).

    Each element is one fused multiply-add (:func:`quadsim._jit.fused.fma`): one rounding.
    """
    return tuple(fma(scale, s, b) for b, s in zip(base, step, strict=True))


def add_scaled_where(mask, base, scale, step):
    """``base + scale * step`` where ``mask`` is 1, ``base`` where it is 0 (element-wise).

    Written as ``base + mask * (scale * step)`` (one fused multiply-add), exact
    for finite steps, so the compiled version has no branches.
    """
    return tuple(fma(m, scale * s, b) for m, b, s in zip(mask, base, step, strict=True))


def rk4_combination(base, h, k1, k2, k3, k4):
    """The classic Runge-Kutta update ``base + h/6 (k1 + 2 k2 + 2 k3 + k4)`` (fused
    multiply-adds)."""
    return tuple(
        fma(h / 6.0, fma(2.0, d, fma(2.0, c, a)) + e, b)
        for b, a, c, d, e in zip(base, k1, k2, k3, k4, strict=True)
    )


def _unrolled(expression: str, length: int, arguments: str):
    """Compile ``lambda arguments: (expression(i) for i in range(length))`` as a tuple builder."""
    items = ", ".join(expression.format(i=i) for i in range(length))
    namespace: dict = {}
    exec(f"def impl({arguments}):\n    return ({items},)\n", namespace)
    return namespace["impl"]


# --- Compiled: the element-wise operations written straight as LLVM IR -----------------
# Typed and lowered like fused.fma, with the same instructions in the same order as the
# Python bodies above: numba then types one call, not one expression per element, and
# inlines nothing (each unrolled body had cost a compile and an inlining per call site).


def _floats(context, builder, kind, value, precision):
    """The entries of a tuple value of numba type ``kind`` as LLVM floats of numba type
    ``precision`` (float32 or float64)."""
    return [
        context.cast(builder, builder.extract_value(value, i), kind[i], precision)
        for i in range(len(kind))
    ]


def _float_tuple(context, builder, values, precision):
    """An LLVM UniTuple(precision) value of ``values``."""
    out = context.get_constant_undef(types.UniTuple(precision, len(values)))
    for i, value in enumerate(values):
        out = builder.insert_value(out, value, i)
    return out


def _float(context, builder, kind, value, precision):
    return context.cast(builder, value, kind, precision)


def _same_length_tuples(*kinds):
    return all(isinstance(k, types.BaseTuple) for k in kinds) and len({len(k) for k in kinds}) == 1


@type_callable(add_scaled)
def _type_add_scaled(context):
    def typer(base, scale, step):
        if _same_length_tuples(base, step) and isinstance(scale, types.Number):
            return types.UniTuple(float_kind(base, scale, step), len(base))
        return None

    return typer


@lower_builtin(add_scaled, types.BaseTuple, types.Number, types.BaseTuple)
def _lower_add_scaled(context, builder, signature, args):
    base_type, scale_type, step_type = signature.args
    precision = signature.return_type.dtype
    base = _floats(context, builder, base_type, args[0], precision)
    scale = _float(context, builder, scale_type, args[1], precision)
    step = _floats(context, builder, step_type, args[2], precision)
    return _float_tuple(
        context, builder, [builder.fma(scale, s, b) for b, s in zip(base, step, strict=True)],
        precision,
    )  # fmt: skip


@type_callable(add_scaled_where)
def _type_add_scaled_where(context):
    def typer(mask, base, scale, step):
        if _same_length_tuples(mask, base, step) and isinstance(scale, types.Number):
            return types.UniTuple(float_kind(base, scale, step), len(base))
        return None

    return typer


@lower_builtin(add_scaled_where, types.BaseTuple, types.BaseTuple, types.Number, types.BaseTuple)
def _lower_add_scaled_where(context, builder, signature, args):
    mask_type, base_type, scale_type, step_type = signature.args
    precision = signature.return_type.dtype
    mask = _floats(context, builder, mask_type, args[0], precision)
    base = _floats(context, builder, base_type, args[1], precision)
    scale = _float(context, builder, scale_type, args[2], precision)
    step = _floats(context, builder, step_type, args[3], precision)
    return _float_tuple(
        context,
        builder,
        [
            builder.fma(m, builder.fmul(scale, s), b)
            for m, b, s in zip(mask, base, step, strict=True)
        ],
        precision,
    )


@type_callable(rk4_combination)
def _type_rk4_combination(context):
    def typer(base, h, k1, k2, k3, k4):
        if _same_length_tuples(base, k1, k2, k3, k4) and isinstance(h, types.Number):
            return types.UniTuple(float_kind(base, h, k1, k2, k3, k4), len(base))
        return None

    return typer


@lower_builtin(
    rk4_combination, types.BaseTuple, types.Number, types.BaseTuple, types.BaseTuple,
    types.BaseTuple, types.BaseTuple,
)  # fmt: skip
def _lower_rk4_combination(context, builder, signature, args):
    kinds = signature.args
    precision = signature.return_type.dtype
    base, k1, k2, k3, k4 = (
        _floats(context, builder, kinds[i], args[i], precision) for i in (0, 2, 3, 4, 5)
    )  # fmt: skip
    h = _float(context, builder, kinds[1], args[1], precision)
    two = context.get_constant(precision, 2.0)
    sixth = builder.fdiv(h, context.get_constant(precision, 6.0))
    out = []
    for b, a, c, d, e in zip(base, k1, k2, k3, k4, strict=True):
        weighted = builder.fadd(builder.fma(two, d, builder.fma(two, c, a)), e)
        out.append(builder.fma(sixth, weighted, b))
    return _float_tuple(context, builder, out, precision)


def as_float64(values):
    """The tuple ``values`` with every entry a float64 (a float64 tuple unchanged).

    Where float32 data (the environments' float32 states) enters code that computes in
    float64 (their control sample): an explicit widening, not a promotion.
    """
    return tuple(float(v) for v in values)


@type_callable(as_float64)
def _type_as_float64(context):
    def typer(values):
        if isinstance(values, types.BaseTuple):
            return types.UniTuple(types.float64, len(values))
        return None

    return typer


@lower_builtin(as_float64, types.BaseTuple)
def _lower_as_float64(context, builder, signature, args):
    values = _floats(context, builder, signature.args[0], args[0], types.float64)
    return _float_tuple(context, builder, values, types.float64)


def zeros(template, like):
    """A tuple of ``len(template)`` zeros of ``like``'s precision (quadsim._jit.precision)."""
    return (0.0,) * len(template)


@type_callable(zeros)
def _type_zeros(context):
    def typer(template, like):
        if isinstance(template, types.BaseTuple) and isinstance(like, types.Number):
            return types.UniTuple(float_kind(like), len(template))
        return None

    return typer


@lower_builtin(zeros, types.BaseTuple, types.Number)
def _lower_zeros(context, builder, signature, args):
    precision = signature.return_type.dtype
    zero = context.get_constant(precision, 0.0)
    return _float_tuple(context, builder, [zero] * signature.return_type.count, precision)


def as_tuple(array, length):
    """Return the first ``length`` entries of a 1-D array as a tuple of floats.

    In compiled code ``length`` must be a compile-time constant (a module-level
    name imported directly, not an attribute).
    """
    return tuple(array[:length].tolist())


@intrinsic(prefer_literal=True)
def _loaded(typingctx, array, rows, columns):
    """The block ``array[:rows, :columns]`` (``rows`` 0: ``array[:columns]`` of a 1-D
    array) as a tuple, loaded entry by entry in LLVM IR.

    numba's to_fixed_tuple builds its tuple in a loop that LLVM does not unroll
    (6.8 us for the 106 controller constants, per vehicle and call of the stepper),
    and one indexing expression per entry, unrolled in numba's IR, took seconds
    to compile. One load per entry, written here, costs neither.
    """
    if not (
        isinstance(array, types.Array)
        and isinstance(rows, types.IntegerLiteral)
        and isinstance(columns, types.IntegerLiteral)
        and array.ndim == (2 if rows.literal_value else 1)
    ):
        return None
    n_rows, n_columns = rows.literal_value, columns.literal_value
    row_type = types.UniTuple(array.dtype, n_columns)
    result = types.UniTuple(row_type, n_rows) if n_rows else row_type

    def codegen(context, builder, signature, args):
        array_type = signature.args[0]
        view = context.make_array(array_type)(context, builder, args[0])

        def row(i):
            out = context.get_constant_undef(row_type)
            for j in range(n_columns):
                index = [context.get_constant(types.intp, j)]
                if n_rows:
                    index.insert(0, context.get_constant(types.intp, i))
                pointer = cgutils.get_item_pointer(context, builder, array_type, view, index)
                out = builder.insert_value(out, load_item(context, builder, array_type, pointer), j)
            return out

        if not n_rows:
            return row(0)
        out = context.get_constant_undef(result)
        for i in range(n_rows):
            out = builder.insert_value(out, row(i), i)
        return out

    return result(array, rows, columns), codegen


@overload(as_tuple, inline="always", prefer_literal=True)
def _as_tuple_compiled(array, length):
    if isinstance(array, types.Array) and array.ndim == 1:
        if isinstance(length, types.IntegerLiteral):
            return lambda array, length: _loaded(array, 0, length)

        def impl(array, length):
            return to_fixed_tuple(array, length)

        return impl
    return None


def as_rows(array, rows, columns):
    """A 2-D array's first ``rows`` x ``columns`` block as a tuple of row tuples.

    In compiled code ``rows`` and ``columns`` must be compile-time constants.
    """
    return tuple(tuple(array[i, :columns].tolist()) for i in range(rows))


@overload(as_rows, inline="always", prefer_literal=True)
def _as_rows_compiled(array, rows, columns):
    if (
        isinstance(array, types.Array)
        and array.ndim == 2
        and isinstance(rows, types.IntegerLiteral)
        and isinstance(columns, types.IntegerLiteral)
    ):
        return lambda array, rows, columns: _loaded(array, rows, columns)
    return None


def all_finite(values):
    """True if every float of the tuple is finite.

    Compiled as a sum of ``v * 0.0`` (0 for finite v, NaN otherwise), one
    fused multiply-add per value: no branches, so loops over vehicles that
    check their state still vectorise.
    """
    return all(math.isfinite(v) for v in values)


@type_callable(all_finite)
def _type_all_finite(context):
    def typer(values):
        return types.boolean if isinstance(values, types.BaseTuple) else None

    return typer


@lower_builtin(all_finite, types.BaseTuple)
def _lower_all_finite(context, builder, signature, args):
    precision = float_kind(signature.args[0])
    total = context.get_constant(precision, 0.0)
    zero = context.get_constant(precision, 0.0)
    for value in _floats(context, builder, signature.args[0], args[0], precision):
        total = builder.fma(value, zero, total)
    return is_finite(builder, total)


def first_nonfinite(values):
    """Index of the first non-finite float of the tuple, or -1 if all are finite."""
    return next((i for i, v in enumerate(values) if not math.isfinite(v)), -1)


@type_callable(first_nonfinite)
def _type_first_nonfinite(context):
    def typer(values):
        return types.intp if isinstance(values, types.BaseTuple) else None

    return typer


@lower_builtin(first_nonfinite, types.BaseTuple)
def _lower_first_nonfinite(context, builder, signature, args):
    # Nested selects from the last entry back: no loop, no branch.
    index = context.get_constant(types.intp, -1)
    entries = _floats(context, builder, signature.args[0], args[0], float_kind(signature.args[0]))
    for i in reversed(range(len(entries))):
        here = context.get_constant(types.intp, i)
        index = builder.select(is_finite(builder, entries[i]), index, here)
    return index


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


def row(array, v, template):
    """``array[v, i]`` for i < len(template), as a tuple: row v of a 2-D array, read
    without making a view of it (a view costs two atomic reference counts)."""
    return tuple(array[v, i] for i in range(len(template)))


@overload(row, inline="always")
def _row_compiled(array, v, template):
    if isinstance(array, types.Array) and array.ndim == 2 and isinstance(template, types.BaseTuple):
        return _unrolled("array[v, {i}]", len(template), "array, v, template")
    return None


def store_row(array, v, values):
    """Write the tuple ``values`` into row v of a 2-D array (see :func:`row`)."""
    for i, value in enumerate(values):
        array[v, i] = value


@overload(store_row, inline="always")
def _store_row_compiled(array, v, values):
    if isinstance(array, types.Array) and isinstance(values, types.BaseTuple):
        lines = "".join(f"    array[v, {i}] = values[{i}]\n" for i in range(len(values)))
        namespace: dict = {}
        exec(f"def impl(array, v, values):\n{lines}", namespace)
        return namespace["impl"]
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


def strided_lane(array, row, stride, j, template, block):
    """``array[(row + i * stride) * len(block) + j]`` for i < len(template): vehicle j's
    entry in every ``stride``-th row from ``row`` on, as a tuple (see :func:`lane`)."""
    width = len(block)
    return tuple(float(array[(row + i * stride) * width + j]) for i in range(len(template)))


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


# Compiled: the scratch-table accesses written as LLVM IR, like the tuple operations
# above. The batch's block loop reads and writes every lane through these, dozens of
# call sites after inlining; one unrolled indexing expression per entry at each of them
# was most of that loop's compile time.


def _is_lane_access(array, integers, tuples):
    return (
        isinstance(array, types.Array)
        and array.ndim == 1
        and all(isinstance(i, types.Integer) for i in integers)
        and all(isinstance(t, types.BaseTuple) for t in tuples)
    )


def _lane_pointers(context, builder, array_type, array, row, stride, j, count, width):
    """Pointers to ``array[(row + i * stride) * width + j]`` for i < count (``stride`` an
    LLVM integer or None for 1)."""
    view = context.make_array(array_type)(context, builder, array)
    pointers = []
    for i in range(count):
        offset = context.get_constant(types.intp, i)
        if stride is not None:
            offset = builder.mul(offset, stride)
        index = builder.add(
            builder.mul(builder.add(row, offset), context.get_constant(types.intp, width)), j
        )
        pointers.append(cgutils.get_item_pointer(context, builder, array_type, view, [index]))
    return pointers


def _intp(context, builder, kind, value):
    return context.cast(builder, value, kind, types.intp)


@type_callable(lane)
def _type_lane(context):
    def typer(array, row, j, template, block):
        if _is_lane_access(array, (row, j), (template, block)):
            return types.UniTuple(float_kind(array.dtype), len(template))
        return None

    return typer


def _load_lane(context, builder, array_type, array, row, stride, j, count, width):
    """The tuple of :func:`_lane_pointers`' ``count`` entries, as floats of the table's
    precision (float32 for a float32 table, float64 otherwise)."""
    precision = float_kind(array_type.dtype)
    pointers = _lane_pointers(context, builder, array_type, array, row, stride, j, count, width)
    values = [
        context.cast(builder, load_item(context, builder, array_type, p), array_type.dtype,
                     precision)
        for p in pointers
    ]  # fmt: skip
    return _float_tuple(context, builder, values, precision)


@lower_builtin(lane, types.Array, types.Integer, types.Integer, types.BaseTuple, types.BaseTuple)
def _lower_lane(context, builder, signature, args):
    array_type, row_type, j_type, template, block = signature.args
    row, j = _intp(context, builder, row_type, args[1]), _intp(context, builder, j_type, args[2])
    return _load_lane(
        context, builder, array_type, args[0], row, None, j, len(template), len(block)
    )


@type_callable(strided_lane)
def _type_strided_lane(context):
    def typer(array, row, stride, j, template, block):
        if _is_lane_access(array, (row, stride, j), (template, block)):
            return types.UniTuple(float_kind(array.dtype), len(template))
        return None

    return typer


@lower_builtin(
    strided_lane, types.Array, types.Integer, types.Integer, types.Integer, types.BaseTuple,
    types.BaseTuple,
)  # fmt: skip
def _lower_strided_lane(context, builder, signature, args):
    array_type, row_type, stride_type, j_type, template, block = signature.args
    row, j = _intp(context, builder, row_type, args[1]), _intp(context, builder, j_type, args[3])
    stride = _intp(context, builder, stride_type, args[2])
    return _load_lane(
        context, builder, array_type, args[0], row, stride, j, len(template), len(block)
    )


@type_callable(store_lane)
def _type_store_lane(context):
    def typer(array, row, j, values, block):
        if _is_lane_access(array, (row, j), (values, block)):
            return types.none
        return None

    return typer


@lower_builtin(
    store_lane, types.Array, types.Integer, types.Integer, types.BaseTuple, types.BaseTuple
)
def _lower_store_lane(context, builder, signature, args):
    array_type, row_type, j_type, values_type, block = signature.args
    row, j = _intp(context, builder, row_type, args[1]), _intp(context, builder, j_type, args[2])
    pointers = _lane_pointers(
        context, builder, array_type, args[0], row, None, j, len(values_type), len(block)
    )
    for i, pointer in enumerate(pointers):
        value = context.cast(
            builder, builder.extract_value(args[3], i), values_type[i], array_type.dtype
        )
        store_item(context, builder, array_type, value, pointer)
    return context.get_dummy_value()


def head(values, template):
    """The first ``len(template)`` entries of the tuple ``values``."""
    return tuple(values[: len(template)])


@overload(head, inline="always")
def _head_compiled(values, template):
    if isinstance(values, types.BaseTuple) and isinstance(template, types.BaseTuple):
        return _unrolled("values[{i}]", len(template), "values, template")
    return None
