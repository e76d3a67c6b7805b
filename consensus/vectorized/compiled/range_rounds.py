"""The rounds of a range run in compiled loops (optional: Numba), the numpy rounds' bits.

A range run (:mod:`consensus.vectorized.range_runs`) keeps its directed edges on a Verlet
list of candidate pairs; ``live[e]`` says which are links of the step. These loops do
what :class:`consensus.estimators.dac.DacBatch` and
:class:`consensus.estimators.flow.FlowBatch` do over
:class:`~consensus.vectorized.batched.BatchedRounds` with every message arriving, skipping
the edges that are not live, in the same order of operations:

- dac: ``W_k`` built once a step as a CSR matrix, ``w_e = 1 / (1 + max(deg_row, deg_col))``,
  ``w_ii = 1 - w_e1 - w_e2 - ...`` (neighbours increasing), stored own weight first (scipy then
  sums ``(0 + w_ii x_i) + w_e1 x_j1 + ...``, as :class:`~consensus.estimators.dac.DacNode` does);
- flow: ``A_e <- A_e + w_e x_row(e)`` with the degree last heard, ``f_e = A_e - A_reverse(e)``,
  then ``x_i <- (0 + 1 phi_i) + (-1) f_e1 + ...``.

Numba compiles them without ``fastmath`` (:func:`consensus.vectorized.compiled.fused.jitted`).
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["all_bridged", "dac_matrix", "flow_round"]


def flow_pass(indptr, row, col, reverse, live, degree, recip, deg_heard, sent, flows, x, phi, x_new):
    """Do one flow round with every message arriving on the live edges; write ``x_new``."""
    n, k = x.shape
    E = len(row)
    for e in range(E):
        if live[e]:
            i = np.uint64(row[e])
            heard = deg_heard[e]
            mine = degree[i]
            w = recip[mine if mine >= heard else heard]
            for c in range(k):
                sent[e, c] = sent[e, c] + w * x[i, c]
    for e in range(E):
        if live[e]:
            back = np.uint64(reverse[e])
            for c in range(k):
                flows[e, c] = sent[e, c] - sent[back, c]
            deg_heard[e] = degree[np.uint64(col[e])]
    for i in range(n):
        for c in range(k):
            x_new[i, c] = 0.0 + 1.0 * phi[i, c]
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                for c in range(k):
                    x_new[i, c] = x_new[i, c] + -1.0 * flows[e, c]


_RECIP = {}


def _recip(n):
    """Return ``1.0 / (1.0 + d)`` for every degree ``d`` of ``0..n`` (numpy's division: the same bits)."""
    if n not in _RECIP:
        _RECIP.clear()
        _RECIP[n] = 1.0 / (1.0 + np.arange(n + 1))
    return _RECIP[n]


def dac_matrix_pass(indptr, col, live, degree, recip, touched, old_indptr, old_indices, old_data, out_indptr,
                    indices, data, dirty):
    """Write ``W_k`` as CSR (own weight first, then the live neighbours increasing); return its entries.

    ``w_e = recip[max(deg_i, deg_j)]`` with ``recip[d] = 1 / (1 + d)`` (the same division,
    done once per degree) and ``w_ii = 1 - w_e1 - w_e2 - ...`` in increasing neighbour order.
    A row is computed where ``dirty`` is set on entry (every row, for a matrix built anew),
    for the sensors ``touched`` (ends of a link that changed) and for their neighbours; every
    other row is copied from the previous step's matrix ``old_*`` (its links and its
    neighbours' degrees are those of the previous step).
    """
    for t in range(len(touched)):
        i = touched[t]
        dirty[i] = True
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                dirty[col[e]] = True
    n = len(indptr) - 1
    at = 0
    for i in range(n):
        out_indptr[i] = at
        if not dirty[i]:
            for q in range(old_indptr[i], old_indptr[i + 1]):
                indices[at] = old_indices[q]
                data[at] = old_data[q]
                at += 1
            continue
        mine = degree[i]
        w_ii = 1.0
        start = at
        at += 1
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                j = col[e]
                far = degree[j]
                w = recip[mine if mine >= far else far]
                w_ii = w_ii - w
                indices[at] = j
                data[at] = w
                at += 1
        indices[start] = i
        data[start] = w_ii
    out_indptr[n] = at
    return at


def dac_matrix(edges, live, degree, old=None, touched=None):
    """Return ``W_k``, Metropolis of the live edges' degrees, as a CSR matrix in the agents' order (see :func:`dac_matrix_pass`).

    With ``old`` (the previous step's matrix) and ``touched`` (the sensors at either end of a
    link that changed since), only the rows that can differ are computed (:func:`dac_matrix_pass`).
    """
    import scipy.sparse as sp

    n = edges.n
    size = n + int(np.count_nonzero(live))
    indptr, indices, data = np.empty(n + 1, dtype=np.int64), np.empty(size, dtype=np.int64), np.empty(size)
    if old is None:   # every row computed; nothing to copy
        none = np.empty(0, dtype=np.int64)
        touched, prev, dirty = none, (none, none, np.empty(0)), np.ones(n, dtype=np.bool_)
    else:
        prev, dirty = (old.indptr, old.indices, old.data), np.zeros(n, dtype=np.bool_)
    fused.jitted(dac_matrix_pass)(edges.indptr, edges.col, live, degree, _recip(n),
                                  np.ascontiguousarray(touched, dtype=np.int64), *prev, indptr, indices, data, dirty)
    W = sp.csr_matrix((n, n))
    W.data, W.indices, W.indptr = data, indices, indptr    # stored as built: never sorted (the sums' order)
    return W


def flow_round(edges, live, degree, deg_heard, sent, flows, x, phi):
    """Return the ``x`` after one compiled flow round (``deg_heard``, ``sent``, ``flows`` updated in place)."""
    x_new = np.empty_like(x)
    fused.jitted(flow_pass)(edges.indptr, edges.row, edges.col, edges.reverse, live, degree, _recip(edges.n),
                            deg_heard, sent, flows, x, phi, x_new)
    return x_new


def bridged_pass(indptr, col, live, pairs, stamp):
    """Return -1 if every pair ``(i, j)`` has a common live neighbour, else the first that has none."""
    for t in range(len(pairs)):
        i, j = pairs[t, 0], pairs[t, 1]
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                stamp[col[e]] = t + 1
        found = False
        for e in range(indptr[j], indptr[j + 1]):
            if live[e] and stamp[col[e]] == t + 1:
                found = True
                break
        if not found:
            return t
    return -1


def all_bridged(edges, live, pairs):
    """Return True if every pair of ``pairs`` (m, 2) has a common neighbour over the ``live`` edges."""
    stamp = np.zeros(edges.n, dtype=np.int64)
    return fused.jitted(bridged_pass)(edges.indptr, edges.col, live, pairs, stamp) < 0
