"""Counter-based random numbers for compiled loops.

A draw is a pure function of ``(seed, stream, counter)``: no generator object,
no hidden state, no dependence on the order of calls. A batched or GPU kernel
can therefore give every vehicle its own key and reproduce the n-th draw of any
stream without generating the n - 1 before it, and a run gives the same numbers
however its loop is split or parallelised.

The bits come from SplitMix64 (Steele, Lea and Flood, "Fast splittable
pseudorandom number generators", OOPSLA 2014; the constants of Vigna's
reference ``splitmix64.c``): its n-th output for a state ``s`` is
``splitmix64(s + (n + 1) * GOLDEN)``, a closed form in n, which is what makes
it counter-based. :func:`uniform` is exactly that sequence, seeded with the key.

numba turns an expression that mixes int64 and uint64 into float64, which
would silently destroy the bits; every constant and operand below is therefore
an explicit ``np.uint64``. These functions are meant for compiled code only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadsim._jit.llvm_inline import compiled_once, inline_in_llvm

#: 2^64 / golden ratio, odd: SplitMix64's increment ("Weyl sequence" step).
GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S12 = np.uint64(12)
_ONE = np.uint64(1)
_TWO = np.uint64(2)
#: Scale of the 53-bit odd numerator of :func:`uniform`, 2^-53.
_INV_2_53 = 2.0**-53


@njit(cache=True, inline="always")
def splitmix64(x):
    """SplitMix64's output function: a bijective mix of a 64-bit word.

    Parameters
    ----------
    x : numpy.uint64
        Input word (any integer is cast; arithmetic wraps modulo 2^64).

    Returns
    -------
    numpy.uint64
        The mixed word. ``splitmix64(s + (n + 1) * GOLDEN)`` is the n-th output
        (from 0) of a SplitMix64 generator seeded with ``s``.
    """
    z = np.uint64(x)
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def stream_key(seed, stream):
    """Key of one random stream: a user seed mixed with a stream id.

    Two rounds of :func:`splitmix64` make keys of neighbouring seeds and
    streams unrelated words, so their sequences do not overlap in practice
    (two keys give shifted copies of one sequence only if they differ by a
    multiple of ``GOLDEN``).

    Parameters
    ----------
    seed : int
        User seed, 0 <= seed < 2^64 (from Python, pass seeds >= 2^63 as
        ``numpy.uint64``: numba types a plain int as int64).
    stream : int
        Stream id, a small non-negative integer naming the use (e.g. 0 for
        turbulence, 1 for sensor noise).

    Returns
    -------
    numpy.uint64
        The key to pass to :func:`uniform` and :func:`normal_pair`.
    """
    return splitmix64(splitmix64(np.uint64(seed)) + np.uint64(stream))


@njit(cache=True, inline="always")
def uniform(key, counter):
    """Uniform draw number ``counter`` of the stream ``key``, in the open interval (0, 1).

    The top 52 bits m of the 64-bit word become ``(2 m + 1) / 2^53``: a
    53-bit odd numerator, so the value is never 0 (``log`` in Box–Muller stays
    finite) nor 1, every value is exact in float64, and the set of values is
    symmetric about 1/2.

    Parameters
    ----------
    key : numpy.uint64
        Stream key from :func:`stream_key`.
    counter : int
        Index of the draw, >= 0.

    Returns
    -------
    float
        A value in [2^-53, 1 - 2^-53].
    """
    bits = splitmix64(np.uint64(key) + (np.uint64(counter) + _ONE) * GOLDEN)
    return (float(bits >> _S12) * 2.0 + 1.0) * _INV_2_53


@compiled_once(python=True)
def normal_pair(key, counter):
    """Two independent standard normal draws by the Box–Muller transform.

    Uses the uniforms number ``2 counter`` and ``2 counter + 1`` of the
    stream, so pairs with distinct counters share no uniforms.

    Parameters
    ----------
    key : numpy.uint64
        Stream key from :func:`stream_key`.
    counter : int
        Index of the pair, >= 0.

    Returns
    -------
    tuple of float
        (n0, n1), each N(0, 1); |n| < 8.6 because the uniforms are >= 2^-53.
    """
    # Compiled once and inlined by LLVM: numba copying it into each of its callers'
    # many call sites (six per sensor sample) was seconds of every first run.
    inline_in_llvm()
    c = np.uint64(counter) * _TWO
    u0 = uniform(key, c)
    u1 = uniform(key, c + _ONE)
    radius = math.sqrt(-2.0 * math.log(u0))
    angle = 2.0 * math.pi * u1
    return radius * math.cos(angle), radius * math.sin(angle)
