"""The communication graph as arrays, and consensus matrices that sum in the agents' order.

A sensor adds its own term first and then its neighbours' in increasing id order
(:func:`consensus.estimators.dac.mix`). ``scipy.sparse`` computes row ``i`` of ``A @ X`` as
``0 + A[i, j1] X[j1] + A[i, j2] X[j2] + ...`` in the order the entries are *stored*, so a
CSR matrix whose row ``i`` stores the diagonal first and then the neighbours in increasing
order gives the same bits as the per-sensor loop. scipy keeps that order as long as
nobody calls ``sort_indices`` (``has_sorted_indices`` is then False; the matrices built
here are never sorted).
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["Edges", "consensus_matrix", "diagonal_first", "edges_of", "spectral_rho", "table_weights", "weights_of"]


@dataclass(frozen=True)
class Edges:
    """Directed edges ``e = (row[e], col[e])`` of an undirected graph, sorted by (row, col).

    Attributes
    ----------
    n : int
    row, col : ndarray of int, shape (E,)
        Edge ``e`` is sensor ``row[e]``'s link to its neighbour ``col[e]``; each undirected
        edge appears twice.
    indptr : ndarray of int, shape (n + 1,)
        Sensor ``i``'s edges are ``indptr[i]:indptr[i + 1]``, neighbours increasing.
    reverse : ndarray of int, shape (E,)
        The index of ``(col[e], row[e])``.
    """

    n: int
    row: np.ndarray
    col: np.ndarray
    indptr: np.ndarray
    reverse: np.ndarray

    @property
    def degree(self):
        """Return every sensor's degree, shape (n,)."""
        return np.diff(self.indptr)


def edges_of(graph, n: int | None = None) -> Edges:
    """Return the :class:`Edges` of a networkx graph on nodes ``0..n-1`` or of an (m, 2) edge array."""
    if hasattr(graph, "edges") and hasattr(graph, "number_of_nodes"):
        n = graph.number_of_nodes() if n is None else n
        pairs = np.array([(int(u), int(v)) for u, v in graph.edges], dtype=np.int64).reshape(-1, 2)
    else:
        pairs = np.asarray(graph, dtype=np.int64).reshape(-1, 2)
        if n is None:
            raise ValueError("edges_of: n is required with an edge array")
    if pairs.size and (pairs.min() < 0 or pairs.max() >= n or np.any(pairs[:, 0] == pairs[:, 1])):
        raise ValueError(f"edges_of: every edge must join two different nodes of 0..{n - 1}")
    both = np.unique(np.concatenate([pairs, pairs[:, ::-1]]), axis=0).reshape(-1, 2)
    row, col = both[:, 0], both[:, 1]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=n))])
    key = row * n + col
    reverse = np.searchsorted(key, col * n + row)
    return Edges(n, row, col, indptr, reverse)


def weights_of(edges, kind="metropolis", degree=None, live=None, col_degree=None):
    """Return ``(w_ii, w_e)`` of :func:`consensus.network.graphs.local_weights`, for every sensor and edge.

    Parameters
    ----------
    edges : Edges
    kind : {"metropolis", "max_degree"}
    degree : ndarray of int, shape (n,), optional
        The degrees to use (default: those of ``edges``).
    live : ndarray of bool, shape (E,), optional
        The edges that count (default: all); the others get weight 0 and are skipped.
    col_degree : ndarray of int, shape (E,), optional
        Metropolis only: the degree of each edge's far end as its near end knows it (the
        degree last heard from that neighbour; default ``degree[col]``).

    ``w_ii = 1 - w_e1 - w_e2 - ...`` subtracted in increasing neighbour order, like
    the per-sensor function.
    """
    degree = edges.degree if degree is None else np.asarray(degree)
    if kind == "metropolis":
        far = degree[edges.col] if col_degree is None else col_degree
        w = 1.0 / (1.0 + np.maximum(degree[edges.row], far))
    elif kind == "max_degree":
        w = np.full(len(edges.row), 1.0 / (1.0 + int(degree.max(initial=0))))
    else:
        raise ValueError(f"weights: expected 'metropolis' or 'max_degree', got {kind!r}")
    if live is not None:
        w = np.where(live, w, 0.0)          # a left neighbour: subtracting 0.0 changes no bit
    w_ii = np.ones(edges.n)
    full = edges.degree
    by_degree = np.argsort(-full, kind="stable")
    for k in range(int(full.max(initial=0))):
        rows = by_degree[:np.count_nonzero(full > k)]
        w_ii[rows] = w_ii[rows] - w[edges.indptr[rows] + k]
    return w_ii, w


