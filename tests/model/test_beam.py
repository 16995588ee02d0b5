"""Free-free beam roots and mode shapes (errata 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from model.beam import free_free_roots, mode_shape


def test_roots_match_published_values_to_1e9():
    roots = free_free_roots(3)
    np.testing.assert_allclose(roots, [4.7300407, 7.8532046, 10.9956078], atol=1e-7)
    # residual of the frequency equation itself, to 1e-9
    for lam in free_free_roots(8):
        assert abs(math.cosh(lam) * math.cos(lam) - 1.0) / math.cosh(lam) < 1e-12


def test_roots_to_high_precision_and_asymptote():
    # reference roots (Blevins) to 10 digits
    ref = [4.730040745, 7.853204624, 10.995607838, 14.137165491, 17.278759657]
    np.testing.assert_allclose(free_free_roots(5), ref, atol=1e-9)
    r = free_free_roots(20)
    asym = (2 * np.arange(1, 21) + 1) * np.pi / 2
    assert abs(r[-1] - asym[-1]) < 1e-12
    assert np.all(np.diff(r) > 3.0)


@pytest.mark.parametrize("order", [1, 2, 3, 6, 15])
def test_mode_shapes_mean_square_one_and_end_value(order):
    length = 25.5
    val, _ = quad(lambda x: mode_shape(order, x, length) ** 2, 0, length, limit=400)
    assert val / length == pytest.approx(1.0, abs=1e-9)
    assert mode_shape(order, 0.0, length) == pytest.approx(2.0, abs=1e-9)
    assert abs(mode_shape(order, length, length)) == pytest.approx(2.0, abs=1e-7)


def test_orthogonality_and_rigid_body_orthogonality():
    length = 19.0
    for i in range(1, 5):
        for j in range(i + 1, 6):
            v, _ = quad(
                lambda x, i=i, j=j: mode_shape(i, x, length) * mode_shape(j, x, length),
                0,
                length,
                limit=400,
            )
            assert abs(v / length) < 1e-9
        # orthogonal to bounce (1) and pitch (x - L/2): no coupling in the mass matrix
        b, _ = quad(lambda x, i=i: mode_shape(i, x, length), 0, length, limit=400)
        p, _ = quad(
            lambda x, i=i: (x - length / 2) * mode_shape(i, x, length), 0, length, limit=400
        )
        assert abs(b / length) < 1e-9 and abs(p / length**2) < 1e-9


def test_first_mode_nodes_and_centre_value():
    length = 25.5
    assert mode_shape(1, length / 2, length) ** 2 == pytest.approx(1.478, abs=1e-3)  # errata 8
    x = np.linspace(0, length, 100001)
    y = mode_shape(1, x, length)
    nodes = x[np.nonzero(np.diff(np.sign(y)))[0]]
    np.testing.assert_allclose(nodes / length, [0.2242, 0.7758], atol=1e-4)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n=-1"):
        free_free_roots(-1)
    with pytest.raises(ValueError, match="order=0"):
        mode_shape(0, 1.0, 2.0)
