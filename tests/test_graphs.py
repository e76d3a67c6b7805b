"""Communication graphs, consensus weights and rho, checked against networkx and theory."""

import subprocess
import sys

import networkx as nx
import numpy as np
import pytest

from consensus.network.graphs import (
    GRAPH_KINDS,
    GraphError,
    build_graph,
    graph_edges,
    local_weights,
    neighbour_lists,
    rho,
    weight_matrix,
)


def _edge_set(graph):
    return sorted(tuple(sorted(map(int, e))) for e in graph.edges)


@pytest.mark.parametrize("n", [3, 4, 7, 12])
@pytest.mark.parametrize("kind, reference", [
    ("cycle", nx.cycle_graph),
    ("path", nx.path_graph),
    ("star", lambda n: nx.star_graph(n - 1)),
    ("complete", nx.complete_graph),
])
def test_deterministic_kinds_match_networkx(kind, reference, n):
    assert list(graph_edges(kind, n, seed=0)) == _edge_set(reference(n))


def test_cycle_of_two_is_one_edge():
    assert graph_edges("cycle", 2, seed=0) == ((0, 1),)


@pytest.mark.parametrize("rows, cols", [(2, 3), (3, 4), (1, 5)])
def test_grid_is_row_major(rows, cols):
    g = nx.grid_2d_graph(rows, cols)
    g = nx.relabel_nodes(g, {(r, c): r * cols + c for r, c in g.nodes})
    assert list(graph_edges("grid", rows * cols, seed=0, rows=rows, cols=cols)) == _edge_set(g)


def test_grid_default_shape_is_most_square():
    edges = graph_edges("grid", 12, seed=0)
    assert len(edges) == 3 * 3 + 2 * 4  # 3 x 4 grid: 3 rows of 3 right-edges, 2 x 4 down-edges


def test_grid_wrong_shape_names_keys():
    with pytest.raises(GraphError, match="rows/cols"):
        graph_edges("grid", 12, seed=0, rows=5, cols=3)


@pytest.mark.parametrize("kind, params", [
    ("random_geometric", {"radius": 0.6}),
    ("erdos_renyi", {"p": 0.5}),
    ("watts_strogatz", {"k": 4, "p": 0.2}),
])
@pytest.mark.parametrize("seed", [0, 3])
def test_random_kinds_are_seeded_networkx_graphs(kind, params, seed):
    generator = {"random_geometric": lambda: nx.random_geometric_graph(12, params.get("radius"), seed=seed),
                 "erdos_renyi": lambda: nx.erdos_renyi_graph(12, params.get("p"), seed=seed),
                 "watts_strogatz": lambda: nx.watts_strogatz_graph(12, 4, 0.2, seed=seed)}[kind]
    try:
        edges = graph_edges(kind, 12, seed=seed, **params)
    except GraphError:
        assert not nx.is_connected(generator())
        return
    assert list(edges) == _edge_set(generator())
    assert graph_edges(kind, 12, seed=seed, **params) == edges


def test_explicit_edges_and_duplicates():
    edges = graph_edges("edges", 4, seed=0, edges=[(1, 0), (1, 2), (0, 1), (3, 2)])
    assert edges == ((0, 1), (1, 2), (2, 3))


@pytest.mark.parametrize("bad", [[(0, 0)], [(0, 4)], [(-1, 2)]])
def test_explicit_bad_edge_names_index(bad):
    with pytest.raises(GraphError, match=r"network.edges\[0\]"):
        graph_edges("edges", 4, seed=0, edges=bad)


def test_disconnected_graph_is_a_clear_error():
    with pytest.raises(GraphError, match="disconnected \\(2 components\\).*add edges"):
        graph_edges("edges", 4, seed=0, edges=[(0, 1), (2, 3)])
    with pytest.raises(GraphError, match="disconnected"):
        build_graph("random_geometric", 30, seed=0, radius=0.05)


def test_unknown_kind():
    with pytest.raises(GraphError, match="unknown graph 'ring'"):
        graph_edges("ring", 4, seed=0)