def diagonal_first(first, edges, coefficients, live=None, *, offset=None):
    """Return the CSR matrix whose row ``i`` is ``first[i]`` at column ``i``, then ``coefficients[e]``.

    The edge terms of row ``i`` sit at column ``col[e]`` (``offset`` None: an n x n
    consensus matrix) or at column ``offset + e`` (a matrix acting on the stack of an
    (n, ...) array and an (E, ...) array of per-edge terms), in increasing neighbour
    order; edges not ``live`` are left out.
    """
    n, E = edges.n, len(edges.row)
    keep = np.ones(E, dtype=bool) if live is None else np.asarray(live, dtype=bool)
    counts = np.bincount(edges.row[keep], minlength=n) + 1
    indptr = np.concatenate([[0], np.cumsum(counts)])
    indices = np.empty(indptr[-1], dtype=np.int64)
    data = np.empty(indptr[-1])
    indices[indptr[:-1]] = np.arange(n)
    data[indptr[:-1]] = first
    kept = np.flatnonzero(keep)
    rank = np.arange(len(kept)) - np.searchsorted(edges.row[kept], edges.row[kept])
    at = indptr[edges.row[kept]] + 1 + rank
    indices[at] = edges.col[kept] if offset is None else offset + kept
    data[at] = coefficients[kept]
    shape = (n, n if offset is None else offset + E)
    return sp.csr_matrix((data, indices, indptr), shape=shape)


def consensus_matrix(edges: Edges, kind: str = "metropolis") -> sp.csr_matrix:
    """Return ``W`` as a CSR matrix with the diagonal stored first in each row (see the module).

    ``kind = "optimal"`` takes every weight from
    :func:`consensus.network.graphs.local_weight_table` (the reference's table: the same bits).
    """
    w_ii, w = table_weights(edges, kind) if kind == "optimal" else weights_of(edges, kind)
    return diagonal_first(w_ii, edges, w)


def table_weights(edges: Edges, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(w_ii, w_e)`` of :func:`consensus.network.graphs.local_weight_table` for every sensor and edge."""
    from consensus.network.graphs import local_weight_table

    pairs = zip(edges.row[edges.row < edges.col].tolist(), edges.col[edges.row < edges.col].tolist())
    table = local_weight_table(tuple(pairs), edges.n, kind)
    w_ii = np.array([own for own, _ in table], dtype=float)
    w = np.array([table[i][1][j] for i, j in zip(edges.row.tolist(), edges.col.tolist())], dtype=float)
    return w_ii, w


def spectral_rho(W: sp.spmatrix, *, dense_up_to: int = 2000) -> float:
    """Return ``rho = ||W - 11^T / n||_2`` of a symmetric consensus matrix given as CSR.

    Up to ``dense_up_to`` sensors: :func:`consensus.network.graphs.rho` of the dense matrix (the
    reference's number). Above: W is symmetric with the simple eigenvalue 1 on the ones
    vector, so rho is ``max(lambda_2, |lambda_min|)``. ``lambda_2`` comes from ARPACK in
    shift-invert mode about ``1 + 1e-12`` on the complement of the ones vector (a large
    graph's spectrum crowds near 1, where plain iteration would crawl); by Gershgorin
    ``|lambda_min| <= 1 - 2 min_i w_ii``, so ``lambda_min`` is computed only when that
    bound exceeds ``lambda_2``.

    Raises
    ------
    ValueError
        If W is not square and symmetric.
    """
    from scipy.sparse.linalg import LinearOperator, eigsh, splu

    n = W.shape[0]
    if W.shape != (n, n) or (n and abs(W - W.T).max() > 1e-12):
        raise ValueError(f"spectral_rho: expected a square symmetric matrix, got shape {W.shape}")
    if n <= dense_up_to:
        from consensus.network.graphs import rho

        return rho(W.toarray())
    sigma = 1.0 + 1e-12
    lu = splu(sp.csc_matrix(W - sigma * sp.identity(n)))

    def solve(v):
        v = np.ravel(v) - np.mean(v)
        y = lu.solve(v)
        return y - np.mean(y)

    op = LinearOperator((n, n), matvec=solve, dtype=float)
    second = float(eigsh(W, k=1, sigma=sigma, OPinv=op, which="LM", return_eigenvectors=False)[0])
    if 1.0 - 2.0 * float(W.diagonal().min()) <= second:
        return second
    lowest = float(eigsh(W, k=1, which="SA", return_eigenvectors=False)[0])
    return max(second, abs(lowest))
