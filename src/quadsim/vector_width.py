"""Ask LLVM for 512-bit vectors in one compiled function (AVX-512 where the processor has it).

LLVM's x86 back end prefers 256-bit vectors on every AVX-512 processor it
knows (the ``prefer-256-bit`` tuning) because early AVX-512 parts lowered
their clock under 512-bit code. For the batched loops, which do little but
vector arithmetic, twice the vehicles per instruction wins anyway (measured
by ``benchmarks/bench_batch.py``). numba can only change that for the whole
process (``NUMBA_CPU_FEATURES``), which would reach every numba function of
the user's program; :func:`prefer_512_bit_vectors` marks only the function
that calls it, with LLVM's function attribute ``"prefer-vector-width"="512"``.

The attribute changes only how wide the vector instructions are: each lane
does the same IEEE arithmetic in the same order, so results are bit for bit
those of 256-bit or scalar code. On a processor without AVX-512 it does
nothing. Without the JIT (``NUMBA_DISABLE_JIT=1``) the call does nothing.
"""

from __future__ import annotations

from numba import types
from numba.extending import intrinsic, overload

#: LLVM's string attribute, as the IR spells it.
_ATTRIBUTE = '"prefer-vector-width"="512"'


def prefer_512_bit_vectors() -> None:
    """Let LLVM vectorise the calling compiled function with 512-bit registers.

    Call it first in a numba function that is not inlined (``inline="never"``,
    numba's default); it has no run-time cost.
    """


@intrinsic
def _mark_function(typingctx):
    """Add :data:`_ATTRIBUTE` to the LLVM function being compiled."""

    def codegen(context, builder, signature, args):
        # llvmlite's FunctionAttributes accepts only attributes without values;
        # the set underneath holds any string and prints it as written.
        set.add(builder.function.attributes, _ATTRIBUTE)
        return context.get_dummy_value()

    return types.void(), codegen


# Inlined, so that the intrinsic is compiled into the caller's function, not a stub's.
@overload(prefer_512_bit_vectors, inline="always")
def _prefer_512_bit_vectors_compiled():
    def impl():
        _mark_function()

    return impl
