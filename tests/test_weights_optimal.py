"""network.weights = "optimal": the fastest-mixing symmetric weights, against theory and search."""

import itertools
import math
import subprocess
import sys

import networkx as nx
import numpy as np
import pytest

from consensus.estimators.dac import run_distributed
from consensus.network.graphs import build_graph, graph_edges, local_weights, rho, sensor_weights, weight_matrix
from consensus.problem.law import Law
from consensus.network.fitted_weights import fitted_weights
from consensus.network.optimal_weights import SDP_MAX_NODES, optimal_weights, sdp_edge_weights
from consensus.problem.placement import local_term
from consensus.network.spectrum import QUANTUM, fingerprint


def _rho_of(edges, n, values):
    """Return rho of ``I - sum_e w_e a_e a_e^T`` built here from the edge weights alone."""
    W = np.eye(n)
    for (u, v), w in zip(edges, values):
        W[u, u] -= w
        W[v, v] -= w
        W[u, v] += w
        W[v, u] += w
    return float(np.abs(np.linalg.eigvalsh(W - 1.0 / n)).max())


def _cycle_rho(n):
    # Best constant weight on the edge-transitive cycle: (lam_n - lam_2) / (lam_n + lam_2) of L.
    lam_2 = 2 - 2 * math.cos(2 * math.pi / n)
    lam_n = 4.0 if n % 2 == 0 else 2 + 2 * math.cos(math.pi / n)
    return (lam_n - lam_2) / (lam_n + lam_2)


def test_cycle_of_10_has_the_issue_s_rho():
    W = optimal_weights(build_graph("cycle", 10, seed=0).edges, 10).matrix()
    assert rho(W) == pytest.approx(0.8256645, abs=1e-7)  # (1 + cos 36°) / (3 - cos 36°)
    assert rho(weight_matrix(build_graph("cycle", 10, seed=0))) == pytest.approx(1 / 3 + 2 / 3 * math.cos(math.pi / 5))


@pytest.mark.parametrize("n", [4, 5, 6, 7, 10, 11, 100, 101])
def test_cycle_rho_is_the_closed_form(n):
    ow = optimal_weights(graph_edges("cycle", n, seed=0), n)
    assert ow.method == "closed form (cycle)" and ow.optimal
    assert rho(ow.matrix()) == pytest.approx(_cycle_rho(n), abs=1e-8)


@pytest.mark.parametrize("n", [2, 3, 5, 10, 20, 200])
def test_path_rho_is_cos_pi_over_n(n):
    ow = optimal_weights(graph_edges("path", n, seed=0), n)
    assert ow.values == (0.5,) * (n - 1)
    assert rho(ow.matrix()) == pytest.approx(math.cos(math.pi / n), abs=1e-12)


@pytest.mark.parametrize("n", [4, 9])
def test_star_and_complete_closed_forms(n):
    star = optimal_weights(graph_edges("star", n, seed=0), n)
    assert rho(star.matrix()) == pytest.approx((n - 1) / (n + 1), abs=1e-8)
    complete = optimal_weights(graph_edges("complete", n, seed=0), n)
    assert rho(complete.matrix()) < 1e-8


@pytest.mark.parametrize("kind, n", [("cycle", 6), ("cycle", 9), ("path", 7), ("path", 12), ("star", 6)])
def test_the_sdp_agrees_with_the_closed_forms(kind, n):
    edges = graph_edges(kind, n, seed=0)
    closed = rho(optimal_weights(edges, n).matrix())
    assert _rho_of(edges, n, sdp_edge_weights(edges, n)) == pytest.approx(closed, abs=1e-6)  # edges sorted


def _grid_search(edges, n, low=-0.3, high=1.0, steps=7, levels=9):
    """Return the smallest rho found by a grid search over the edge weights, refined around the best."""
    m = len(edges)
    A = np.zeros((m, n, n))
    for e, (u, v) in enumerate(edges):
        A[e, u, u] = A[e, v, v] = 1.0
        A[e, u, v] = A[e, v, u] = -1.0
    centre, half = np.full(m, (low + high) / 2), (high - low) / 2
    best = None
    for _ in range(levels):
        axes = [np.linspace(c - half, c + half, steps) for c in centre]
        w = np.array(list(itertools.product(*axes)))
        W = np.eye(n) - 1.0 / n - np.einsum("ke,eij->kij", w, A)
        r = np.abs(np.linalg.eigvalsh(W)).max(axis=1)
        k = int(np.argmin(r))
        best, centre, half = float(r[k]), w[k], 2 * half / (steps - 1)
    return best


