"""The rounds of a range run in compiled loops (optional: Numba), the numpy rounds' bits.

A range run (:mod:`consensus.vectorized.range_runs`) keeps its directed edges on a Verlet
list of candidate pairs; ``live[e]`` says which are links of the step. These loops do
what :class:`consensus.estimators.dac.DacBatch` and
:class:`consensus.estimators.flow.FlowBatch` do over
:class:`~consensus.vectorized.batched.BatchedRounds` with every message arriving, skipping
the edges that are not live, in the same order of operations:

- dac: ``W_k`` kept as weights on the candidate edges, ``w_e = 1 / (1 + max(deg_row, deg_col))``,
  ``w_ii = 1 - w_e1 - w_e2 - ...`` (neighbours increasing), computed again only in the rows
  near a link that changed; a round sums ``(0 + w_ii x_i) + w_e1 x_j1 + ...`` over the live
  edges (the order of scipy's product of a CSR matrix stored own weight first, as
  :class:`~consensus.estimators.dac.DacNode` does), then adds the change of the local term;
- flow: ``A_e <- A_e + w_e x_row(e)`` with the degree last heard, ``f_e = A_e - A_reverse(e)``,
  then ``x_i <- (0 + 1 phi_i) + (-1) f_e1 + ...``.

Numba compiles them without ``fastmath`` (:func:`consensus.vectorized.compiled.fused.jitted`).
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["DacWeights", "all_bridged", "flow_round"]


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


def dac_weights_pass(indptr, col, live, degree, recip, touched, w, w_own, dirty):
    """Write the Metropolis weights of the rows that can have changed into ``w`` (E,) and ``w_own`` (n,).

    ``w[e] = recip[max(deg_i, deg_j)]`` on the live edges with ``recip[d] = 1 / (1 + d)`` (the
    same division, done once per degree) and ``w_own[i] = 1 - w_e1 - w_e2 - ...`` in
    increasing neighbour order. A row is computed where ``dirty`` is set on entry (every row,
    for weights built anew), for the sensors ``touched`` (ends of a link that changed) and
    for their neighbours; the others are the previous step's (their links and their
    neighbours' degrees are).
    """
    for t in range(len(touched)):
        i = touched[t]
        dirty[i] = True
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                dirty[col[e]] = True
    n = len(indptr) - 1
    for i in range(n):
        if not dirty[i]:
            continue
        mine = degree[i]
        w_ii = 1.0
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                far = degree[col[e]]
                v = recip[mine if mine >= far else far]
                w_ii = w_ii - v
                w[e] = v
        w_own[i] = w_ii


def dac_round_pass(indptr, col, live, w, w_own, x, first, phi_new, phi_old, out):
    """Write one dac round into ``out``: ``(0 + w_ii x_i) + w_e1 x_j1 + ...`` (the CSR product's order), then
    ``(mixed + phi_i(new)) - phi_i(old)`` in round 0 (``first``)."""
    n, k = x.shape
    for i in range(n):
        for c in range(k):
            out[i, c] = 0.0 + w_own[i] * x[i, c]
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                v = w[e]
                j = np.uint64(col[e])
                for c in range(k):
                    out[i, c] = out[i, c] + v * x[j, c]
        if first:
            for c in range(k):
                out[i, c] = (out[i, c] + phi_new[i, c]) - phi_old[i, c]


class DacWeights:
    """``W_k`` of a range step as weights on the candidate edges (see :func:`dac_weights_pass`), kept from step to step."""

    def __init__(self):
        self.w = self.w_own = None

    def update(self, edges, live, degree, touched=None):
        """Bring the weights to the step's ``live`` edges and ``degree``; ``touched`` None: every row anew."""
        n = edges.n
        if touched is None or self.w is None or len(self.w) != len(edges.col):
            self.w, self.w_own = np.zeros(len(edges.col)), np.ones(n)
            touched, dirty = np.empty(0, dtype=np.int64), np.ones(n, dtype=np.bool_)
        else:
            dirty = np.zeros(n, dtype=np.bool_)
        fused.jitted(dac_weights_pass)(edges.indptr, edges.col, live, degree, _recip(n),
                                       np.ascontiguousarray(touched, dtype=np.int64), self.w, self.w_own, dirty)

    def round(self, edges, live, x, phi_new=None, phi_old=None):
        """Return one round ``W_k x`` (plus ``phi_new - phi_old``, round 0's, when given)."""
        out = np.empty_like(x)
        first = phi_new is not None
        if not first:
            phi_new = phi_old = x
        fused.jitted(dac_round_pass)(edges.indptr, edges.col, live, self.w, self.w_own, x, first, phi_new, phi_old,
                                     out)
        return out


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
