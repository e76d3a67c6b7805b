"""``network.weights = "optimal"``: the fastest-mixing symmetric weights of a graph.

Xiao & Boyd ("Fast linear iterations for distributed averaging", 2004) choose one weight
``w_e`` per edge, ``W = I - sum_e w_e a_e a_e^T`` (``a_e = e_u - e_v``; so W is symmetric
with the graph's sparsity and ``W 1 = 1``), to minimise ``rho = ||W - 11^T / n||_2``, a
semidefinite program. Weights may be negative.

How it is solved, by size:

* **closed form** for the complete graph, the star, the path and the cycle (any n): the
  complete graph, the star and the cycle are edge-transitive, so an optimum is uniform
  (average an optimum over the automorphisms: rho is convex), and the best uniform weight
  is Xiao & Boyd's best constant ``alpha = 2 / (lambda_2(L) + lambda_n(L))``; for the path
  the uniform 1/2 is optimal (Boyd, Diaconis, Sun & Xiao 2006; the SDP agrees, tested);
* **the SDP** (cvxpy, solver CLARABEL) for any other graph of at most
  :data:`SDP_MAX_NODES` nodes (measured 0.1-0.2 s at n = 24, 0.4-1.3 s at 32, 6-24 s at 40,
  about a minute at 100 on this 2-core machine: the PSD cones have n(n + 1) / 2 entries);
* **a fallback** above that, with a message: the best-constant weights when their rho is
  below Metropolis' (up to :data:`FALLBACK_EIG_MAX_NODES` nodes, a dense eigen-solve),
  Metropolis otherwise.

Closed-form and SDP weights are rounded to multiples of :data:`consensus.network.spectrum.QUANTUM`
(2^-30, below the solver's accuracy), so ``w_ii = 1 - sum_j w_ij`` is exact in floating
point; Metropolis weights are ``1 / (1 + max(deg_u, deg_v))`` as in
:func:`consensus.network.graphs.local_weights`, bit for bit.
"""

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from consensus.network.metropolis import metropolis_weight
from consensus.network.spectrum import canonical, fingerprint

__all__ = ["FALLBACK_EIG_MAX_NODES", "OptimalWeights", "SDP_MAX_NODES", "SOLVER",
           "closed_form_weight", "optimal_weights", "sdp_edge_weights"]

#: Largest graph (nodes) for which the SDP is solved.
SDP_MAX_NODES = 24
#: Largest graph for which the fallback compares best-constant with Metropolis weights.
FALLBACK_EIG_MAX_NODES = 2000
#: A solver that cvxpy ships.
SOLVER = "CLARABEL"


@dataclass(frozen=True)
class OptimalWeights:
    """One weight per edge and how they were found.

    Attributes
    ----------
    n : int
    edges : tuple of (int, int)
        ``u < v``, sorted.
    values : tuple of float
        ``w_uv`` of each edge.
    method : str
        ``"closed form (cycle)"``, ``"sdp (CLARABEL)"``, ``"fallback (metropolis)"``, ...
    message : str
        Empty when the weights are optimal; otherwise why not, naming the rule used.
    """

    n: int
    edges: tuple
    values: tuple
    method: str
    message: str = ""
    _adjacent: list = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        adjacent = [{} for _ in range(self.n)]
        for (u, v), w in zip(self.edges, self.values):
            adjacent[u][v] = w
            adjacent[v][u] = w
        object.__setattr__(self, "_adjacent", [dict(sorted(a.items())) for a in adjacent])

    @property
    def optimal(self) -> bool:
        """Return True when the weights solve the SDP (closed form or solver)."""
        return not self.message

    def local(self, i: int) -> tuple[float, dict]:
        """Return sensor ``i``'s ``(w_ii, {j: w_ij})``, neighbours in increasing order."""
        w = dict(self._adjacent[i])
        w_ii = 1.0
        for j in w:
            w_ii -= w[j]
        return w_ii, w

    def matrix(self) -> np.ndarray:
        """Return W, shape (n, n), with exactly the entries of :meth:`local`."""
        W = np.zeros((self.n, self.n))
        for i in range(self.n):
            w_ii, w = self.local(i)
            W[i, i] = w_ii
            for j, w_ij in w.items():
                W[i, j] = w_ij
        return W

    def fingerprint(self) -> str:
        """Return 16 hex digits fixed by the weights' bits (for agents to compare)."""
        return fingerprint(self.values)


def optimal_weights(edges, n: int) -> OptimalWeights:
    """Return the fastest-mixing symmetric weights of the connected graph ``(edges, n)``.

    Computed once per process for a graph (cached); deterministic.

    Parameters
    ----------
    edges : iterable of (int, int)
        Undirected edges between nodes ``0..n-1`` (the graph must be connected).
    n : int

    Examples
    --------
    >>> ow = optimal_weights([(0, 1), (1, 2)], 3)
    >>> ow.method, ow.values
    ('closed form (path)', (0.5, 0.5))
    """
    n = int(n)
    canon = tuple(sorted({(min(int(u), int(v)), max(int(u), int(v))) for u, v in edges}))
    for u, v in canon:
        if u == v or not 0 <= u < v < n:
            raise ValueError(f"optimal_weights: ({u}, {v}) is not an edge between two of the nodes 0..{n - 1}")
    if n > 1 and len(canon) < n - 1:
        raise ValueError(f"optimal_weights: {len(canon)} edges cannot connect {n} nodes")
    return _solve(canon, n)


