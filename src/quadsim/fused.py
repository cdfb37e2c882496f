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
from numba.extending import intrinsic, overload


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


@intrinsic
def _llvm_fma(typingctx, a, b, c):
    """``llvm.fma.f64`` on three float64 values."""
    signature = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, sig, args):
        return builder.fma(*args)

    return signature, codegen


@overload(fma, inline="always")
def _fma_compiled(a, b, c):
    def impl(a, b, c):
        return _llvm_fma(float(a), float(b), float(c))

    return impl
