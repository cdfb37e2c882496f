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

from numba import types
from numba.extending import overload
from numba.np.unsafe.ndarray import to_fixed_tuple


def add_scaled(base, scale, step):
    """Return ``base + scale * step`` element by element (tuples of equal length)."""
    return tuple(b + scale * s for b, s in zip(base, step, strict=True))


def _unrolled(expression: str, length: int, arguments: str):
    """Compile ``lambda arguments: (expression(i) for i in range(length))`` as a tuple builder."""
    items = ", ".join(expression.format(i=i) for i in range(length))
    namespace: dict = {}
    exec(f"def impl({arguments}):\n    return ({items},)\n", namespace)
    return namespace["impl"]


@overload(add_scaled, inline="always")
def _add_scaled_compiled(base, scale, step):
    if isinstance(base, types.UniTuple) and isinstance(step, types.UniTuple):
        if base.count != step.count:
            raise TypeError(f"add_scaled: tuples of length {base.count} and {step.count}")
        return _unrolled("base[{i}] + scale * step[{i}]", base.count, "base, scale, step")
    return None


def as_tuple(array, length):
    """Return the first ``length`` entries of a 1-D array as a tuple of floats.

    In compiled code ``length`` must be a compile-time constant (a module-level
    name imported directly, not an attribute).
    """
    return tuple(float(v) for v in array[:length])


@overload(as_tuple, inline="always")
def _as_tuple_compiled(array, length):
    if isinstance(array, types.Array) and array.ndim == 1:

        def impl(array, length):
            return to_fixed_tuple(array, length)

        return impl
    return None
