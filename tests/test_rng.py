"""Tests for quadsim._jit.rng: the reference SplitMix64 sequence, determinism, statistics.

Statistical bounds are 5 standard errors of the estimate (a false failure has
probability below 1e-6 per check); the Kolmogorov–Smirnov tests use p > 1e-3.
The draws are fixed by their seeds, so the tests are deterministic anyway.
"""

import math

import numpy as np
import pytest
from numba import njit
from scipy import stats

from quadsim._jit.rng import normal_pair, splitmix64, stream_key, uniform

N = 1_000_000
MASK = (1 << 64) - 1


def splitmix64_reference(state, count):
    """Vigna's splitmix64.c in plain Python integers: the first ``count`` outputs."""
    out = []
    for _ in range(count):
        state = (state + 0x9E3779B97F4A7C15) & MASK
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        out.append(z ^ (z >> 31))
    return out


@njit(cache=True)
def uniforms(key, counters):
    out = np.empty(counters.shape[0])
    for i in range(counters.shape[0]):
        out[i] = uniform(key, counters[i])
    return out


@njit(cache=True)
def normal_pairs(key, n):
    out = np.empty((n, 2))
    for k in range(n):
        a, b = normal_pair(key, k)
        out[k, 0] = a
        out[k, 1] = b
    return out


@njit(cache=True)
def mixed(words):
    out = np.empty(words.shape[0], dtype=np.uint64)
    for i in range(words.shape[0]):
        out[i] = splitmix64(words[i])
    return out


def key(seed, stream=0):
    return np.uint64(stream_key(seed, stream))


# --- The bit source -------------------------------------------------------------
def test_splitmix64_matches_the_reference_outputs():
    # Published first outputs of splitmix64.c seeded with 1234567.
    expected = [
        6457827717110365317,
        3203168211198807973,
        9817491932198370423,
        4593380528125082431,
        16408922859458223821,
    ]
    assert splitmix64_reference(1234567, 5) == expected
    golden = 0x9E3779B97F4A7C15
    words = np.array([(1234567 + (n + 1) * golden) & MASK for n in range(5)], dtype=np.uint64)
    assert [int(v) for v in mixed(words)] == expected


def test_uniform_is_the_splitmix64_sequence_of_the_key():
    k = int(key(42, 3))
    bits = splitmix64_reference(k, 1000)
    expected = np.array([((b >> 12) * 2 + 1) / 2.0**53 for b in bits])
    got = uniforms(np.uint64(k), np.arange(1000))
    np.testing.assert_array_equal(got, expected)


def test_uniform_lies_on_the_odd_53_bit_grid_inside_the_open_interval():
    u = uniforms(key(7), np.arange(100_000))
    assert u.min() > 0.0 and u.max() < 1.0
    scaled = u * 2.0**53
    np.testing.assert_array_equal(scaled, np.round(scaled))
    assert np.all(scaled.astype(np.int64) % 2 == 1)


def test_large_seeds_and_counters_are_accepted():
    k = np.uint64(stream_key(np.uint64(MASK), 1))
    u = uniforms(k, np.array([0, 2**62, 2**63 - 1]))
    assert np.all((u > 0.0) & (u < 1.0))
    assert len(set(u)) == 3


# --- Determinism ---------------------------------------------------------------
def test_same_seed_stream_and_counter_give_identical_values():
    counters = np.arange(10_000)
    a = uniforms(key(123, 1), counters)
    b = uniforms(key(123, 1), counters)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(normal_pairs(key(123, 1), 500), normal_pairs(key(123, 1), 500))


def test_draws_do_not_depend_on_call_order():
    counters = np.arange(10_000)
    shuffled = np.random.default_rng(0).permutation(counters)
    forward = uniforms(key(9), counters)
    out_of_order = uniforms(key(9), shuffled)
    np.testing.assert_array_equal(out_of_order, forward[shuffled])
    # The k-th pair does not depend on how many pairs were drawn before it.
    np.testing.assert_array_equal(normal_pairs(key(9), 1000), normal_pairs(key(9), 2000)[:1000])


@pytest.mark.parametrize(("other_seed", "other_stream"), [(1, 0), (0, 1), (2**32, 0), (0, 2)])
def test_different_seeds_and_streams_give_different_sequences(other_seed, other_stream):
    n = 100_000
    counters = np.arange(n)
    base = uniforms(key(0, 0), counters)
    other = uniforms(key(other_seed, other_stream), counters)
    assert key(0, 0) != key(other_seed, other_stream)
    # Unrelated sequences: almost no shared values (a shifted copy would share all)
    # and no correlation beyond 5 standard errors.
    assert np.intersect1d(base, other).size < 5
    assert abs(np.corrcoef(base, other)[0, 1]) < 5.0 / math.sqrt(n)


# --- Statistics ----------------------------------------------------------------
def test_uniform_statistics():
    u = uniforms(key(2024), np.arange(N))
    # Standard errors: sqrt(Var/n) for the mean; sqrt((mu4 - sigma^4)/n) for the
    # variance, with mu4 = 1/80 and sigma^2 = 1/12 for U(0, 1).
    assert abs(u.mean() - 0.5) < 5.0 * math.sqrt(1.0 / 12.0 / N)
    assert abs(u.var() - 1.0 / 12.0) < 5.0 * math.sqrt((1.0 / 80.0 - 1.0 / 144.0) / N)
    assert stats.kstest(u, "uniform").pvalue > 1e-3


def test_normal_statistics_and_independence():
    pairs = normal_pairs(key(2024, 1), N // 2)
    z = pairs.ravel()
    n = z.size
    bound = 5.0 / math.sqrt(n)
    assert abs(z.mean()) < bound
    assert abs(z.var() - 1.0) < 5.0 * math.sqrt(2.0 / n)  # Var(s^2) = 2 sigma^4 / n
    # Gaussian tails, not just two moments: kurtosis 3 (its standard error is sqrt(24/n)).
    assert abs(stats.kurtosis(z, fisher=False) - 3.0) < 5.0 * math.sqrt(24.0 / n)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    m = pairs.shape[0]
    pair_bound = 5.0 / math.sqrt(m)
    # The two outputs of one pair (cos and sin of one angle: uncorrelated, independent).
    assert abs(np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1]) < pair_bound
    # ... and their squares, which a shared radius would correlate.
    assert abs(np.corrcoef(pairs[:, 0] ** 2, pairs[:, 1] ** 2)[0, 1]) < pair_bound
    # Consecutive counters.
    assert abs(np.corrcoef(pairs[:-1, 0], pairs[1:, 0])[0, 1]) < pair_bound
    assert abs(np.corrcoef(pairs[:-1, 1], pairs[1:, 0])[0, 1]) < pair_bound
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < bound
