"""The consensus rate ``rho = ||W - 11^T / n||_2`` of a graph's weights, dense or sparse.

Up to :data:`DENSE_MAX_N` sensors ``rho`` is the 2-norm of the dense matrix
(:func:`consensus.network.graphs.rho`); above, ``W`` is built sparse from the same per-sensor
weights (:func:`consensus.network.graphs.sensor_weights`) and its extreme eigenvalues come from
ARPACK (:func:`scipy.sparse.linalg.eigsh`): ``W`` is symmetric and doubly stochastic,
so ``rho = max(|lambda_2|, |lambda_min|)``, ``lambda_1 = 1`` being the eigenvalue of the
constant vector. ``lambda_2`` comes by shift-invert with the constant vector projected
out; ``lambda_min`` only when Gershgorin's bound ``min_i (2 w_ii - 1)`` does not already
put it within ``lambda_2``. A dense SVD of the 2,000 x 2,000 matrix took 13.6 s;
the sparse way takes well under a second at 10,000 sensors on a ring.
"""

import numpy as np

from consensus.network.graphs import rho, sensor_weights, weight_matrix

__all__ = ["DENSE_MAX_N", "graph_rho", "sparse_weight_matrix"]

#: Up to this many sensors rho comes from the dense matrix.
DENSE_MAX_N = 400
#: The shift of shift-invert, just above the spectrum's top 1 (W - sigma I is regular).
SHIFT = 1e-9


def sparse_weight_matrix(graph, *, kind: str = "metropolis"):
    """Return the consensus matrix ``W`` of a graph as a ``scipy.sparse`` CSC matrix.

    Its entries are those of :func:`consensus.network.graphs.weight_matrix` (the same per-sensor
    table, :func:`consensus.network.graphs.sensor_weights`), bit for bit.
    """
    from scipy import sparse

    n = graph.number_of_nodes()
    rows, cols, vals = [], [], []
    for i, (w_ii, w) in enumerate(sensor_weights(graph, kind)):
        rows.append(i)
        cols.append(i)
        vals.append(w_ii)
        rows.extend([i] * len(w))
        cols.extend(w)
        vals.extend(w.values())
    return sparse.csc_matrix((vals, (rows, cols)), shape=(n, n))


def graph_rho(graph, *, kind: str = "metropolis") -> float:
    """Return ``rho = ||W - 11^T / n||_2`` of a connected graph's consensus weights.

    Dense up to :data:`DENSE_MAX_N` nodes, sparse eigenvalues above (see the module).
    """
    n = graph.number_of_nodes()
    if n <= DENSE_MAX_N:
        return rho(weight_matrix(graph, kind=kind))
    W = sparse_weight_matrix(graph, kind=kind)
    lam2 = _second_eigenvalue(W)
    # Gershgorin: every eigenvalue is at least min_i (2 w_ii - 1) (rows of W sum to 1).
    floor = 2.0 * float(W.diagonal().min()) - 1.0
    if -floor <= abs(lam2):
        return abs(lam2)
    from scipy.sparse.linalg import eigsh

    lam_min = float(eigsh(W, k=1, which="SA", tol=1e-12, return_eigenvectors=False)[0])
    return max(abs(lam2), abs(lam_min))


def _second_eigenvalue(W):
    """Return the largest eigenvalue of ``W`` once the constant vector is projected out.

    Shift-invert just above 1 with the projection ``P = I - 11^T / n`` on both sides
    (``1`` is an eigenvector of ``W``, so ``P`` commutes with ``(W - sigma I)^-1``).
    """
    from scipy import sparse
    from scipy.sparse.linalg import LinearOperator, eigsh, splu

    n = W.shape[0]
    sigma = 1.0 + SHIFT
    lu = splu(sparse.csc_matrix(W - sigma * sparse.identity(n, format="csc")))

    def solve(b):
        b = np.ravel(b)
        x = lu.solve(b - b.mean())
        return x - x.mean()

    inverse = LinearOperator((n, n), matvec=solve, dtype=float)
    return float(eigsh(W, k=1, sigma=sigma, which="LM", OPinv=inverse, return_eigenvectors=False)[0])
