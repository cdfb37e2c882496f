"""Draws from numpy Generators in compiled code, bit for bit the Generators' own.

The environments give every vehicle its own ``numpy.random.Generator`` (Gymnasium's
``np_random``), and a reset draws each new episode's start from it. One Generator call per
vehicle from Python costs microseconds, which a vector env restarting thousands of vehicles
at once paid per vehicle. Here compiled code calls the Generators' own C functions instead:
every numpy BitGenerator exposes its C struct (``bit_generator.ctypes.bit_generator``, the
``bitgen_t`` of numpy/random/bitgen.h, the C interface numpy documents for extending its
generators with numba or Cython):

    struct bitgen { void *state; uint64_t (*next_uint64)(void *);
                    uint32_t (*next_uint32)(void *); double (*next_double)(void *);
                    uint64_t (*next_raw)(void *); };

so a draw through it is the call ``Generator.random`` makes itself (numpy's
``random_standard_uniform_fill`` calls ``next_double``), on the same state, in the same
order. ``Generator.integers(0, 2**63)`` is Lemire's bounded draw of numpy's
``random_bounded_uint64`` for the range 2^63: one ``next_uint64`` multiplied by 2^63, its
high word (``x >> 1``), and a threshold of (2^64 - 2^63) mod 2^63 = 0, so never a second
draw. ``tests/test_bitgen.py`` checks both against the Generators themselves.

The struct's addresses are read from Python (:func:`bitgen_addresses`) just before the
call, from the Generators the caller holds, so that none can be freed or replaced between.
numpy's own methods take the BitGenerator's lock; these do not: one thread at a time.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

#: Fields of numpy's ``bitgen_t`` (pointers, in order; the state is field 0) that are called.
_NEXT_UINT64, _NEXT_DOUBLE = 1, 3


def bitgen_addresses(generators) -> np.ndarray:
    """The addresses of the ``bitgen_t`` structs of ``generators`` (numpy Generators), int64."""
    return np.fromiter((g.bit_generator.ctypes.bit_generator.value for g in generators), np.int64)


def _bitgen_call(result: ir.Type, field: int):
    """Codegen of a call of the function at ``field`` of the struct at an int64 address."""

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        struct = builder.inttoptr(args[0], pointer.as_pointer())
        state = builder.load(struct)  # field 0
        function = ir.FunctionType(result, [pointer])
        slot = builder.bitcast(builder.gep(struct, [ir.Constant(ir.IntType(64), field)]),
                               function.as_pointer().as_pointer())  # fmt: skip
        return builder.call(builder.load(slot), [state])

    return codegen


@intrinsic
def next_double(typingctx, address):
    """The next double in [0, 1) of the BitGenerator whose ``bitgen_t`` is at ``address``."""
    if not isinstance(address, types.Integer):
        return None
    return types.float64(address), _bitgen_call(ir.DoubleType(), _NEXT_DOUBLE)


@intrinsic
def next_uint64(typingctx, address):
    """The next 64 random bits of the BitGenerator whose ``bitgen_t`` is at ``address``."""
    if not isinstance(address, types.Integer):
        return None
    return types.uint64(address), _bitgen_call(ir.IntType(64), _NEXT_UINT64)


@njit(cache=True)
def draw_starts(addresses, uniforms, streams, sensor_streams):
    """Each Generator's draws of a new episode, in the order one row of Python would make
    them: ``uniforms.shape[1]`` of ``random()`` into ``uniforms[i]``, then, where the
    arrays are not empty, ``integers(0, 2**63)`` into ``streams[i]`` and then into
    ``sensor_streams[i]``.

    Parameters
    ----------
    addresses : numpy.ndarray of int64, shape (n,)
        :func:`bitgen_addresses` of the n Generators, held alive by the caller.
    uniforms : numpy.ndarray of float64, shape (n, k)
    streams, sensor_streams : numpy.ndarray of int64, shape (n,) or (0,)
    """
    shift = np.uint64(1)  # integers(0, 2**63): the high 63 bits of one draw
    for i in range(addresses.size):
        address = addresses[i]
        for j in range(uniforms.shape[1]):
            uniforms[i, j] = next_double(address)
        if streams.size:
            streams[i] = np.int64(next_uint64(address) >> shift)
        if sensor_streams.size:
            sensor_streams[i] = np.int64(next_uint64(address) >> shift)
