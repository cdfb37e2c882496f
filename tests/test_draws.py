"""The sweep's random draws against docs/sweeps.md's formula, re-derived here.

The doc: flight ``i``'s draw of a parameter reads the four 64-bit words of counter
block ``i`` of numpy's Philox4x64 generator keyed by ``seed`` and the first 8 bytes
(little-endian) of the SHA-256 of the parameter's path; ``u = (w0 >> 11) 2^-53``,
uniform ``low + (high - low) u``, Box-Muller normal ``mean + std sqrt(-2 ln(1 - u))
cos(2 pi v)`` with ``v`` from ``w1``, integers ``low + floor(u (high - low + 1))``.

Philox4x64-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011)
is written out below in Python integers and checked against the Random123 known-answer
vectors, so neither the generator nor the formula is taken from numpy or quadsim.
numpy's bit generator counts its first block as counter 1 (it increments the counter
before each block), so block ``i`` is counter value ``i + 1``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from quadsim.sweep.spec import RandomParameter, draw, flight_values, load_sweep

MASK = (1 << 64) - 1
PHILOX_M = (0xD2E7470EE14C6C93, 0xCA5A826395121157)
PHILOX_W = (0x9E3779B97F4A7C15, 0xBB67AE8584CAA73B)

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def philox4x64(counter: tuple[int, int, int, int], key: tuple[int, int], rounds: int = 10):
    """The Philox4x64 bijection: four 64-bit words of ``counter`` under a two-word ``key``."""
    c0, c1, c2, c3 = counter
    k0, k1 = key
    for r in range(rounds):
        if r:
            k0, k1 = (k0 + PHILOX_W[0]) & MASK, (k1 + PHILOX_W[1]) & MASK
        p0, p1 = PHILOX_M[0] * c0, PHILOX_M[1] * c2  # 128-bit products
        hi0, lo0, hi1, lo1 = p0 >> 64, p0 & MASK, p1 >> 64, p1 & MASK
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    return c0, c1, c2, c3


def path_key(path: str) -> int:
    return int.from_bytes(hashlib.sha256(path.encode()).digest()[:8], "little")


def words(seed: int, path: str, flight: int) -> tuple[int, int, int, int]:
    """Counter block ``flight`` of numpy's Philox keyed by (seed, path hash)."""
    n = flight + 1  # numpy's first block is counter 1; a 256-bit counter, little-endian words
    counter = tuple((n >> (64 * j)) & MASK for j in range(4))
    return philox4x64(counter, (seed, path_key(path)))


def unit(word: int) -> float:
    return (word >> 11) * 2.0**-53  # exact: a 53-bit integer times a power of two


def expected(seed: int, path: str, flight: int, distribution: str, a: float, b: float):
    w0, w1, _, _ = words(seed, path, flight)
    u = unit(w0)
    if distribution == "uniform":
        return a + (b - a) * u
    if distribution == "integers":
        return a + math.floor(u * (b - a + 1))
    v = unit(w1)
    return a + b * math.sqrt(-2.0 * math.log(1.0 - u)) * math.cos(2.0 * math.pi * v)


def test_philox_matches_the_random123_known_answers():
    # kat_vectors of Random123 1.09, philox4x64 with 10 rounds.
    assert philox4x64((0, 0, 0, 0), (0, 0)) == (
        0x16554D9ECA36314C, 0xDB20FE9D672D0FDC, 0xD7E772CEE186176B, 0x7E68B68AEC7BA23B,
    )  # fmt: skip
    assert philox4x64((MASK,) * 4, (MASK, MASK)) == (
        0x87B092C3013FE90B, 0x438C3C67BE8D0224, 0x9CC7D7C69CD777B6, 0xA09CAEBF594F0BA0,
    )  # fmt: skip
    pi_counter = (0x243F6A8885A308D3, 0x13198A2E03707344, 0xA4093822299F31D0, 0x082EFA98EC4E6C89)
    assert philox4x64(pi_counter, (0x452821E638D01377, 0xBE5466CF34E90C6C)) == (
        0xA528F45403E61D95, 0x38C72DBD566E9788, 0xA5A1610E72FD18B5, 0x57BD43B5E52B7FE6,
    )  # fmt: skip


