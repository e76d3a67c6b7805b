"""The vectorized engine against the reference runners: the same positions and G_hat, bit for bit."""

import numpy as np
import pytest

from consensus.problem import local
from consensus.estimators.dac import run_distributed as reference_dac
from consensus.network.graphs import build_graph, local_weights, weight_matrix
from consensus.problem.law import History, Law, run_all_to_all as reference_all_to_all
from consensus.problem.placement import PlacementError, bearings, fisher_G
from consensus.problem.potentials import Altitude, Ellipse, NoPotential
from consensus.vectorized import run_all_to_all, run_distributed
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from node_util import dac_round
from consensus.vectorized.network import consensus_matrix, edges_of

GRAPHS = [("cycle", {}), ("path", {}), ("grid", {}), ("random_geometric", {"radius": 0.6}),
          ("complete", {})]


def _rng(k):
    return np.random.default_rng(np.random.SeedSequence(2024, spawn_key=(k,)))


def _problem(n, d, potential, k=0, *, k_I=1.0, h=0.05):
    """Return a law and a start around a target off the origin, with unequal weights."""
    rng = _rng(k)
    s0 = rng.uniform(-5.0, 5.0, (n, d))
    if potential == "altitude":
        pot = Altitude(tuple(rng.uniform(0.0, 3.0, n)))
    elif potential == "ellipse":
        pot = Ellipse((0.3, -0.2), (4.0, 3.0))
    else:
        pot = NoPotential()
    law = Law(p=rng.uniform(-0.5, 0.5, d), c=rng.uniform(0.5, 1.5, n), potential=pot, k_I=k_I, k_E=2.0, h=h)
    return law, s0


@pytest.mark.parametrize("d, potential", [(2, "none"), (2, "ellipse"), (3, "none"), (3, "altitude")])
def test_array_terms_are_the_plain_float_terms_bit_for_bit(d, potential):
    n = 40
    law, s = _problem(n, d, potential, k=d, k_I=3.0)
    G = _rng(9).normal(size=(n, d, d))
    G = G + G.transpose(0, 2, 1)
    arrays = LawArrays.of(law)
    g, rn = local_bearings(s.T, law.p)
    phi = local_phi(g, arrays.c2)
    moved = local_move(arrays, s.T, G.reshape(n, d * d))
    for i in range(n):
        g_i, rn_i = local.bearing(s[i].tolist(), law.p.tolist())
        assert np.array_equal(g[:, i], g_i) and rn[i] == rn_i
        assert np.array_equal(phi[i], local.phi(s[i].tolist(), law.p.tolist(), float(law.c[i])))
        assert np.array_equal(moved[:, i], law.local(i).move(s[i].tolist(), G[i].ravel().tolist()))


def test_a_sensor_on_the_target_fails_as_in_the_plain_float_twin():
    s = np.array([[1.0, 2.0], [0.5, 0.5], [3.0, -1.0]])
    with pytest.raises(PlacementError) as ours:
        local_bearings(s.T, np.array([0.5, 0.5]))
    with pytest.raises(PlacementError) as theirs:
        local.bearing([0.5, 0.5], [0.5, 0.5])
    assert str(ours.value) == str(theirs.value)


@pytest.mark.parametrize("kind, params", GRAPHS)
@pytest.mark.parametrize("weights", ["metropolis", "max_degree"])
def test_the_consensus_matrix_is_W_and_sums_in_the_agents_order(kind, params, weights):
    graph = build_graph(kind, 12, seed=1, **params)
    W = consensus_matrix(edges_of(graph), weights)
    assert np.array_equal(W.toarray(), weight_matrix(graph, kind=weights))
    X = _rng(3).normal(size=(12, 9)) * np.exp(_rng(4).normal(size=(12, 1)) * 8)
    degrees = dict(graph.degree())
    top = max(degrees.values())
    rows = [dac_round(X[i], *local_weights(i, degrees, graph.neighbors(i), kind=weights, max_degree=top), X)
            for i in range(12)]
    assert np.array_equal(W @ X, np.array(rows))


