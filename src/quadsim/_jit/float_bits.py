"""The bit pattern of a float as an integer, in compiled code and in the interpreter.

:func:`quadsim._jit.trig.sin_cos` rounds x * 2/pi to an integer n by adding
1.5 * 2**52 (after which the float's unit in the last place is 1, so n sits in
its low mantissa bits) and reads n mod 4 from those bits: integer tests
instead of the float arithmetic and compares that take n mod 4 otherwise. A
bit pattern is a reinterpretation, not a conversion, so this is defined for
every float (NaN and infinities included), unlike a float-to-integer
conversion of an out-of-range value.
"""

from __future__ import annotations

import struct

from llvmlite import ir
from numba import types
from numba.extending import lower_builtin, type_callable


def float_bits(x: float) -> int:
    """The IEEE 754 binary64 bit pattern of ``x``, as a signed 64-bit integer.

    Parameters
    ----------
    x : float
        Any float.

    Returns
    -------
    int
        The integer with the same 64 bits (sign bit first). In compiled code, a float32
        gives the int32 of its own 32 bits.
    """
    return struct.unpack("<q", struct.pack("<d", x))[0]


# Typed and lowered directly, like quadsim._jit.fused.fma: one bitcast in place, which costs
# no instruction (the vector register is read as integers).
@type_callable(float_bits)
def _type_float_bits(context):
    def typer(x):
        # A float32's own 32 bits (the float32 sine of quadsim._jit.trig), else binary64's.
        if x == types.float32:
            return types.int32
        return types.int64 if isinstance(x, types.Float) else None

    return typer


@lower_builtin(float_bits, types.Float)
def _lower_float_bits(context, builder, signature, args):
    (x,) = args
    if signature.return_type == types.int32:
        return builder.bitcast(x, ir.IntType(32))
    value = context.cast(builder, x, signature.args[0], types.float64)
    return builder.bitcast(value, ir.IntType(64))


def bits_float(n: int) -> float:
    """The float64 whose IEEE 754 binary64 bit pattern is the signed 64-bit integer ``n``:
    the inverse of :func:`float_bits` (:func:`quadsim._jit.exponential.exp` builds its power
    of two so, from integer arithmetic that AVX2 vectorises).

    Parameters
    ----------
    n : int
        A signed 64-bit integer (in the interpreter, reduced to 64 bits first).

    Returns
    -------
    float
        The float with the same 64 bits.
    """
    return struct.unpack("<d", struct.pack("<q", (n + 2**63) % 2**64 - 2**63))[0]


@type_callable(bits_float)
def _type_bits_float(context):
    def typer(n):
        return types.float64 if isinstance(n, types.Integer) else None

    return typer


@lower_builtin(bits_float, types.Integer)
def _lower_bits_float(context, builder, signature, args):
    (n,) = args
    value = context.cast(builder, n, signature.args[0], types.int64)
    return builder.bitcast(value, ir.DoubleType())
