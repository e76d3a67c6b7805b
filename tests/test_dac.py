"""The dac law: per-sensor step functions and run_distributed, checked against theory."""

import numpy as np
import pytest

from consensus.estimators.dac import move, run_distributed
from consensus.network.graphs import build_graph, local_weights, rho, weight_matrix
from consensus.problem.law import Law, euler_step, run_all_to_all
from consensus.problem.placement import fisher_G, bearings, local_term
from consensus.problem.potentials import Altitude, Ellipse, NoPotential
from node_util import dac_round


def _rng(k=0):
    return np.random.default_rng(np.random.SeedSequence(7, spawn_key=(k,)))


def _free_law(n, d, *, k_I=1.0, h=0.05):
    return Law(p=np.zeros(d), c=np.linspace(0.8, 1.2, n), potential=NoPotential(), k_I=k_I, h=h)


def test_a_round_is_one_row_of_W_times_X():
    graph = build_graph("grid", 6, seed=0)
    W = weight_matrix(graph)
    X = _rng().normal(size=(6, 2, 2))
    degrees = dict(graph.degree())
    for i in range(6):
        w_ii, w = local_weights(i, degrees, graph.neighbors(i))
        expected = np.tensordot(W[i], X, axes=1)
        np.testing.assert_allclose(dac_round(X[i], w_ii, w, X), expected, rtol=0, atol=1e-15)


def test_round_zero_adds_the_change_of_the_local_term():
    X = _rng(1).normal(size=(3, 2, 2))
    phi_new, phi_old = _rng(2).normal(size=(2, 2, 2))
    w = {1: 0.25, 2: 0.25}
    got = dac_round(X[0], 0.5, w, X, phi_new, phi_old)
    np.testing.assert_allclose(got, 0.5 * X[0] + 0.25 * X[1] + 0.25 * X[2] + phi_new - phi_old, atol=1e-15)


def test_a_round_sums_neighbours_in_increasing_order():
    # Ordering matters in floating point: 1e16 + 1 - 1e16 differs from 1 + 1e16 - 1e16.
    X = [np.array([[0.0]]), np.array([[1e16]]), np.array([[1.0]]), np.array([[-1e16]])]
    got = dac_round(X[0], 0.0, {3: 1.0, 1: 1.0, 2: 1.0}, X)
    assert got[0, 0] == ((1e16 + 1.0) + -1e16)


def test_move_with_the_true_G_is_the_euler_step():
    n, d = 5, 3
    s = _rng(3).normal(size=(n, d)) * 4
    law = Law(p=np.array([0.1, -0.2, 0.3]), c=np.ones(n), potential=Altitude(tuple(range(n))), k_I=2.0, h=0.1)
    G = fisher_G(bearings(s, law.p), law.c)
    rows = np.array([move(law, i, s[i], G) for i in range(n)])
    np.testing.assert_allclose(rows, euler_step(law, s), rtol=1e-14, atol=1e-14)


def test_step_zero_inter_sensor_force_vanishes_with_only_the_own_term():
    n, d = 4, 2
    s = _rng(4).normal(size=(n, d)) * 3
    law = _free_law(n, d)
    for i in range(n):
        own = n * local_term(s[i], law.p, law.c[i])
        np.testing.assert_allclose(move(law, i, s[i], own), s[i], rtol=0, atol=1e-14)


@pytest.mark.parametrize("kind, m", [("cycle", 1), ("path", 2), ("star", 1), ("grid", 3)])
def test_average_of_estimates_tracks_true_G(kind, m):
    # W doubly stochastic => sum_i x_i(k) = sum_i phi_i(k): mean_i G_hat_i = G at every step.
    n, d = 6, 3
    law = _free_law(n, d)
    s0 = _rng(5).normal(size=(n, d)) * 5
    hist = run_distributed(law, s0, build_graph(kind, n, seed=0), 60, rounds_per_step=m)
    for s, G_hat in zip(hist.positions, hist.G_hat):
        G = fisher_G(bearings(s, law.p), law.c)
        np.testing.assert_allclose(G_hat.mean(axis=0), G, rtol=0, atol=1e-12 * np.linalg.norm(G))


@pytest.mark.parametrize("kind", ["cycle", "grid", "random_geometric"])
def test_static_disagreement_contracts_by_rho_per_round(kind):
    n, d = 9, 2
    graph = build_graph(kind, n, seed=1, **({"radius": 0.7} if kind == "random_geometric" else {}))
    r = rho(weight_matrix(graph))
    law = _free_law(n, d, k_I=1e-300)  # sensors do not move: plain average consensus
    s0 = _rng(6).normal(size=(n, d)) * 5
    hist = run_distributed(law, s0, graph, 30)
    assert np.array_equal(hist.positions[-1], hist.positions[0])
    X = hist.G_hat.reshape(31, n, -1) / n
    e = np.linalg.norm(X - X.mean(axis=1, keepdims=True), axis=(1, 2))
    assert (e[1:] <= r * e[:-1] * (1 + 1e-9) + 1e-15).all()
    assert e[-1] < 0.5 * e[0]


def test_complete_graph_reproduces_all_to_all_one_step_behind():
    n, d = 5, 3
    law = _free_law(n, d, h=0.05)
    s0 = _rng(7).normal(size=(n, d)) * 5
    base = run_all_to_all(law, s0, 80)
    dist = run_distributed(law, s0, build_graph("complete", n, seed=0), 81, rounds_per_step=2)
    np.testing.assert_array_equal(dist.positions[1], dist.positions[0])
    np.testing.assert_allclose(dist.positions[1:], base.positions, rtol=1e-12, atol=1e-12)


def test_complete_graph_with_one_round_is_not_exact():
    # With m = 1 the first round adds phi_i(new) - phi_i(old) after the averaging:
    # estimates differ from G, so the trajectory is not the all-to-all one.
    n, d = 5, 3
    law = _free_law(n, d, h=0.05)
    s0 = _rng(7).normal(size=(n, d)) * 5
    base = run_all_to_all(law, s0, 40)
    dist = run_distributed(law, s0, build_graph("complete", n, seed=0), 41, rounds_per_step=1)
    assert np.max(np.abs(dist.positions[1:] - base.positions)) > 1e-6


def test_more_rounds_per_step_track_the_baseline_closer():
    sc_law = Law(p=np.array([1.0, 0.5]), c=np.ones(6), potential=Ellipse((0.0, 0.0), (4.0, 3.0)), h=0.1)
    s0 = np.array([[4.0, 0.0], [3.2, 1.8], [1.4, 2.8], [-1.0, 2.9], [-3.0, 2.0], [-4.0, 0.3]])
    base = run_all_to_all(sc_law, s0, 150)
    gaps = []
    for m in (1, 3, 9):
        dist = run_distributed(sc_law, s0, build_graph("path", 6, seed=0), 150, rounds_per_step=m)
        gaps.append(np.max(np.abs(dist.optimality_error[1:] - base.optimality_error[:-1])))
    assert gaps[0] > gaps[1] > gaps[2]
