"""One body of compiled code for float64 and float32: constants in the precision of the data.

numba types every float constant as float64 and promotes float32 arithmetic with one to
float64, so a plant step written with ``0.5 * x`` computes in float64 whatever ``x`` is.
The functions that serve both precisions (the plant's, :mod:`quadsim.engine.plant` and
what it calls) therefore write each constant as ``real(0.5, x)``: 0.5 in ``x``'s float
type, folded to a constant by LLVM. For float64 data it is the constant itself, so the
float64 code and its numbers are what they were, bit for bit; for float32 data the whole
computation stays in float32, which doubles the vehicles per vector instruction of the
vectorised loops (tests/test_precision.py checks the float32 loop's machine code holds no
float64 arithmetic).

The rule of the compiled helpers that combine floats (:func:`quadsim._jit.fused.fma`, the
tuple operations of :mod:`quadsim._jit.tuples`): float32 when every float they are given is
float32, float64 otherwise (integers do not count). Without the JIT everything is float64.
"""

from __future__ import annotations

from numba import types
from numba.extending import lower_builtin, type_callable


def float_kind(*kinds) -> types.Float:
    """The float type of a compiled result combining values of numba types ``kinds``.

    float32 when every float among ``kinds`` (and among the entries of tuples) is float32
    and there is at least one, float64 otherwise.
    """
    floats = []
    for kind in kinds:
        entries = kind.types if isinstance(kind, types.BaseTuple) else (kind,)
        for entry in entries:
            if isinstance(entry, types.BaseTuple):
                floats.append(float_kind(entry))
            elif isinstance(entry, types.Float):
                floats.append(entry)
    if floats and all(entry == types.float32 for entry in floats):
        return types.float32
    return types.float64


def real(value: float, like: float) -> float:
    """``value`` as a float of ``like``'s precision (float32 or float64).

    Parameters
    ----------
    value : float
        A constant, or any real number.
    like : float
        A value of the precision wanted: a float32 gives float32, anything else float64.

    Returns
    -------
    float
        ``value`` rounded to that precision (in the interpreter, a Python float).
    """
    return float(value)


@type_callable(real)
def _type_real(context):
    def typer(value, like):
        if isinstance(value, types.Number) and isinstance(like, types.Number):
            return float_kind(like)
        return None

    return typer


@lower_builtin(real, types.Number, types.Number)
def _lower_real(context, builder, signature, args):
    return context.cast(builder, args[0], signature.args[0], signature.return_type)
