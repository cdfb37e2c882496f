"""Tests for quadsim.physics.mixer: the allocation matrix of eq. (7) and its inverse.

Expected values come from the seed report's equations typed in here, from an
inverse derived by hand below, and from numpy linear algebra; never from the
code under test.
"""

import numpy as np
import pytest

from quadsim.physics.mixer import mixer_inverse, plus_mixer

# Table 1 of the seed report.
B_TABLE1 = 3.13e-5  # thrust factor b (N s^2)
D_TABLE1 = 7.5e-7  # torque factor d (N m s^2)
L_TABLE1 = 0.23  # arm length l (m)


def random_geometries(n=5, seed=20241218):
    """A few random positive (b, d, l) with realistic ratios d/b and l."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        b = 10.0 ** rng.uniform(-6.0, -3.0)
        d = b * rng.uniform(0.005, 0.1)
        length = rng.uniform(0.1, 0.6)
        out.append((b, d, length))
    return out


GEOMETRIES = [(B_TABLE1, D_TABLE1, L_TABLE1), *random_geometries()]


def eq8_as_printed(b, d, length):
    """The report's eq. (8), typed in exactly as printed."""
    bl = b * length
    return np.array(
        [
            [1 / (4 * b), 0.0, 1 / (2 * bl), 1 / (4 * d)],
            [1 / (4 * b), -1 / (2 * bl), 0.0, 1 / (4 * d)],
            [-1 / (4 * b), 0.0, -1 / (2 * bl), -1 / (4 * d)],
            [1 / (4 * b), 1 / (2 * bl), 0.0, 1 / (4 * d)],
        ]
    )


def inverse_by_hand(b, d, length):
    """Inverse of eq. (7) derived by hand from eqs. (3)-(6).

    With A = w1^2 + w3^2 and B = w2^2 + w4^2: A + B = U1/b and B - A = U4/d,
    so A = U1/(2b) - U4/(2d) and B = U1/(2b) + U4/(2d). With w1^2 - w3^2 =
    U3/(bl) and w4^2 - w2^2 = U2/(bl):

        w1^2 = U1/(4b)             + U3/(2bl) - U4/(4d)
        w2^2 = U1/(4b) - U2/(2bl)             + U4/(4d)
        w3^2 = U1/(4b)             - U3/(2bl) - U4/(4d)
        w4^2 = U1/(4b) + U2/(2bl)             + U4/(4d)
    """
    bl = b * length
    return np.array(
        [
            [1 / (4 * b), 0.0, 1 / (2 * bl), -1 / (4 * d)],
            [1 / (4 * b), -1 / (2 * bl), 0.0, 1 / (4 * d)],
            [1 / (4 * b), 0.0, -1 / (2 * bl), -1 / (4 * d)],
            [1 / (4 * b), 1 / (2 * bl), 0.0, 1 / (4 * d)],
        ]
    )


@pytest.mark.parametrize(("b", "d", "length"), GEOMETRIES)
def test_mixer_times_inverse_is_identity_both_orders(b, d, length):
    M = plus_mixer(b, d, length)
    M_inv = mixer_inverse(M)
    eye = np.eye(4)
    assert np.max(np.abs(M @ M_inv - eye)) < 1e-12
    assert np.max(np.abs(M_inv @ M - eye)) < 1e-12


@pytest.mark.parametrize(("b", "d", "length"), GEOMETRIES)
def test_inverse_equals_hand_derived_inverse(b, d, length):
    M_inv = mixer_inverse(plus_mixer(b, d, length))
    expected = inverse_by_hand(b, d, length)
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(M_inv, expected, rtol=1e-12, atol=1e-13 * scale)
    # The hand-derived inverse really inverts eq. (7) built independently.
    bl = b * length
    M_eq7 = np.array([[b, b, b, b], [0, -bl, 0, bl], [bl, 0, -bl, 0], [-d, d, -d, d]], dtype=float)
    assert np.max(np.abs(M_eq7 @ expected - np.eye(4))) < 1e-12


def test_eq8_as_printed_is_not_the_inverse():
    M = plus_mixer(B_TABLE1, D_TABLE1, L_TABLE1)
    eq8 = eq8_as_printed(B_TABLE1, D_TABLE1, L_TABLE1)
    # Off by order one, not by rounding: e.g. (M @ eq8)[0, 0] = b * 2/(4b) = 1/2.
    product = M @ eq8
    assert np.max(np.abs(product - np.eye(4))) > 0.4
    assert product[0, 0] == pytest.approx(0.5, rel=1e-12)


def test_eq8_rows_1_and_3_are_wrong_rows_2_and_4_are_right():
    b, d, length = B_TABLE1, D_TABLE1, L_TABLE1
    eq8 = eq8_as_printed(b, d, length)
    true_inv = np.linalg.inv(plus_mixer(b, d, length))

    def relative_row_error(i):
        return np.max(np.abs(eq8[i] - true_inv[i])) / np.max(np.abs(true_inv[i]))

    # 0-based indices 1 and 3 are the report's rows 2 and 4: right.
    assert relative_row_error(1) < 1e-12
    assert relative_row_error(3) < 1e-12
    # Rows 1 and 3 (1-based) are wrong by far more than rounding.
    assert relative_row_error(0) > 1e-2
    assert relative_row_error(2) > 1e-2
    # Exactly which entries: row 1 has the sign of its U4 entry flipped,
    # row 3 the sign of its U1 entry.
    diff = eq8 - true_inv
    scale = np.max(np.abs(true_inv))
    np.testing.assert_allclose(
        diff[0], [0.0, 0.0, 0.0, 1 / (2 * d)], rtol=1e-12, atol=1e-12 * scale
    )
    np.testing.assert_allclose(
        diff[2], [-1 / (2 * b), 0.0, 0.0, 0.0], rtol=1e-12, atol=1e-12 * scale
    )


@pytest.mark.parametrize(("b", "d", "length"), GEOMETRIES)
def test_mixer_rows_reproduce_eqs_3_to_6(b, d, length):
    rng = np.random.default_rng(7)
    M = plus_mixer(b, d, length)
    for _ in range(20):
        w1, w2, w3, w4 = rng.uniform(0.0, 1000.0, size=4) ** 2
        U = M @ np.array([w1, w2, w3, w4])
        assert U[0] == pytest.approx(b * (w1 + w2 + w3 + w4), rel=1e-13)  # eq. (3)
        assert U[1] == pytest.approx(length * b * (w4 - w2), rel=1e-12, abs=1e-12 * b * 1e6)
        assert U[2] == pytest.approx(length * b * (w1 - w3), rel=1e-12, abs=1e-12 * b * 1e6)
        assert U[3] == pytest.approx(d * (-w1 + w2 - w3 + w4), rel=1e-12, abs=1e-12 * d * 1e6)


def test_mixer_inverse_rejects_singular_matrix():
    # Zero arm length: roll and pitch torques vanish, the matrix is singular.
    with pytest.raises(ValueError, match="singular"):
        mixer_inverse(plus_mixer(B_TABLE1, D_TABLE1, 0.0))
    with pytest.raises(ValueError, match="singular"):
        mixer_inverse(np.ones((4, 4)))


def test_mixer_inverse_rejects_non_square_matrix():
    with pytest.raises(ValueError, match="square"):
        mixer_inverse(np.ones((3, 4)))
    with pytest.raises(ValueError, match="square"):
        mixer_inverse(np.ones(4))
