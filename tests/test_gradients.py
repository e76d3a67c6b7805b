"""The analytic forces (eqs. 11, 13, 15) against central finite differences of V_I and V_E."""

import numpy as np
import pytest

from consensus.problem.law import Law
from consensus.problem.placement import V_I, bearings, fisher_G, grad_V_I, grad_V_I_one, local_term
from consensus.problem.potentials import Altitude, Ellipse, NoPotential

SEEDS = [0, 1, 2, 3, 4]
H = 1e-6
RTOL = 1e-6


def _rng(seed):
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,)))


def _problem(seed, d, n):
    """Return a random placement, target and unequal weights (no sensor near the target)."""
    rng = _rng(seed)
    p = rng.normal(size=d)
    directions = rng.normal(size=(n, d))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    s = p + directions * rng.uniform(0.5, 5.0, size=(n, 1))
    c = rng.uniform(0.3, 2.0, size=n)
    return s, p, c


def _central_difference(f, s):
    """Return the gradient of the scalar ``f`` at ``s`` (shape (n, d)) by central differences."""
    out = np.zeros_like(s)
    for i in range(s.shape[0]):
        for a in range(s.shape[1]):
            e = np.zeros_like(s)
            e[i, a] = H
            out[i, a] = (f(s + e) - f(s - e)) / (2 * H)
    return out


def _assert_close(analytic, numeric):
    scale = np.max(np.abs(numeric))
    assert scale > 1e-3, "degenerate test case: the gradient is almost zero"
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=RTOL * scale)


@pytest.mark.parametrize("d, n", [(2, 2), (2, 5), (3, 3), (3, 6)])
@pytest.mark.parametrize("seed", SEEDS)
def test_grad_V_I_matches_finite_differences(seed, d, n):
    s, p, c = _problem(seed, d, n)
    numeric = _central_difference(lambda x: V_I(fisher_G(bearings(x, p), c)), s)
    _assert_close(grad_V_I(s, p, c), numeric)


@pytest.mark.parametrize("d, n", [(2, 4), (3, 5)])
@pytest.mark.parametrize("seed", SEEDS)
def test_one_sensor_force_with_the_true_G_is_the_vectorised_force(seed, d, n):
    s, p, c = _problem(seed, d, n)
    G = fisher_G(bearings(s, p), c)
    one = np.array([grad_V_I_one(s[i], p, c[i], G) for i in range(n)])
    np.testing.assert_allclose(one, grad_V_I(s, p, c), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(sum(local_term(s[i], p, c[i]) for i in range(n)), G, atol=1e-13)


@pytest.mark.parametrize("seed", SEEDS)
def test_grad_V_I_is_orthogonal_to_the_bearing(seed):
    # The compatibility argument of Section III-D: r_i^T grad_{s_i} V_I = 0.
    s, p, c = _problem(seed, 3, 5)
    force = grad_V_I(s, p, c)
    radial = np.sum(force * bearings(s, p), axis=1)
    assert np.max(np.abs(radial)) < 1e-13 * np.max(np.abs(force))


@pytest.mark.parametrize("seed", SEEDS)
def test_ellipse_gradient_matches_finite_differences(seed):
    s, _, _ = _problem(seed, 2, 4)
    rng = _rng(seed + 100)
    ellipse = Ellipse(tuple(rng.normal(size=2)), tuple(rng.uniform(1.0, 4.0, size=2)))
    _assert_close(ellipse.grad(s), _central_difference(ellipse.value, s))


@pytest.mark.parametrize("seed", SEEDS)
def test_altitude_gradient_matches_finite_differences(seed):
    s, _, _ = _problem(seed, 3, 5)
    altitudes = tuple(_rng(seed + 200).uniform(0.0, 10.0, size=5))
    potential = Altitude(altitudes)
    _assert_close(potential.grad(s), _central_difference(potential.value, s))
    np.testing.assert_allclose(potential.restrict([3]).grad(s[3:4]), potential.grad(s)[3:4])


def test_potentials_vanish_exactly_on_their_constraint():
    t = np.linspace(0, 2 * np.pi, 7)
    on_ellipse = np.c_[1.0 + 4.0 * np.cos(t), -2.0 + 3.0 * np.sin(t)]
    ellipse = Ellipse((1.0, -2.0), (4.0, 3.0))
    assert ellipse.value(on_ellipse) < 1e-28
    assert np.max(np.abs(ellipse.grad(on_ellipse))) < 1e-14
    s = np.array([[1.0, 2.0, 0.0], [3.0, -1.0, 5.0]])
    assert Altitude((0.0, 5.0)).value(s) == 0.0
    assert Altitude((0.0, 4.0)).value(s) == 1.0
    assert NoPotential().value(s) == 0.0


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_law_force_is_the_gradient_of_the_total_potential(seed):
    s, p, c = _problem(seed, 2, 3)
    ellipse = Ellipse((0.0, 0.0), (3.0, 2.0))
    law = Law(p=p, c=c, potential=ellipse, k_I=2.5, k_E=0.7, h=0.1)
    total = lambda x: 2.5 * V_I(fisher_G(bearings(x, p), c)) + 0.7 * ellipse.value(x)  # noqa: E731
    _assert_close(law.force(s), _central_difference(total, s))
    G = law.G(s)
    np.testing.assert_allclose([law.force_one(i, s[i], G) for i in range(3)], law.force(s),
                               rtol=1e-13, atol=1e-13)