def test_every_kind_is_buildable():
    params = {"edges": {"edges": [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]},
              "random_geometric": {"radius": 0.9}, "erdos_renyi": {"p": 0.9},
              "proximity": {"radius": 1.5, "positions": [[float(i), 0.0] for i in range(6)]}}
    for kind in GRAPH_KINDS:
        graph = build_graph(kind, 6, seed=1, **params.get(kind, {}))
        assert sorted(graph.nodes) == list(range(6))
        assert nx.is_connected(graph)


def test_neighbour_lists_sorted():
    assert neighbour_lists(((0, 3), (0, 1), (1, 2)), 4) == ((1, 3), (0, 2), (1,), (0,))


def test_graph_module_does_not_import_networkx_for_deterministic_kinds():
    code = ("import sys; from consensus.network.graphs import graph_edges; "
            "graph_edges('grid', 9, seed=0); graph_edges('cycle', 5, seed=0); "
            "print('networkx' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("kind", ["cycle", "path", "star", "grid", "complete"])
@pytest.mark.parametrize("weights", ["metropolis", "max_degree"])
def test_weight_matrix_is_doubly_stochastic_and_symmetric(kind, weights):
    W = weight_matrix(build_graph(kind, 9, seed=0), kind=weights)
    np.testing.assert_allclose(W.sum(axis=0), 1.0, atol=1e-15)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-15)
    np.testing.assert_array_equal(W, W.T)
    assert (W >= 0).all()


def test_metropolis_weights_by_hand():
    # path 0-1-2: deg = (1, 2, 1); w_01 = w_12 = 1/3, w_00 = 2/3, w_11 = 1/3
    W = weight_matrix(build_graph("path", 3, seed=0))
    expected = np.array([[2, 1, 0], [1, 1, 1], [0, 1, 2]]) / 3.0
    np.testing.assert_allclose(W, expected, atol=1e-15)


def test_max_degree_weights_by_hand():
    # star of 4: max degree 3, every edge 1/4; hub keeps 1/4, leaves keep 3/4
    W = weight_matrix(build_graph("star", 4, seed=0), kind="max_degree")
    assert W[0, 0] == pytest.approx(0.25) and W[1, 1] == pytest.approx(0.75)
    assert W[0, 1] == W[2, 0] == 0.25 and W[1, 2] == 0.0


def test_local_weights_agree_with_matrix_bit_for_bit():
    graph = build_graph("random_geometric", 15, seed=2, radius=0.5)
    W = weight_matrix(graph)
    degrees = dict(graph.degree())
    for i in range(15):
        w_ii, w = local_weights(i, degrees, graph.neighbors(i))
        assert w_ii == W[i, i]
        assert all(W[i, j] == w_ij for j, w_ij in w.items())


@pytest.mark.parametrize("n", [5, 8, 13])
def test_rho_of_cycle_max_degree_matches_theory(n):
    # W = I - L/3 on a cycle: eigenvalues 1 - (2 - 2 cos(2 pi k / n)) / 3
    W = weight_matrix(build_graph("cycle", n, seed=0), kind="max_degree")
    lam = 1 - (2 - 2 * np.cos(2 * np.pi * np.arange(1, n) / n)) / 3
    assert rho(W) == pytest.approx(np.max(np.abs(lam)), rel=1e-12)


def test_rho_of_complete_metropolis_is_zero():
    assert rho(weight_matrix(build_graph("complete", 6, seed=0))) == pytest.approx(0.0, abs=1e-15)


def test_rho_is_below_one_on_connected_graphs_and_one_when_disconnected():
    assert rho(weight_matrix(build_graph("path", 10, seed=0))) < 1.0
    W = np.zeros((4, 4))
    W[:2, :2] = W[2:, 2:] = 0.5
    assert rho(W) == pytest.approx(1.0)


def test_rho_bounds_contraction_of_disagreement():
    W = weight_matrix(build_graph("grid", 12, seed=0))
    r = rho(W)
    x = np.random.default_rng(np.random.SeedSequence(0)).normal(size=12)
    for _ in range(20):
        before = np.linalg.norm(x - x.mean())
        x = W @ x
        assert np.linalg.norm(x - x.mean()) <= r * before * (1 + 1e-12)