def _reference_consensus(history, law):
    """max_i ||G_hat_i - G|| / ||G|| computed afresh from the reference's placements."""
    out = []
    for s, G_hat in zip(history.positions, history.G_hat):
        G = fisher_G(bearings(s, law.p), law.c)
        out.append(np.max(np.linalg.norm(G_hat - G, axis=(1, 2))) / np.linalg.norm(G))
    return np.array(out)


def _assert_same_measures(ours, theirs):
    scale = max(1.0, float(np.max(np.abs(theirs.objective))))
    for name in ("objective", "optimality_error", "constraint_residual"):
        np.testing.assert_allclose(getattr(ours, name), getattr(theirs, name), rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("kind, params", GRAPHS)
@pytest.mark.parametrize("m", [1, 3])
def test_dac_positions_and_G_hat_are_the_reference_bits(kind, params, m):
    d, potential = (3, "altitude") if kind in ("cycle", "random_geometric") else (2, "ellipse")
    n = 12
    law, s0 = _problem(n, d, potential, k=m)
    graph = build_graph(kind, n, seed=1, **params)
    theirs = reference_dac(law, s0, graph, 40, rounds_per_step=m)
    ours = run_distributed(law, s0, graph, 40, rounds_per_step=m)
    assert np.array_equal(ours.positions, theirs.positions)
    assert np.array_equal(ours.G_hat, theirs.G_hat)
    assert np.array_equal(ours.stored(), np.arange(41))
    _assert_same_measures(ours, theirs)
    np.testing.assert_allclose(ours.consensus_error, _reference_consensus(theirs, law), rtol=1e-9, atol=1e-15)


def test_max_degree_weights_and_a_free_swarm_are_the_reference_bits():
    law, s0 = _problem(9, 3, "none", k=5)
    graph = build_graph("grid", 9, seed=0)
    theirs = reference_dac(law, s0, graph, 30, rounds_per_step=2, weights="max_degree")
    ours = run_distributed(law, s0, graph, 30, rounds_per_step=2, weights="max_degree")
    assert np.array_equal(ours.positions, theirs.positions) and np.array_equal(ours.G_hat, theirs.G_hat)


def test_dac_with_more_sensors_than_a_block_is_still_the_reference_bits(monkeypatch):
    from consensus.vectorized import arith

    monkeypatch.setattr(arith, "BLOCK", 7)   # several blocks, the last one short
    law, s0 = _problem(30, 3, "altitude", k=8)
    graph = build_graph("random_geometric", 30, seed=3, radius=0.5)
    theirs = reference_dac(law, s0, graph, 25, rounds_per_step=2)
    ours = run_distributed(law, s0, graph, 25, rounds_per_step=2)
    assert np.array_equal(ours.positions, theirs.positions) and np.array_equal(ours.G_hat, theirs.G_hat)
    _assert_same_measures(ours, theirs)


def test_every_keeps_every_kth_step_and_the_last_with_every_measure():
    law, s0 = _problem(8, 3, "altitude", k=11)
    graph = build_graph("cycle", 8, seed=0)
    theirs = reference_dac(law, s0, graph, 23)
    ours = run_distributed(law, s0, graph, 23, every=5)
    assert ours.stored().tolist() == [0, 5, 10, 15, 20, 23]
    assert np.array_equal(ours.positions, theirs.positions[[0, 5, 10, 15, 20, 23]])
    assert np.array_equal(ours.G_hat, theirs.G_hat[[0, 5, 10, 15, 20, 23]])
    assert ours.steps == 23 and len(ours.optimality_error) == 24
    _assert_same_measures(ours, theirs)
    np.testing.assert_allclose(ours.consensus_error, _reference_consensus(theirs, law), rtol=1e-9)


def test_every_that_divides_the_run_stores_the_last_step_once():
    law, s0 = _problem(4, 2, "none", k=12)
    ours = run_all_to_all(law, s0, 20, every=10)
    assert ours.stored().tolist() == [0, 10, 20]


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_all_to_all_is_the_reference_run(integrator):
    law, s0 = _problem(5, 2, "ellipse", k=13)
    theirs = reference_all_to_all(law, s0, 60, integrator=integrator)
    ours = run_all_to_all(law, s0, 60, integrator=integrator)
    assert np.array_equal(ours.positions, theirs.positions)
    for name in ("objective", "optimality_error", "constraint_residual"):
        assert np.array_equal(getattr(ours, name), getattr(theirs, name))
    assert ours.G_hat is None


def test_tolerance_stops_before_the_same_step_as_the_reference():
    law, s0 = _problem(4, 3, "none", k=14, h=0.2)
    theirs = reference_all_to_all(law, s0, 2000, tolerance=1e-8)
    ours = run_all_to_all(law, s0, 2000, tolerance=1e-8, every=7)
    assert 0 < theirs.steps < 2000 and ours.steps == theirs.steps
    graph = build_graph("complete", 4, seed=0)
    theirs = reference_dac(law, s0, graph, 2000, rounds_per_step=3, tolerance=1e-8)
    ours = run_distributed(law, s0, graph, 2000, rounds_per_step=3, tolerance=1e-8)
    assert 0 < theirs.steps < 2000 and abs(ours.steps - theirs.steps) <= 1
    assert np.array_equal(ours.positions[-1], theirs.positions[ours.steps])


def test_a_start_on_the_target_fails_as_the_reference():
    law, s0 = _problem(4, 2, "none", k=15)
    s0[2] = law.p
    graph = build_graph("cycle", 4, seed=0)
    with pytest.raises(PlacementError) as theirs:
        reference_dac(law, s0, graph, 3)
    with pytest.raises(PlacementError) as ours:
        run_distributed(law, s0, graph, 3)
    assert str(ours.value) == str(theirs.value)


def test_bad_arguments_are_refused():
    law, s0 = _problem(4, 2, "none", k=16)
    graph = build_graph("cycle", 4, seed=0)
    with pytest.raises(ValueError, match="s0"):
        run_distributed(law, s0[:, :1], graph, 3)
    with pytest.raises(ValueError, match="every"):
        run_distributed(law, s0, graph, 3, every=0)
    with pytest.raises(ValueError, match="rounds_per_step"):
        run_distributed(law, s0, graph, 3, rounds_per_step=0)
    with pytest.raises(ValueError, match="weights"):
        run_distributed(law, s0, graph, 3, weights="uniform")
    with pytest.raises(ValueError, match="steps"):
        run_all_to_all(law, s0, -1)


def test_a_history_without_stored_steps_stores_every_step():
    h = History(np.zeros((3, 2, 2)), np.zeros(3), np.zeros(3), np.zeros(3))
    assert h.stored().tolist() == [0, 1, 2] and h.steps == 2


@pytest.mark.parametrize("kind, params", GRAPHS + [("star", {})])
@pytest.mark.parametrize("weights", ["metropolis", "max_degree"])
def test_the_sparse_rho_is_the_dense_one(kind, params, weights):
    from consensus.network.graphs import rho
    from consensus.vectorized.network import spectral_rho

    graph = build_graph(kind, 60, seed=1, **params)
    dense = rho(weight_matrix(graph, kind=weights))
    assert spectral_rho(consensus_matrix(edges_of(graph), weights), dense_up_to=0) == pytest.approx(
        dense, rel=0, abs=1e-12)


def test_the_sparse_rho_of_a_long_cycle_is_its_second_eigenvalue():
    from consensus.vectorized.network import spectral_rho

    n = 20_000                       # Metropolis on a cycle: lambda_k = 1/3 + 2/3 cos(2 pi k / n)
    i = np.arange(n)
    W = consensus_matrix(edges_of(np.stack([i, (i + 1) % n], axis=1), n))
    gap = (2.0 / 3.0) * 2.0 * np.sin(np.pi / n) ** 2
    assert 1.0 - spectral_rho(W) == pytest.approx(gap, rel=1e-5)