@pytest.mark.parametrize("edges, n", [
    (((0, 1), (0, 2), (1, 2), (2, 3)), 4),              # paw: triangle and a pendant
    (((0, 1), (1, 2), (2, 3), (0, 3), (3, 4)), 5),      # banner: square and a pendant
    pytest.param(((0, 1), (0, 2), (0, 3), (1, 2), (3, 4)), 5,  # triangle with a tail, a leaf on the hub
                 marks=pytest.mark.slow),
])
def test_sdp_beats_a_brute_force_search_on_small_graphs(edges, n):
    ow = optimal_weights(edges, n)
    assert ow.method == "sdp (CLARABEL)"
    found = _grid_search(edges, n)
    achieved = _rho_of(ow.edges, n, ow.values)
    assert achieved <= found + 1e-7          # no weights the search finds mix faster
    assert found - achieved < 2e-3           # and the search gets close to it
    metropolis = rho(weight_matrix(nx.Graph(list(edges))))
    assert achieved < metropolis - 1e-3


def test_weights_are_canonical_and_w_ii_is_exact():
    edges = graph_edges("random_geometric", 16, seed=3, radius=0.5)
    ow = optimal_weights(edges, 16)
    assert ow.method == "sdp (CLARABEL)"
    for v in ow.values:
        assert v / QUANTUM == round(v / QUANTUM)
    W = ow.matrix()
    np.testing.assert_array_equal(W, W.T)
    for i in range(16):
        w_ii, w = ow.local(i)
        assert w_ii + math.fsum(w.values()) == 1.0 and list(w) == sorted(w)


@pytest.mark.slow
def test_another_process_computes_the_same_bits():
    edges = graph_edges("random_geometric", 14, seed=1, radius=0.5)
    code = ("from consensus.network.graphs import graph_edges; from consensus.network.optimal_weights import optimal_weights;"
            "print(optimal_weights(graph_edges('random_geometric', 14, seed=1, radius=0.5), 14).fingerprint())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == optimal_weights(edges, 14).fingerprint() == fingerprint(optimal_weights(edges, 14).values)


def test_above_the_sdp_size_a_stated_rule_with_a_message():
    n = 30
    edges = graph_edges("grid", n, seed=0)
    ow = optimal_weights(edges, n)
    assert n > SDP_MAX_NODES and not ow.optimal
    assert ow.method == "fallback (best constant)"
    assert ow.message.startswith("network.weights:") and "24" in ow.message and "best constant" in ow.message
    L = nx.laplacian_matrix(build_graph("grid", n, seed=0), nodelist=range(n)).toarray()
    lam = np.linalg.eigvalsh(L)
    assert ow.values[0] == pytest.approx(2 / (lam[1] + lam[-1]), abs=QUANTUM)
    assert rho(ow.matrix()) < rho(weight_matrix(build_graph("grid", n, seed=0)))


def test_the_fallback_keeps_metropolis_where_it_mixes_faster_bit_for_bit():
    # A broom: hub 0 with 20 leaves and a handle of 9; the best constant weight starves the handle.
    edges = [(0, j) for j in range(1, 21)] + [(0, 21)] + [(j, j + 1) for j in range(21, 29)]
    ow = optimal_weights(edges, 30)
    assert ow.method == "fallback (metropolis)" and "Metropolis" in ow.message
    graph = nx.Graph(edges)
    degrees = dict(graph.degree())
    for i in range(30):
        assert ow.local(i) == local_weights(i, degrees, graph.neighbors(i))


def test_local_weights_refuses_the_optimal_kind_instead_of_guessing():
    with pytest.raises(ValueError, match="network.weights"):
        local_weights(0, {0: 2, 1: 2, 2: 2}, [1, 2], kind="optimal")


def test_run_distributed_uses_the_optimal_weights():
    graph = build_graph("cycle", 6, seed=0)
    angles = np.linspace(0.0, 2 * np.pi, 7)[:-1] + 0.3 * np.arange(6) ** 1.5
    s0 = 5.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    law = Law(p=np.zeros(2), c=np.ones(6), h=0.01)
    h = run_distributed(law, s0, graph, 1, weights="optimal")
    W = fitted_weights(graph.edges, 6).matrix()
    phi0 = np.array([local_term(s, law.p, 1.0) for s in s0])
    phi1 = np.array([local_term(s, law.p, 1.0) for s in h.positions[1]])
    expected = 6 * (np.einsum("ij,jab->iab", W, phi0) + phi1 - phi0)
    np.testing.assert_allclose(h.G_hat[1], expected, rtol=0, atol=1e-13)
    assert [w for w, _ in sensor_weights(graph, "optimal")] == [fitted_weights(graph.edges, 6).local(i)[0] for i in range(6)]
