"""The rounds of a range run in compiled loops (optional: Numba), the numpy rounds' bits.

A range run (:mod:`consensus.vectorized.range_runs`) keeps its directed edges on a Verlet
list of candidate pairs; ``live[e]`` says which are links of the step. These loops do
what :class:`consensus.estimators.dac.DacBatch` and
:class:`consensus.estimators.flow.FlowBatch` do over
:class:`~consensus.vectorized.batched.BatchedRounds` with every message arriving, skipping
the edges that are not live, in the same order of operations:

- dac: the live neighbours of every sensor kept packed (increasing) on its candidate edges'
  places, packed again only at the ends of a link that changed; a round weighs them,
  ``w_e = 1 / (1 + max(deg_row, deg_col))``, ``w_ii = 1 - w_e1 - w_e2 - ...``, and sums ``(0 + w_ii x_i) + w_e1 x_j1 + ...`` over the live
  edges (the order of scipy's product of a CSR matrix stored own weight first, as
  :class:`~consensus.estimators.dac.DacNode` does), then adds the change of the local term;
- flow: ``A_e <- A_e + w_e x_row(e)`` with the degree last heard, ``f_e = A_e - A_reverse(e)``,
  then ``x_i <- (0 + 1 phi_i) + (-1) f_e1 + ...``.

Numba compiles them without ``fastmath`` (:func:`consensus.vectorized.compiled.fused.jitted`).
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["DacRows", "all_bridged", "column_sums", "consensus_error", "flow_round"]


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


def pack_pass(indptr, col, live, touched, every, count, near, packed):
    """Pack the live neighbours of the rows ``touched`` (every row with ``every``), increasing.

    Row ``i``'s are ``near[indptr[i]:indptr[i] + count[i]]``, at the start of its candidate
    edges' places; every other row is the previous step's (its links are).
    """
    for t in range(len(indptr) - 1 if every else len(touched)):
        i = t if every else touched[t]
        if packed[i]:
            continue
        packed[i] = True
        at = indptr[i]
        for e in range(indptr[i], indptr[i + 1]):
            if live[e]:
                near[at] = col[e]
                at += 1
        count[i] = at - indptr[i]


def dac_round_pass(indptr, count, near, degree, recip, x, first, phi_new, phi_old, sym, out, w):
    """Write one dac round into ``out`` over the packed rows (see :func:`pack_pass`).

    Row ``i``: ``w_j = recip[max(deg_i, deg_j)]`` (``recip[d] = 1 / (1 + d)``, numpy's
    division done once per degree), ``w_ii = 1 - w_1 - w_2 - ...`` in increasing neighbour
    order, then ``(0 + w_ii x_i) + w_1 x_j1 + ...`` (the order of the product of a CSR matrix
    stored own weight first), then ``(mixed + phi_i(new)) - phi_i(old)`` in round 0
    (``first``). ``w`` is room for a row's weights. ``sym``: every row of ``x`` (and of
    ``phi_new``, ``phi_old`` in round 0) is a symmetric 3 x 3 matrix, bit for bit: the entries
    below the diagonal are then the same sums of the same bits as those above, and are copied.
    """
    n, k = x.shape
    own = np.empty(n)
    for i in range(n):
        own[i] = recip[degree[i]]
    for i in range(n):
        lo, size = indptr[i], count[i]
        mine = own[i]
        a = 1.0
        for q in range(size):
            far = own[near[lo + q]]
            v = mine if mine <= far else far    # recip[max(deg_i, deg_j)]: recip decreases
            a = a - v
            w[q] = v
        if sym:     # symmetric 3D rows: the six sums of the triangle in registers, mirrored
            y0 = 0.0 + a * x[i, 0]; y1 = 0.0 + a * x[i, 1]; y2 = 0.0 + a * x[i, 2]
            y4 = 0.0 + a * x[i, 4]; y5 = 0.0 + a * x[i, 5]; y8 = 0.0 + a * x[i, 8]
            for q in range(size):
                v = w[q]
                j = np.uint64(near[lo + q])
                y0 += v * x[j, 0]; y1 += v * x[j, 1]; y2 += v * x[j, 2]
                y4 += v * x[j, 4]; y5 += v * x[j, 5]; y8 += v * x[j, 8]
            out[i, 0] = y0; out[i, 1] = y1; out[i, 2] = y2; out[i, 3] = y1; out[i, 4] = y4
            out[i, 5] = y5; out[i, 6] = y2; out[i, 7] = y5; out[i, 8] = y8
        else:
            for c in range(k):
                out[i, c] = 0.0 + a * x[i, c]
            for q in range(size):
                v = w[q]
                j = np.uint64(near[lo + q])
                for c in range(k):
                    out[i, c] = out[i, c] + v * x[j, c]
        if first:
            for c in range(k):
                out[i, c] = (out[i, c] + phi_new[i, c]) - phi_old[i, c]


def symmetric_pass(bits):
    """Return True if every row of ``bits`` (n, 9: the int64 bits of 3 x 3 matrices) is symmetric."""
    for i in range(bits.shape[0]):
        if bits[i, 1] != bits[i, 3] or bits[i, 2] != bits[i, 6] or bits[i, 5] != bits[i, 7]:
            return False
    return True


def _symmetric(rows):
    """Return True if every row (n, 9) is a symmetric 3 x 3 matrix, bit for bit (one compiled pass)."""
    return bool(fused.jitted(symmetric_pass)(np.ascontiguousarray(rows).view(np.int64)))


class DacRows:
    """The links of a range step as packed rows on the candidate edges' places (see :func:`pack_pass`), kept from step to step."""

    def __init__(self):
        self.count = self.near = None

    def update(self, edges, live, touched=None):
        """Bring the rows to the step's ``live`` edges; ``touched`` (ends of the links that changed) None: every row."""
        n, E = edges.n, len(edges.col)
        every = touched is None or self.near is None or len(self.near) != E
        if every:
            self.count, self.near = np.zeros(n, dtype=np.int64), np.zeros(E, dtype=np.int64)
            touched = np.empty(0, dtype=np.int64)
        fused.jitted(pack_pass)(edges.indptr, edges.col, live, np.ascontiguousarray(touched, dtype=np.int64), every,
                                self.count, self.near, np.zeros(n, dtype=np.bool_))

    def matrix(self, edges, degree):
        """Return ``(indptr, indices, data)`` of ``W_k`` (a CSR matrix stored own weight first), the round's weights."""
        x = np.eye(edges.n)
        W = self.round(edges, degree, x)
        at = edges.indptr
        indices = [np.concatenate([[i], self.near[at[i]:at[i] + self.count[i]]]) for i in range(edges.n)]
        indices = np.concatenate(indices)
        rows = np.repeat(np.arange(edges.n), self.count + 1)
        return np.concatenate([[0], np.cumsum(self.count + 1)]), indices, W[rows, indices]

    def round(self, edges, degree, x, phi_new=None, phi_old=None):
        """Return one round ``W_k x`` (plus ``phi_new - phi_old``, round 0's, when given)."""
        out = np.empty_like(x)
        first = phi_new is not None
        if not first:
            phi_new = phi_old = x
        sym = x.shape[1] == 9 and all(map(_symmetric, (x, phi_new, phi_old) if first else (x,)))
        fused.jitted(dac_round_pass)(edges.indptr, self.count, self.near, degree, _recip(edges.n), x, first,
                                     phi_new, phi_old, sym, out, np.empty(int(self.count.max(initial=0))))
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


