"""The candidate pairs and edges of a range run's Verlet list in compiled loops (optional: Numba).

A rebuild of :class:`consensus.network.verlet.VerletLinks` searches every pair within a
reach and indexes both directions of each as :class:`~consensus.vectorized.network.Edges`.
:func:`pairs_within` does the search over a grid of cells (side at least the reach, so a
pair within it lies in two neighbouring cells), row by row: the pairs ``i < j`` come out
sorted by ``i``, then ``j``, as :func:`consensus.network.proximity.pairs_within` returns
them (a superset near the reach is fine: the rule decides every candidate from its own
distance). :func:`candidate_edges` indexes the pairs by a counting sort instead of a sort.
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["candidate_edges", "pairs_within"]

#: Most cells per sensor: a sparse swarm gets cells wider than the reach, not more of them.
_CELLS_PER_SENSOR = 8


def cells_pass(x, reach2, cell, dims, order, start, xs, out):
    """Write the pairs ``i < j`` with ``sum((x_i - x_j)**2) <= reach2`` into ``out``, sorted; return their count.

    ``cell`` (n, 3) is each row's cell, ``dims`` (3,) the grid's, ``order`` the rows by cell
    id (increasing within a cell), ``start`` each cell's first place in ``order`` and ``xs``
    the rows in that order. Returns -1 if ``out`` is too short.
    """
    n, d = x.shape
    at = 0
    for i in range(n):
        first = at
        c0, c1, c2 = cell[i, 0], cell[i, 1], cell[i, 2]
        for a in range(max(c0 - 1, 0), min(c0 + 2, dims[0])):
            for b in range(max(c1 - 1, 0), min(c1 + 2, dims[1])):
                for c in range(max(c2 - 1, 0), min(c2 + 2, dims[2])):
                    k = (a * dims[1] + b) * dims[2] + c
                    lo, hi = start[k], start[k + 1]
                    while lo < hi and order[lo] <= i:      # the cell's rows above i are a tail
                        lo += 1
                    for q in range(lo, hi):
                        j = order[q]
                        total = 0.0
                        for axis in range(d):
                            dx = x[i, axis] - xs[q, axis]
                            total = total + dx * dx
                        if total <= reach2:
                            if at >= len(out):
                                return -1
                            out[at, 0] = i
                            out[at, 1] = j
                            at += 1
        for p in range(first + 1, at):           # insertion sort of the row's few columns
            v = out[p, 1]
            q = p - 1
            while q >= first and out[q, 1] > v:
                out[q + 1, 1] = out[q, 1]
                q -= 1
            out[q + 1, 1] = v
    return at


def pairs_within(x, reach, guess=0):
    """Return every pair ``i < j`` of the rows of ``x`` (n, d <= 3) within ``reach``, sorted: an (m, 2) int array.

    ``guess``: about how many pairs to expect (the output grows until they fit).
    """
    x = np.ascontiguousarray(x, dtype=float)
    n, d = x.shape
    lo, hi = (x.min(axis=0), x.max(axis=0)) if n else (np.zeros(d), np.zeros(d))
    extent = np.zeros(3)
    extent[:d] = hi - lo
    side = max(float(reach), 1e-300)
    while np.prod(np.floor(extent / side) + 1.0) > _CELLS_PER_SENSOR * max(n, 1):
        side *= 1.5
    dims = (np.floor(extent / side) + 1.0).astype(np.int64)
    cell = np.zeros((n, 3), dtype=np.int64)
    cell[:, :d] = np.minimum(((x - lo) / side).astype(np.int64), dims[:d] - 1)
    ids = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(ids, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(ids, minlength=int(np.prod(dims))))]).astype(np.int64)
    xs = x[order]
    size = max(int(guess * 1.25), 16 * n, 1024)
    while True:
        out = np.empty((size, 2), dtype=np.int64)
        m = fused.jitted(cells_pass)(x, float(reach) * float(reach), cell, dims, order, start, xs, out)
        if m >= 0:
            return out[:m].copy()
        size *= 2


def edges_pass(cand, indptr, row, col, reverse, pair, ends):
    """Fill the directed edges of the sorted pairs ``cand``: row by row, the columns below it first, then above."""
    fill = np.zeros(len(indptr) - 1, dtype=np.int64)
    for c in range(len(cand)):                   # (j, i) with i < j: row j's columns below it, increasing
        i, j = cand[c, 0], cand[c, 1]
        e = indptr[j] + fill[j]
        fill[j] += 1
        row[e], col[e], pair[e], ends[c, 1] = j, i, c, e
    for c in range(len(cand)):                   # (i, j): row i's columns above it, increasing, after those
        i, j = cand[c, 0], cand[c, 1]
        e = indptr[i] + fill[i]
        fill[i] += 1
        row[e], col[e], pair[e], ends[c, 0] = i, j, c, e
    for c in range(len(cand)):
        reverse[ends[c, 0]] = ends[c, 1]
        reverse[ends[c, 1]] = ends[c, 0]


def candidate_edges(cand, n):
    """Return ``(indptr, row, col, reverse, pair, ends)`` of the sorted pairs ``cand`` (as the numpy indexing)."""
    cand = np.ascontiguousarray(cand, dtype=np.int64).reshape(-1, 2)
    C = len(cand)
    degree = np.bincount(cand.ravel(), minlength=n)
    indptr = np.concatenate([[0], np.cumsum(degree)]).astype(np.int64)
    row, col, reverse, pair = (np.empty(2 * C, dtype=np.int64) for _ in range(4))
    ends = np.empty((C, 2), dtype=np.int64)
    fused.jitted(edges_pass)(cand, indptr, row, col, reverse, pair, ends)
    return indptr, row, col, reverse, pair, ends
