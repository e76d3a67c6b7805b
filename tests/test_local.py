"""One sensor's terms on plain floats (consensus.problem.local) against the array formulas and theory."""

import math

import numpy as np
import pytest

from consensus.estimators import dac
from consensus.problem import local
from consensus.problem.law import Law
from consensus.problem.placement import bearings, fisher_G, grad_V_I
from consensus.problem.potentials import Altitude, Ellipse, NoPotential


def _rng(k):
    return np.random.default_rng(np.random.SeedSequence(11, spawn_key=(k,)))


def _problem(k, d, n=5):
    rng = _rng(k)
    s = rng.normal(size=(n, d)) * 4.0
    p = rng.normal(size=d)
    c = rng.uniform(0.5, 2.0, size=n)
    return s, p, c


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("k", range(4))
def test_phi_and_force_match_the_paper_formulas(d, k):
    s, p, c = _problem(k, d)
    G = fisher_G(bearings(s, p), c)
    g = bearings(s, p)
    forces = grad_V_I(s, p, c)  # eq. (11), checked against finite differences elsewhere
    for i in range(len(s)):
        phi = np.array(local.phi(s[i].tolist(), p.tolist(), float(c[i]))).reshape(d, d)
        np.testing.assert_allclose(phi, c[i] ** 2 * np.outer(g[i], g[i]), rtol=1e-14, atol=1e-16)
        f = local.grad_V_I_floats(s[i].tolist(), p.tolist(), float(c[i]), G.ravel().tolist())
        np.testing.assert_allclose(f, forces[i], rtol=1e-12, atol=1e-14)
        r = np.linalg.norm(s[i] - p)
        expected = 4 * c[i] ** 2 / r * (np.eye(d) - np.outer(g[i], g[i])) @ G @ g[i]
        np.testing.assert_allclose(f, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("potential, d", [(NoPotential(), 2), (NoPotential(), 3),
                                          (Ellipse((0.5, -1.0), (3.0, 2.0)), 2),
                                          (Altitude((1.0, -2.0, 0.5, 3.0, 2.0)), 3)])
def test_local_law_moves_like_the_vectorised_law(potential, d):
    s, p, c = _problem(7, d)
    law = Law(p=p, c=c, potential=potential, k_I=1.5, k_E=0.8, h=0.03)
    G = law.G(s)
    stepped = s - law.h * law.force(s)
    for i in range(len(s)):
        mine = law.local(i)
        np.testing.assert_allclose(mine.force(s[i].tolist(), G.ravel().tolist()), law.force(s)[i],
                                   rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(mine.move(s[i].tolist(), G.ravel().tolist()), stepped[i],
                                   rtol=1e-13, atol=1e-13)
        assert potential.grad_one_floats(i, s[i].tolist()) == tuple(potential.grad_one(i, s[i]))


def test_array_wrappers_compute_the_same_bits():
    s, p, c = _problem(3, 3)
    law = Law(p=p, c=c, potential=Altitude((0.0,) * 5), h=0.05)
    G_hat = fisher_G(bearings(s, p), c) * 1.01
    for i in range(len(s)):
        floats = law.local(i).move(s[i].tolist(), G_hat.ravel().tolist())
        assert dac.move(law, i, s[i], G_hat).tolist() == list(floats)


@pytest.mark.parametrize("ids", [(2, 5, 9), (2, 5), (7,)])  # (2, 5): a cycle's fused first round
def test_mix_and_first_round_are_bit_identical_to_numpy_in_the_same_order(ids):
    rng = _rng(5)
    x, phi_new, phi_old = (rng.normal(size=9) * 10.0 ** rng.integers(-5, 5, size=9) for _ in range(3))
    received = {j: rng.normal(size=9) * 10.0 ** rng.integers(-5, 5, size=9) for j in ids}
    w = dict(zip(ids, (0.25, 1 / 3, 0.2)))
    w_ii = 1.0 - sum(w[j] for j in ids)
    pairs = [(w[j], received[j].tolist()) for j in sorted(w)]
    mixed = w_ii * x
    for j in sorted(w):  # what the vectorized engine adds, in the agents' order
        mixed = mixed + w[j] * received[j]
    assert local.mix_floats(x.tolist(), w_ii, pairs) == mixed.tolist()
    expected = (mixed + phi_new - phi_old).tolist()
    assert list(local.first_round_floats(x.tolist(), w_ii, pairs, phi_new.tolist(), phi_old.tolist())) == expected
    # as an agent calls it: the pairs as an iterator over tuples
    weighted = zip([w[j] for j in sorted(w)], [tuple(received[j].tolist()) for j in sorted(w)])
    assert local.first_round_floats(tuple(x.tolist()), w_ii, weighted, phi_new.tolist(), phi_old.tolist()) == expected


@pytest.mark.parametrize("s_i", [(1.0, 2.0, 3.0), (1.0, 2.0), (math.nan, 2.0, 3.0), (1.0 + 1e-12, 2.0)])
def test_a_sensor_on_the_target_or_not_finite_has_no_bearing(s_i):
    p = (1.0, 2.0, 3.0)[:len(s_i)]
    with pytest.raises(local.PlacementError, match="at the target"):
        local.phi(s_i, p, 1.0)
    with pytest.raises(local.PlacementError):
        local.grad_V_I_floats(s_i, p, 1.0, (1.0,) * len(s_i) ** 2)


def test_a_replaced_law_gets_its_own_local_terms():
    from dataclasses import replace

    law = Law(p=np.zeros(2), c=np.ones(3))
    moved = replace(law, p=np.array([1.0, 0.0]))
    assert law.local(0).p == (0.0, 0.0) and moved.local(0).p == (1.0, 0.0)
    assert law.local(0) is law.local(0)
