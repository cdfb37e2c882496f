"""Fused multiply-add: a * b + c with one rounding, in compiled code and in the interpreter.

Polynomials evaluated by Horner's rule are chains of multiply-adds. Written as
``a * b + c`` each link is two instructions and two roundings; numba does not
fuse them (that would need fast-math, which also licenses changes that are
not exact). :func:`fma` asks LLVM for ``llvm.fma.f64``: one instruction on
every x86-64 processor since 2013, vectorised with the loop around it, and
correctly rounded, so the result is the same on every path and every machine.

Without the JIT (``NUMBA_DISABLE_JIT=1``) the same function computes the
correctly rounded value exactly (``math.fma`` from Python 3.13, rational
arithmetic before), so interpreted and compiled code agree bit for bit.
"""

from __future__ import annotations

import math
from fractions import Fraction

from numba import types
from numba.extending import lower_builtin, type_callable

from quadsim._jit.precision import float_kind


def _exact_fma(a: float, b: float, c: float) -> float:
    """a * b + c rounded once (rational arithmetic, then one correctly rounded conversion)."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c  # infinities and NaN: the IEEE rules give the same result
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    try:
        return float(exact)
    except OverflowError:
        return math.inf if exact > 0 else -math.inf


#: The interpreter's fma: Python's own where it has one (3.13 and later).
_interpreted_fma = getattr(math, "fma", _exact_fma)


def fma(a: float, b: float, c: float) -> float:
    """a * b + c with a single rounding (IEEE 754 fusedMultiplyAdd).

    Parameters
    ----------
    a, b, c : float
        Any floats.

    Returns
    -------
    float
        The exact a * b + c, rounded once to the nearest float.
    """
    return _interpreted_fma(a, b, c)


# Typed and lowered directly (numba's low-level extension API): each call compiles to
# one ``llvm.fma.f64`` in place (``llvm.fma.f32`` when a, b and c are float32:
# quadsim._jit.precision), with no function to inline, which keeps the large batched
# loops quick to compile.
@type_callable(fma)
def _type_fma(context):
    def typer(a, b, c):
        if all(isinstance(t, types.Number) for t in (a, b, c)):
            return float_kind(a, b, c)
        return None

    return typer


@lower_builtin(fma, types.Number, types.Number, types.Number)
def _lower_fma(context, builder, signature, args):
    a, b, c = (
        context.cast(builder, value, kind, signature.return_type)
        for value, kind in zip(args, signature.args, strict=True)
    )
    return builder.fma(a, b, c)
