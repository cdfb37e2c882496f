"""Inline a compiled function into its callers in LLVM rather than in numba's IR.

The batched loops must call nothing, or LLVM cannot vectorise their loop over
vehicles, so everything they call is inlined. numba's ``inline="always"`` does
that on its own IR, before typing, and copies the callee's whole IR (twice) at
every call site, after the callee's own calls have been inlined into it. The
plant's derivative is evaluated once per integrator stage, four times for RK4,
and holds hundreds of inlined calls itself: profiled, 116 s of the 125 s that
the quaternion body's RK4 batch took to compile went to numba copying IR.

A function that calls :func:`inline_in_llvm` is instead compiled once, as a
function of its own, and marked with LLVM's ``alwaysinline`` attribute: when
numba links it into a caller, LLVM inlines its optimised code at each call,
and the caller's loop vectorises as before. The arithmetic is the same
either way, so results are bit for bit those of the IR-inlined code
(``tests/test_llvm_inline.py``). Without the JIT the call does nothing.
"""

from __future__ import annotations

from numba import njit, types
from numba.extending import intrinsic, overload


def inline_in_llvm() -> None:
    """Have LLVM inline the calling compiled function into every compiled caller.

    Call it first in a numba function (not ``inline="always"``, which would move
    the mark into the caller); it has no run-time cost.
    """


@intrinsic
def _mark_always_inline(typingctx):
    """Add the ``alwaysinline`` attribute to the LLVM function being compiled."""

    def codegen(context, builder, signature, args):
        builder.function.attributes.add("alwaysinline")
        return context.get_dummy_value()

    return types.void(), codegen


# Inlined, so that the intrinsic is compiled into the caller's function, not a stub's.
@overload(inline_in_llvm, inline="always")
def _inline_in_llvm_compiled():
    def impl():
        _mark_always_inline()

    return impl


def compiled_once(python: bool = False):
    """The numba decorator of a function that starts with :func:`inline_in_llvm`.

    ``error_model="numpy"``: the function cannot raise (a division by zero gives
    inf or NaN, which the loops' finiteness checks report with the sample), so
    once inlined it leaves no exception branch behind, and a loop over vehicles
    around it still vectorises. ``python=False`` (the default) compiles no
    CPython wrapper, whose unboxing of large tuple arguments costs seconds of
    compiling; give True for a function Python or the tests also call.
    """
    return njit(cache=True, error_model="numpy", no_cpython_wrapper=not python)
