"""Irregularity, the lower bounds of ||G||^2 (Theorems 1 and 2) and constructed optima."""

import numpy as np
import pytest

from consensus.problem.bounds import irregularity, lower_bound, optimality_error
from consensus.problem.placement import V_I, fisher_G, grad_V_I


def _unit(*v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _at(p, bearings, ranges=None):
    """Return sensor positions with the given bearings from ``p`` (ranges 1, 2, 3, ...)."""
    g = np.asarray(bearings, dtype=float)
    ranges = np.arange(1, len(g) + 1, dtype=float) if ranges is None else np.asarray(ranges)
    return p + g * ranges[:, None]


def _assert_optimal(g, c, expected_bound):
    """The placement attains ``expected_bound`` and every sensor's force is zero."""
    d = g.shape[1]
    p = np.linspace(-1.0, 1.0, d)
    s = _at(p, g)
    G = fisher_G(g, c)
    assert lower_bound(c, d) == pytest.approx(expected_bound, rel=1e-14)
    assert V_I(G) == pytest.approx(expected_bound, rel=1e-13)
    assert abs(optimality_error(G, c)) < 1e-12
    assert np.max(np.abs(grad_V_I(s, p, c))) < 1e-12


def test_orthogonal_pair_in_2d():
    _assert_optimal(np.array([_unit(1, 1), _unit(-1, 1)]), np.ones(2), 2.0)


def test_three_equal_sensors_120_degrees_apart():
    t = np.radians([10.0, 130.0, 250.0])
    _assert_optimal(np.c_[np.cos(t), np.sin(t)], np.ones(3), 4.5)


def test_mutually_orthogonal_bearings_in_3d():
    Q, _ = np.linalg.qr(np.random.default_rng(np.random.SeedSequence(7)).normal(size=(3, 3)))
    _assert_optimal(Q.T, np.ones(3), 3.0)


def test_regular_tetrahedron_attains_16_over_3():
    g = np.array([_unit(1, 1, 1), _unit(1, -1, -1), _unit(-1, 1, -1), _unit(-1, -1, 1)])
    _assert_optimal(g, np.ones(4), 16.0 / 3.0)
    np.testing.assert_allclose(fisher_G(g, np.ones(4)), (4.0 / 3.0) * np.eye(3), atol=1e-14)


def test_theorem_2_construction_with_k0_1_in_2d():
    # c^2 = (4, 1, 1): the heavy sensor alone on one axis, the other two on the orthogonal line.
    c = np.array([2.0, 1.0, 1.0])
    assert irregularity(c, 2) == 1
    g = np.array([_unit(1, 0), _unit(0, 1), _unit(0, -1)])
    _assert_optimal(g, c, 16.0 + 2.0**2)


def test_theorem_2_construction_with_k0_1_in_3d():
    # c^2 = (4, 1, 1, 1): the heavy sensor on e3, three equal sensors 120 deg apart in the plane.
    c = np.array([2.0, 1.0, 1.0, 1.0])
    assert irregularity(c, 3) == 1
    t = np.radians([0.0, 120.0, 240.0])
    g = np.vstack([[0.0, 0.0, 1.0], np.c_[np.cos(t), np.sin(t), np.zeros(3)]])
    _assert_optimal(g, c, 16.0 + 9.0 / 2.0)


def test_theorem_2_construction_with_k0_2_in_3d():
    # c^2 = (5, 4, 1): all three bearings mutually orthogonal; bound 25 + 16 + 1.
    c = np.sqrt([5.0, 4.0, 1.0])
    assert irregularity(c, 3) == 2
    _assert_optimal(np.eye(3)[[2, 0, 1]], c, 42.0)


@pytest.mark.parametrize("c2, d, k0, bound", [
    ((4, 1, 1), 2, 1, 20.0),
    ((5, 4, 1), 3, 2, 42.0),
    ((4, 1, 1, 1), 3, 1, 20.5),
    ((2, 1, 1), 2, 0, 8.0),
    ((1, 1, 1, 1), 3, 0, 16.0 / 3.0),
    ((1, 1), 2, 0, 2.0),
    ((9, 1, 1, 1), 2, 1, 81.0 + 9.0),
    ((1, 4, 1), 2, 1, 20.0),  # order does not matter
])
def test_irregularity_and_bound(c2, d, k0, bound):
    c = np.sqrt(np.asarray(c2, dtype=float))
    assert irregularity(c, d) == k0
    assert lower_bound(c, d) == pytest.approx(bound, rel=1e-14)


def test_a_non_optimal_placement_has_a_positive_error_and_a_force():
    c = np.ones(2)
    g = np.array([_unit(1, 0), _unit(1, 1)])  # 45 deg instead of 90
    assert optimality_error(fisher_G(g, c), c) == pytest.approx(1.0, rel=1e-12)
    assert np.max(np.abs(grad_V_I(_at(np.zeros(2), g), np.zeros(2), c))) > 0.1


@pytest.mark.parametrize("seed", range(20))
def test_bound_never_exceeds_norm_of_G_for_random_placements(seed):
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    d = int(rng.integers(2, 4))
    n = int(rng.integers(d, 9))
    c = rng.uniform(0.2, 3.0, size=n) ** rng.integers(1, 3)
    for _ in range(50):
        g = rng.normal(size=(n, d))
        g /= np.linalg.norm(g, axis=1, keepdims=True)
        assert V_I(fisher_G(g, c)) >= lower_bound(c, d) * (1 - 1e-12)
