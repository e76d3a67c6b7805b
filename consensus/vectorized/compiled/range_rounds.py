"""The rounds of a range run in compiled loops (optional: Numba), the numpy rounds' bits.

A range run (:mod:`consensus.vectorized.range_runs`) keeps its directed edges on a Verlet
list of candidate pairs; ``live[e]`` says which are links of the step. These loops do
what :class:`consensus.estimators.dac.DacBatch` and
:class:`consensus.estimators.flow.FlowBatch` do over
:class:`~consensus.vectorized.batched.BatchedRounds` with every message arriving, skipping
the edges that are not live, in the same order of operations:

- dac: ``w_e = 1 / (1 + max(deg_row, deg_col))``, ``w_ii = 1 - w_e1 - w_e2 - ...`` (neighbours
  increasing), ``x_i <- (0 + w_ii x_i) + w_e1 x_j1 + ...`` and, in round 0,
  ``(... + phi_i(new)) - phi_i(old)``;
- flow: ``A_e <- A_e + w_e x_row(e)`` with the degree last heard, ``f_e = A_e - A_reverse(e)``,
  then ``x_i <- (0 + 1 phi_i) + (-1) f_e1 + ...``.

Numba compiles them without ``fastmath`` (:func:`consensus.vectorized.compiled.fused.jitted`).
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["all_bridged", "dac_round", "decide", "decide_for", "flow_round"]


def dac_pass(indptr, col, live, degree, x, phi_new, phi_old, first, x_new):
    """Write one dac round of every sensor into ``x_new`` (``first``: round 0 adds the change of phi)."""
    n, k = x.shape
    for i in range(n):
        mine = degree[i]
        w_ii = 1.0
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                far = degree[np.uint64(col[e])]
                w_ii = w_ii - 1.0 / (1.0 + (mine if mine >= far else far))
        for c in range(k):
            x_new[i, c] = 0.0 + w_ii * x[i, c]
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                j = np.uint64(col[e])
                far = degree[j]
                w = 1.0 / (1.0 + (mine if mine >= far else far))
                for c in range(k):
                    x_new[i, c] = x_new[i, c] + w * x[j, c]
        if first:
            for c in range(phi_new.shape[1]):
                x_new[i, c] = (x_new[i, c] + phi_new[i, c]) - phi_old[i, c]


def flow_pass(indptr, row, col, reverse, live, degree, deg_heard, sent, flows, x, phi, x_new):
    """Do one flow round with every message arriving on the live edges; write ``x_new``."""
    n, k = x.shape
    E = len(row)
    for e in range(E):
        if live[e]:
            i = np.uint64(row[e])
            heard = deg_heard[e]
            mine = degree[i]
            w = 1.0 / (1.0 + (mine if mine >= heard else heard))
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


def dac_round(edges, live, degree, x, phi_new, phi_old, first):
    """Return the ``x`` after one compiled dac round (see :func:`dac_pass`)."""
    x_new = np.empty_like(x)
    fused.jitted(dac_pass)(edges.indptr, edges.col, live, degree, x, phi_new, phi_old, bool(first), x_new)
    return x_new


def flow_round(edges, live, degree, deg_heard, sent, flows, x, phi):
    """Return the ``x`` after one compiled flow round (``deg_heard``, ``sent``, ``flows`` updated in place)."""
    x_new = np.empty_like(x)
    fused.jitted(flow_pass)(edges.indptr, edges.row, edges.col, edges.reverse, live, degree, deg_heard, sent, flows,
                            x, phi, x_new)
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


def decide_pass(s, cand, was, r2, R2, alive, up, changed):
    """Decide the rule on every candidate (``pairs_d2``'s arithmetic); return (changed count, links up)."""
    d = s.shape[1]
    m = 0
    count = 0
    for c in range(len(cand)):
        i, j = cand[c, 0], cand[c, 1]
        total = 0.0
        for a in range(d):
            dx = s[i, a] - s[j, a]
            total = total + dx * dx
        u = (total <= r2 or (was[c] and total <= R2)) and alive[i] and alive[j]
        up[c] = u
        if u:
            count += 1
        if u != was[c]:
            changed[m] = c
            m += 1
    return m, count


def decide(s, cand, was, r2, R2, alive):
    """Return ``(up, changed, links up)`` of the range rule on the candidates (see :class:`~consensus.network.verlet.VerletLinks`)."""
    up = np.empty(len(cand), dtype=bool)
    changed = np.empty(len(cand), dtype=np.int64)
    m, count = fused.jitted(decide_pass)(np.ascontiguousarray(s), cand, was, float(r2), float(R2), alive, up,
                                         changed)
    return up, changed[:m], int(count)


def decide_for(n):
    """Return :func:`decide`, or None where the numpy decision runs (the conditions of :func:`~consensus.vectorized.compiled.fused.kernel_for`)."""
    if n < fused.MIN_SENSORS or not fused.enabled():
        return None
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    return decide
