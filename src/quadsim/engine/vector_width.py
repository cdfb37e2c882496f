"""Ask LLVM for 512-bit vectors in one compiled function (AVX-512 where the processor has it).

LLVM's x86 back end prefers 256-bit vectors on every AVX-512 processor it
knows (the ``prefer-256-bit`` tuning) because early AVX-512 parts lowered
their clock under 512-bit code. For the batched loops, which do little but
vector arithmetic, twice the vehicles per instruction wins anyway (measured
by ``benchmarks/bench_batch.py``). numba can only change that for the whole
process (``NUMBA_CPU_FEATURES``), which would reach every numba function of
the user's program; :func:`prefer_512_bit_vectors` marks only the function
that calls it, with LLVM's function attribute ``"prefer-vector-width"="512"``.

It also marks the function ``"stackrealign"``: its prologue then aligns the
stack to 64 bytes, so that the 512-bit registers LLVM spills there each sit
in one cache line. Without it the stack is aligned to 16 bytes only, and
where a thread's stack happened to fall decided how many of the loop's
spills spanned two lines: one thread of the seed-model batch ran at 1.17, 1.20
and 1.37e8 vehicle-steps/s in three processes, and at 1.32, 1.38 and 1.38e8
with the realigned stack.

The attributes change only how wide the vector instructions are and where
spills go: each lane does the same IEEE arithmetic in the same order, so
results are bit for bit those of 256-bit or scalar code. On a processor
without AVX-512 the width hint does nothing. Without the JIT
(``NUMBA_DISABLE_JIT=1``) the call does nothing.

:func:`aligned_empty` gives the vectorised loops' block tables their cache-line
alignment, the other half of the same concern.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic, overload

#: LLVM's string attributes, as the IR spells them.
_ATTRIBUTES = ('"prefer-vector-width"="512"', '"stackrealign"')


def prefer_512_bit_vectors() -> None:
    """Let LLVM vectorise the calling compiled function with 512-bit registers, and
    align its stack frame for them.

    Call it first in a numba function that is not inlined (``inline="never"``,
    numba's default); it has no run-time cost.
    """


@intrinsic
def _mark_function(typingctx):
    """Add :data:`_ATTRIBUTES` to the LLVM function being compiled."""

    def codegen(context, builder, signature, args):
        # llvmlite's FunctionAttributes accepts only attributes without values;
        # the set underneath holds any string and prints it as written.
        for attribute in _ATTRIBUTES:
            set.add(builder.function.attributes, attribute)
        return context.get_dummy_value()

    return types.void(), codegen


# Inlined, so that the intrinsic is compiled into the caller's function, not a stub's.
@overload(prefer_512_bit_vectors, inline="always")
def _prefer_512_bit_vectors_compiled():
    def impl():
        _mark_function()

    return impl


#: Bytes a block's scratch table is aligned to: a cache line, the size of a 512-bit vector.
ALIGNMENT = 64


@njit(cache=True, inline="always")
def aligned_empty(size, dtype):
    """An uninitialised array of ``size`` entries of ``dtype`` (a numpy float type, or an
    array's ``dtype``) that starts on a cache line.

    For the blocks' tables of the vectorised loops (batch_kernel, env_kernel). numba
    aligns what it allocates to 32 bytes only: in a parallel loop, one thread's
    tables began half-way into a cache line, so that each 512-bit load and store of its
    vehicles spanned two lines (and the speed depended on where a run's memory fell).
    """
    buffer = np.empty(size + ALIGNMENT - 1, dtype)  # room for the skip at any itemsize
    per_line = ALIGNMENT // buffer.itemsize
    skip = (-(buffer.ctypes.data // buffer.itemsize)) % per_line
    return buffer[skip : skip + size]


def aligned_zeros(shape: tuple[int, ...], dtype) -> np.ndarray:
    """A C-ordered array of zeros of ``shape`` and ``dtype`` that starts on a cache line
    (:data:`ALIGNMENT`), made in Python: for tables kept between calls whose rows the
    vectorised loops read (``Vehicles.constants`` of env_kernel)."""
    table = aligned_empty.py_func(int(np.prod(shape)), np.dtype(dtype))  # the same skip
    table[:] = 0
    return table.reshape(shape)
