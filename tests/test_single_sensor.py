"""The one-sensor paths of the agent loop agree with the vectorised functions."""

import numpy as np
import pytest

from consensus.problem.placement import PlacementError, bearings, grad_V_I, grad_V_I_one, local_term
from consensus.problem.potentials import Altitude, Ellipse, NoPotential


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_sensor_force_and_term_match_the_vectorised_ones(dim, seed):
    rng = np.random.default_rng(seed)
    s = rng.normal(scale=4.0, size=(6, dim))
    p = rng.normal(size=dim)
    c = rng.uniform(0.5, 2.0, size=6)
    G_hat = rng.normal(size=(dim, dim))
    G_hat = G_hat + G_hat.T
    forces = grad_V_I(s, p, c, G_hat)
    g = bearings(s, p)
    for i in range(6):
        np.testing.assert_allclose(grad_V_I_one(s[i], p, c[i], G_hat), forces[i], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(local_term(s[i], p, c[i]), c[i] ** 2 * np.outer(g[i], g[i]),
                                   rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("potential, dim", [
    (Ellipse((0.5, -1.0), (4.0, 3.0)), 2),
    (Altitude((0.0, 2.0, 5.0, 7.5)), 3),
    (NoPotential(), 3),
])
def test_grad_one_is_the_row_of_grad(potential, dim):
    rng = np.random.default_rng(7)
    s = rng.normal(scale=5.0, size=(4, dim))
    rows = potential.grad(s)
    for i in range(4):
        np.testing.assert_allclose(potential.grad_one(i, s[i]), rows[i], rtol=1e-15, atol=0.0)
        np.testing.assert_allclose(potential.restrict([i]).grad(s[i][None, :])[0], rows[i], rtol=1e-15)


def test_one_sensor_at_the_target_is_an_error():
    with pytest.raises(PlacementError, match="at the target"):
        local_term(np.array([1.0, 2.0]), np.array([1.0, 2.0]), 1.0)
    with pytest.raises(PlacementError, match="at the target"):
        grad_V_I_one(np.array([np.nan, 2.0]), np.array([1.0, 2.0]), 1.0, np.eye(2))
