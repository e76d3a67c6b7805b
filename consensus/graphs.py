"""Communication graphs, consensus weights and the spectral rate rho.

Node ``i`` of every graph is sensor ``i`` (row ``i`` of the positions); row order is
never implicit: matrices are built with ``nodelist=range(n)``.
"""

import networkx as nx
import numpy as np

__all__ = [
    "GRAPH_KINDS",
    "GraphError",
    "build_graph",
    "local_weights",
    "rho",
    "weight_matrix",
]

GRAPH_KINDS = (
    "cycle", "path", "star", "complete", "grid",
    "random_geometric", "erdos_renyi", "watts_strogatz", "edges",
)


class GraphError(ValueError):
    """A communication graph that cannot be built or cannot reach consensus."""


def build_graph(kind, n, *, seed, edges=None, radius=None, p=None, k=None, rows=None, cols=None):
    """Return the undirected connected communication graph on nodes ``0..n-1``.

    Parameters
    ----------
    kind : str
        One of :data:`GRAPH_KINDS`. ``star`` has node 0 as its hub; ``grid`` numbers
        nodes row-major (node ``r * cols + c``).
    n : int
        Number of sensors.
    seed : int
        Seed of the random graph kinds.
    edges : list of (int, int), optional
        For ``kind="edges"``.
    radius, p, k, rows, cols : optional
        Parameters of ``random_geometric`` (radius), ``erdos_renyi`` (p),
        ``watts_strogatz`` (k, p) and ``grid`` (rows, cols).

    Raises
    ------
    GraphError
        If the parameters do not fit or the graph is disconnected.
    """
    graph = _make(kind, n, seed, edges, radius, p, k, rows, cols)
    graph = nx.relabel_nodes(graph, {u: int(u) for u in graph.nodes})
    if sorted(graph.nodes) != list(range(n)):
        raise GraphError(f"network.graph = {kind!r} does not give nodes 0..{n - 1}")
    if n > 1 and not nx.is_connected(graph):
        parts = nx.number_connected_components(graph)
        raise GraphError(
            f"network: the {kind} graph is disconnected ({parts} components) and consensus "
            "cannot converge; add edges, raise radius/p, or change the seed"
        )
    return graph


def _make(kind, n, seed, edges, radius, p, k, rows, cols):
    if kind == "cycle":
        return nx.cycle_graph(n) if n > 2 else nx.path_graph(n)
    if kind == "path":
        return nx.path_graph(n)
    if kind == "star":
        return nx.star_graph(n - 1)
    if kind == "complete":
        return nx.complete_graph(n)
    if kind == "grid":
        rows, cols = _grid_shape(n, rows, cols)
        g = nx.grid_2d_graph(rows, cols)
        return nx.relabel_nodes(g, {(r, c): r * cols + c for r, c in g.nodes})
    if kind == "random_geometric":
        return nx.random_geometric_graph(n, 0.5 if radius is None else radius, seed=seed)
    if kind == "erdos_renyi":
        return nx.erdos_renyi_graph(n, 0.5 if p is None else p, seed=seed)
    if kind == "watts_strogatz":
        k = 4 if k is None else k
        if not 2 <= k < n:
            raise GraphError(f"network.k: watts_strogatz needs 2 <= k < n = {n}, got {k}")
        return nx.watts_strogatz_graph(n, k, 0.1 if p is None else p, seed=seed)
    if kind == "edges":
        g = nx.Graph()
        g.add_nodes_from(range(n))
        for e, (u, v) in enumerate(edges or []):
            if not (0 <= u < n and 0 <= v < n) or u == v:
                raise GraphError(f"network.edges[{e}]: [{u}, {v}] is not an edge between two of the nodes 0..{n - 1}")
            g.add_edge(u, v)
        return g
    raise GraphError(f"network.graph: unknown graph {kind!r}; expected one of {', '.join(GRAPH_KINDS)}")


def _grid_shape(n, rows, cols):
    if rows is None and cols is None:
        rows = int(np.floor(np.sqrt(n)))
        while n % rows:
            rows -= 1
        return rows, n // rows
    if rows is None:
        rows = n // cols
    if cols is None:
        cols = n // rows
    if rows * cols != n:
        raise GraphError(f"network.rows/cols: a {rows} x {cols} grid does not have n = {n} nodes")
    return rows, cols


def local_weights(i, degrees, neighbours, *, kind="metropolis", max_degree=None):
    """Return sensor ``i``'s consensus weights ``(w_ii, {j: w_ij})`` from degrees alone.

    Metropolis-Hastings: ``w_ij = 1 / (1 + max(deg_i, deg_j))``; max-degree:
    ``w_ij = 1 / (1 + max_degree)``. In both, ``w_ii = 1 - sum_j w_ij``, summed over
    the neighbours in increasing order, so every engine gets the same bits.

    Parameters
    ----------
    i : int
    degrees : mapping int -> int
        Degree of ``i`` and of each of its neighbours.
    neighbours : iterable of int
    kind : {"metropolis", "max_degree"}
    max_degree : int, optional
        The largest degree of the graph (max-degree weights only).
    """
    w = {}
    for j in sorted(neighbours):
        if kind == "metropolis":
            w[j] = 1.0 / (1.0 + max(degrees[i], degrees[j]))
        else:
            w[j] = 1.0 / (1.0 + max_degree)
    w_ii = 1.0
    for j in sorted(w):
        w_ii -= w[j]
    return w_ii, w


def weight_matrix(graph, *, kind="metropolis"):
    """Return the consensus matrix ``W`` (n x n, doubly stochastic) of a graph."""
    n = graph.number_of_nodes()
    degrees = dict(graph.degree())
    max_degree = max(degrees.values()) if degrees else 0
    W = np.zeros((n, n))
    for i in range(n):
        w_ii, w = local_weights(i, degrees, graph.neighbors(i), kind=kind, max_degree=max_degree)
        W[i, i] = w_ii
        for j, w_ij in w.items():
            W[i, j] = w_ij
    return W


def rho(W):
    """Return the spectral rate ``||W - 11^T / n||_2`` of a consensus matrix."""
    n = len(W)
    return float(np.linalg.norm(np.asarray(W) - np.full((n, n), 1.0 / n), 2))