def test_the_path_hash_is_the_first_eight_bytes_of_sha256(spec):
    # The spec loader keys each parameter by its path: the same number as here.
    spec_key = {p.path: p.key for p in spec.random}
    for path in ("vehicle.mass", "initial.position[2]", "sensors.seed"):
        assert spec_key[path] == path_key(path)


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    folder = tmp_path_factory.mktemp("draws")
    path = folder / "draws.toml"
    path.write_text(
        f"""scenario = "{SCENARIOS / "seed.toml"}"

[random]
samples = 40
seed = 123456789
"vehicle.mass" = {{ uniform = [0.5, 0.8] }}
"initial.position[2]" = {{ normal = [1.0, 0.25] }}
"vehicle.Ix" = {{ uniform = [-0.2, 0.2], relative = true }}
"controller.gains.kp_z" = {{ normal = [0.0, 0.1], relative = true }}
"sensors.seed" = {{ integers = [3, 17] }}
"""
    )
    return load_sweep(path)


SEED = 123456789


def test_uniform_draws_follow_the_documented_formula(spec):
    values = flight_values(spec, 0, 40)
    for i in range(40):
        assert values["vehicle.mass"][i] == expected(SEED, "vehicle.mass", i, "uniform", 0.5, 0.8)
        # relative: base (the script preset's Ix, 7.5e-3) times (1 + draw)
        draw = expected(SEED, "vehicle.Ix", i, "uniform", -0.2, 0.2)
        assert values["vehicle.Ix"][i] == 7.5e-3 * (1.0 + draw)


def test_normal_draws_follow_box_muller(spec):
    values = flight_values(spec, 0, 40)
    for i in range(40):
        # ln(1 - u) through another library routine than quadsim's: equal within an ulp or two.
        z = expected(SEED, "initial.position[2]", i, "normal", 1.0, 0.25)
        assert values["initial.position[2]"][i] == pytest.approx(z, rel=4e-16, abs=4e-16)
        draw = expected(SEED, "controller.gains.kp_z", i, "normal", 0.0, 0.1)
        assert values["controller.gains.kp_z"][i] == pytest.approx(1.8 * (1.0 + draw), rel=4e-16)


def test_integer_draws_cover_both_ends(spec):
    values = flight_values(spec, 0, 40)["sensors.seed"]
    want = [expected(SEED, "sensors.seed", i, "integers", 3, 17) for i in range(40)]
    assert values.tolist() == want
    assert values.dtype == np.int64
    assert min(want) >= 3 and max(want) <= 17


def test_draws_do_not_depend_on_the_chunk(spec):
    # Flights 17..22 drawn alone: the same as in the whole run, i.e. block i is flight i's.
    part = flight_values(spec, 17, 23)
    for i, value in enumerate(part["vehicle.mass"], start=17):
        assert value == expected(SEED, "vehicle.mass", i, "uniform", 0.5, 0.8)


def test_fixed_values():
    # Written down once from the formula and the generator above (Python integers), so that
    # a change of either is caught even if both changed alike.
    assert words(0, "vehicle.mass", 0) == (
        3928857872109254160,
        17614313287710737389,
        3182751570952163781,
        9977941989839824615,
    )
    assert words(7, "initial.position[2]", 3)[:2] == (11476826640644578437, 1665904477874106858)
    assert words(2**63 - 1, "sensors.seed", 10**6)[0] == 15102303530898625285
    cases = [
        (RandomParameter("vehicle.mass", "uniform", (0.5, 0.8)), 0, 0, 0.5638951436049144),
        (RandomParameter("initial.position[2]", "normal", (1.0, 0.25)), 7, 3, 1.2941372669197058),
        (RandomParameter("sensors.seed", "integers", (0, 9)), 2**63 - 1, 10**6, 8),
    ]
    for parameter, seed, flight, value in cases:
        parameter = dataclasses.replace(parameter, key=path_key(parameter.path))
        got = draw(parameter, seed, flight, flight + 1)[0]
        assert got == pytest.approx(value, rel=4e-16), parameter.path
