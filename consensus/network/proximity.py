"""The proximity graph: an edge between two sensors within ``radius`` of each other.

A radio range in the scenario's units, from the sensors' initial positions (as opposed
to ``random_geometric``, whose nodes are random points of the unit square that ignore
where the sensors are). Sensors ``i`` and ``j`` are neighbours when
``||x_i - x_j|| <= radius``.

Up to :data:`BRUTE_FORCE_MAX` sensors the pairs come from numpy in blocks of rows;
beyond, from ``scipy.spatial.cKDTree.query_pairs`` (the vectorized engine's 100,000
sensors), when scipy is installed. Neither imports networkx, so a sensor process learns
its neighbours cheaply.
"""

import numpy as np

__all__ = ["BRUTE_FORCE_MAX", "components", "connect_radius", "pairs_within", "proximity_edges", "proximity_pairs",
           "rounded_up"]

#: Up to this many sensors the pairs are found by numpy (blocks of rows), beyond by a k-d tree.
BRUTE_FORCE_MAX = 2000
_BLOCK = 256


def _points(positions, radius):
    x = np.asarray(positions, dtype=float)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"positions: expected an (n, d) array with n >= 1, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("positions: expected finite numbers")
    if not (isinstance(radius, (int, float)) and np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius: expected a finite number > 0, got {radius!r}")
    return x


def proximity_pairs(positions, radius: float) -> np.ndarray:
    """Return the pairs ``(i, j)``, ``i < j``, with ``||x_i - x_j|| <= radius``: an (m, 2) int array.

    Sorted by ``i``, then ``j``.

    Parameters
    ----------
    positions : array_like, shape (n, d)
        The sensors' initial positions.
    radius : float
        The radio range, in the positions' units (> 0).
    """
    return pairs_within(_points(positions, radius), radius)


def pairs_within(x, reach, *, tree_above=BRUTE_FORCE_MAX, ordered=True) -> np.ndarray:
    """Return every pair ``(i, j)``, ``i < j``, of the rows of ``x`` within ``reach``: an (m, 2) int array.

    Up to ``tree_above`` rows, numpy in blocks of rows (``sum((x_i - x_j)**2) <= reach * reach``);
    beyond, ``scipy.spatial.cKDTree.query_pairs`` (when scipy is installed; its own distances).
    ``ordered``: sorted by ``i``, then ``j`` (the blocks are; the tree's pairs are sorted).
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n > tree_above:
        try:
            from scipy.spatial import cKDTree
        except ImportError:  # pragma: no cover - scipy comes with cvxpy and filterpy
            cKDTree = None
        if cKDTree is not None:
            pairs = cKDTree(x).query_pairs(reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)
            return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if ordered else pairs
    blocks, r2 = [np.zeros((0, 2), dtype=np.int64)], reach * reach
    for start in range(0, n, _BLOCK):
        rows = x[start:start + _BLOCK]
        d2 = np.sum((rows[:, None, :] - x[None, :, :]) ** 2, axis=2)
        k, j = np.nonzero(d2 <= r2)  # row-major: sorted by i, then j
        keep = start + k < j
        blocks.append(np.column_stack([start + k[keep], j[keep]]).astype(np.int64))
    return np.concatenate(blocks)


def proximity_edges(positions, radius: float) -> list:
    """Return :func:`proximity_pairs` as a list of ``(i, j)`` tuples of ints.

    Examples
    --------
    >>> proximity_edges([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]], 2.0)
    [(0, 1), (1, 2)]
    """
    return list(map(tuple, proximity_pairs(positions, radius).tolist()))


def components(pairs, n: int) -> int:
    """Return the number of connected components of the graph of ``pairs`` on nodes ``0..n-1`` (scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    adjacency = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return int(connected_components(adjacency, directed=False)[0])


def connect_radius(positions) -> float:
    """Return the smallest radius whose proximity graph is connected.

    The longest edge of a Euclidean minimum spanning tree (0.0 for one sensor): at that
    radius every tree edge is present; below it, the tree's cut at that edge has no edge
    across. Dense distances up to :data:`BRUTE_FORCE_MAX` sensors; beyond, the tree of
    the Delaunay triangulation's edges (which contain a Euclidean minimum spanning tree).

    Parameters
    ----------
    positions : array_like, shape (n, d)
    """
    x = _points(positions, 1.0)
    n = x.shape[0]
    if n == 1:
        return 0.0
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import Delaunay
    from scipy.spatial.distance import pdist, squareform

    if n <= BRUTE_FORCE_MAX:
        # zero distances (two sensors at one place) would read as "no edge": lift them
        d = squareform(np.maximum(pdist(x), np.finfo(float).tiny))
        return float(minimum_spanning_tree(d).data.max())
    simplices = Delaunay(x, qhull_options="QJ").simplices
    corners = simplices.shape[1]
    pairs = np.concatenate([simplices[:, [a, b]] for a in range(corners) for b in range(a + 1, corners)])
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)  # a sparse matrix would sum duplicates
    length = np.maximum(np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1), np.finfo(float).tiny)
    tree = minimum_spanning_tree(coo_matrix((length, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr())
    return float(tree.data.max())


def rounded_up(value: float, digits: int = 6) -> str:
    """Return ``value`` with ``digits`` significant digits, rounded up (a radius that still connects).

    Examples
    --------
    >>> rounded_up(1.4142135623730951)
    '1.41422'
    """
    text = f"{value:.{digits}g}"
    if float(text) >= value:
        return text
    exponent = int(np.floor(np.log10(abs(value)))) - digits + 1
    return f"{float(text) + 10.0 ** exponent:.{digits}g}"