@lru_cache(maxsize=32)
def _solve(edges, n):
    closed = closed_form_weight(edges, n)
    if closed is not None:
        alpha, name = closed
        return OptimalWeights(n, edges, tuple(canonical(alpha) for _ in edges), f"closed form ({name})")
    if n <= SDP_MAX_NODES:
        try:
            values = sdp_edge_weights(edges, n)
        except (ImportError, ValueError) as exc:
            return _fallback(edges, n, f"the SDP failed ({exc})")
        return OptimalWeights(n, edges, tuple(canonical(v) for v in values), f"sdp ({SOLVER})")
    return _fallback(edges, n, f"the SDP is solved up to {SDP_MAX_NODES} sensors only (n = {n})")


def closed_form_weight(edges, n: int) -> tuple | None:
    """Return ``(alpha, name)``, the optimal uniform weight, for the graphs that have one, else None.

    The graph is recognised by its structure (connected): complete, star (n >= 3), path,
    cycle (n >= 4); a path of 3 is named a path.

    Examples
    --------
    >>> closed_form_weight(((0, 1), (0, 2), (0, 3)), 4)
    (0.4, 'star')
    """
    m = len(edges)
    degrees = [0] * n
    for u, v in edges:
        degrees[u] += 1
        degrees[v] += 1
    if m == n * (n - 1) // 2:
        return 1.0 / n, "complete"
    if m == n - 1 and max(degrees) <= 2:
        return 0.5, "path"
    if m == n - 1 and max(degrees) == n - 1:
        return 2.0 / (n + 1.0), "star"
    if m == n and all(d == 2 for d in degrees):
        lam_2 = 2.0 - 2.0 * math.cos(2.0 * math.pi / n)
        lam_n = 4.0 if n % 2 == 0 else 2.0 + 2.0 * math.cos(math.pi / n)
        return 2.0 / (lam_2 + lam_n), "cycle"
    return None


def sdp_edge_weights(edges, n: int) -> tuple:
    """Return the SDP's optimal edge weights (unrounded), one per edge of ``edges``.

    Minimises ``s`` subject to ``-s I <= I - 11^T / n - sum_e w_e a_e a_e^T <= s I``.

    Raises
    ------
    ValueError
        If the solver does not report an optimal solution.
    """
    import cvxpy as cp
    import scipy.sparse as sp

    rows, cols, vals = [], [], []
    for e, (u, v) in enumerate(edges):
        for a, b, value in ((u, u, 1.0), (v, v, 1.0), (u, v, -1.0), (v, u, -1.0)):
            rows.append(a * n + b)
            cols.append(e)
            vals.append(value)
    B = sp.csc_matrix((vals, (rows, cols)), shape=(n * n, len(edges)))
    w, s = cp.Variable(len(edges)), cp.Variable()
    M = (np.eye(n) - np.full((n, n), 1.0 / n)) - cp.reshape(B @ w, (n, n), order="C")
    problem = cp.Problem(cp.Minimize(s), [M << s * np.eye(n), M >> -s * np.eye(n)])
    try:
        problem.solve(solver=SOLVER)
    except cp.error.SolverError as exc:
        raise ValueError(f"{SOLVER}: {exc}") from None
    if problem.status != cp.OPTIMAL or w.value is None:
        raise ValueError(f"{SOLVER} status {problem.status}")
    return tuple(float(v) for v in w.value)


def _fallback(edges, n, why):
    degrees = [0] * n
    for u, v in edges:
        degrees[u] += 1
        degrees[v] += 1
    metropolis = OptimalWeights(n, edges, tuple(metropolis_weight(degrees[u], degrees[v]) for u, v in edges),
                                "fallback (metropolis)", f"network.weights: {why}; used Metropolis weights")
    if n > FALLBACK_EIG_MAX_NODES:
        return metropolis
    L = np.diag(np.array(degrees, dtype=float))
    for u, v in edges:
        L[u, v] = L[v, u] = -1.0
    lam = np.linalg.eigvalsh(L)
    alpha = canonical(2.0 / (lam[1] + lam[-1]))
    constant = OptimalWeights(n, edges, tuple(alpha for _ in edges), "fallback (best constant)",
                              f"network.weights: {why}; used the best constant weight {alpha:.6g}")
    return constant if _rate(constant.matrix()) < _rate(metropolis.matrix()) else metropolis


def _rate(W):
    n = len(W)
    return float(np.abs(np.linalg.eigvalsh(W - np.full((n, n), 1.0 / n))).max())