def spread_pass(n_f, x, G):
    """Return ``max_i ||n x_i - G||_F^2`` over the rows ``x`` (n, 9) and ``G`` (9,); nan if a row's is.

    Each row's nine squares are added as numpy's ``add.reduce`` adds them (its pairwise sum:
    eight partial sums paired, then the ninth), so the square root of the result is
    :func:`consensus.faults.measures.consensus_errors`' largest norm to the bit.
    """
    best = 0.0
    for i in range(x.shape[0]):
        a0 = n_f * x[i, 0] - G[0]; a1 = n_f * x[i, 1] - G[1]; a2 = n_f * x[i, 2] - G[2]
        a3 = n_f * x[i, 3] - G[3]; a4 = n_f * x[i, 4] - G[4]; a5 = n_f * x[i, 5] - G[5]
        a6 = n_f * x[i, 6] - G[6]; a7 = n_f * x[i, 7] - G[7]; a8 = n_f * x[i, 8] - G[8]
        total = (((a0 * a0 + a1 * a1) + (a2 * a2 + a3 * a3)) + ((a4 * a4 + a5 * a5) + (a6 * a6 + a7 * a7))) + a8 * a8
        if not total <= best:
            if total != total:
                return total
            best = total
    return best


def consensus_error(n, x, G):
    """Return :func:`consensus.faults.measures.consensus_errors` of ``G_hat = n x`` (x (n, 9): 3D rows, every sensor alive)."""
    G = np.ascontiguousarray(G, dtype=float).reshape(-1)
    worst = fused.jitted(spread_pass)(float(n), x, G)
    return float(np.sqrt(np.float64(worst)) / np.linalg.norm(G.reshape(3, 3)))


def sums_pass(x, out):
    """Write the column sums of ``x`` (n >= 1, k) into ``out`` (k,), row after row from row 0."""
    for c in range(x.shape[1]):
        out[c] = x[0, c]
    for i in range(1, x.shape[0]):
        for c in range(x.shape[1]):
            out[c] = out[c] + x[i, c]


def column_sums(x):
    """Return ``x.sum(axis=0)`` of a C-contiguous (n, k) array in one compiled pass, numpy's bits.

    numpy reduces the outer axis of a C-contiguous array row after row (no pairwise sum
    across rows), which is the order here.
    """
    x = np.ascontiguousarray(x, dtype=float)
    if x.shape[0] == 0:
        return x.sum(axis=0)
    out = np.empty(x.shape[1])
    fused.jitted(sums_pass)(x, out)
    return out
