"""The network side of a range run on arrays: :class:`BatchedRounds` over links that change every step.

The directed edges are those of the candidate pairs of a
:class:`~consensus.network.verlet.VerletLinks` (both directions of each, sorted by
(row, col), :func:`candidate_edges`); ``live`` marks the links of the step among the
sensors alive. A step's changes (:meth:`RangeRounds.relink`) are what the per-sensor
nodes do with ``forget`` and ``admit``: an edge that went down leaves every sum (flow drops
``A_ij`` and ``f_ij`` at both ends, dac its neighbour), one that came up starts afresh
(no running sum, no flow, nothing heard: ``sent = flows = 0``) with the far end's degree
of the step as the degree heard. The weights are Metropolis from the degrees heard, as in
every run that survives faults. A rebuild of the candidates carries every edge's state
over to the new edges (:meth:`RangeRounds.rebase`).

With every sensor alive, no loss and Numba, the rounds run in the compiled loops of
:mod:`consensus.vectorized.compiled.range_rounds` (the same bits); else in the batch's
numpy rounds.
"""

import numpy as np

from consensus.vectorized.batched import BatchedRounds
from consensus.vectorized.network import Edges

__all__ = ["RangeRounds", "candidate_edges"]

#: The per-edge arrays of each batch that a rebuild carries over and a new link clears.
_EDGE_STATE = {"FlowBatch": ("sent", "flows"), "DacBatch": ("last", "heard")}


def candidate_edges(cand, n, compiled=False):
    """Return ``(edges, pair, ends)``: the :class:`Edges` of the pairs ``cand`` (C, 2), each edge's pair, each pair's two edges.

    ``ends[c]`` is ``[edge (i, j), edge (j, i)]`` of pair ``c = (i, j)``. ``compiled``: by the
    counting sort of :func:`consensus.vectorized.compiled.range_cells.candidate_edges` (the
    same arrays).
    """
    if compiled:
        from consensus.vectorized.compiled import range_cells

        indptr, row, col, reverse, pair, ends = range_cells.candidate_edges(cand, n)
        return Edges(n, row, col, indptr, reverse), pair, ends
    C = len(cand)
    src = np.concatenate([cand[:, 0], cand[:, 1]])
    dst = np.concatenate([cand[:, 1], cand[:, 0]])
    order = np.argsort(src * n + dst, kind="stable")
    row, col = src[order], dst[order]
    position = np.empty(2 * C, dtype=np.int64)
    position[order] = np.arange(2 * C)
    partner = np.where(order < C, order + C, order - C)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=n))])
    ends = np.column_stack([position[:C], position[C:]])
    return Edges(n, row, col, indptr, position[partner]), order % C if C else order, ends


class RangeRounds(BatchedRounds):
    """:class:`BatchedRounds` over the candidate edges of ``links``, its live edges the step's links.

    Parameters
    ----------
    estimator, setup, params, phi, loss, seed, compiled
        As for :class:`BatchedRounds` (``setup.robust`` must be True).
    links : consensus.network.verlet.VerletLinks
        At step 0.
    """

    def __init__(self, estimator, links, setup, params, phi, *, loss=0.0, seed=0, compiled=False):
        edges, self.pair, self.ends = candidate_edges(links.cand, links.n, compiled)
        super().__init__(estimator, edges, setup, params, phi, loss=loss, seed=seed, compiled=compiled)
        self.state = _EDGE_STATE.get(type(self.batch).__name__, ())
        if self.state == _EDGE_STATE["DacBatch"] and self.loss <= 0.0:
            self.state = ()     # every live edge's x_j arrives every round: nothing held is ever read
        self.live = links.up[self.pair].copy()
        self._follow()
        self.deg_heard = self.degree[edges.col].copy()
        self.batch.forget(self)
        self._W, self._touched = None, []      # the compiled rounds' links (DacRows), the rows near a change
        self._bearings = None                  # the fused step's bearings at the positions it wrote

    def _fast(self):
        return self.compiled and self.loss <= 0.0 and len(self.idx) == self.n and type(self.batch).__name__ in _EDGE_STATE

    def directed(self, pairs):
        """Return the directed edges (both directions) of the candidate pair indices ``pairs``."""
        return self.ends[pairs].ravel()

    def relink(self, links, added, removed, old_of_new=None):
        """Take the step's links from ``links`` (after its ``advance``, which returned the arguments)."""
        if old_of_new is not None:
            self.live[self.directed(removed)] = False
            self.rebase(links, old_of_new)
            self.live = links.up[self.pair] & self.alive[self.edges.row] & self.alive[self.edges.col]
            self._follow()
        else:       # only the changed edges: their ends' degrees move by one
            removed = removed[self.live[self.ends[removed, 0]]]     # a departure took the others down already
            self.live[self.directed(removed)] = False
            self.live[self.directed(added)] = True
            degree = self.degree.copy()
            np.subtract.at(degree, links.cand[removed].ravel(), 1)
            np.add.at(degree, links.cand[added].ravel(), 1)
            self.degree, self._heard_at, self._M_heard = degree, None, None
            self._touched.append(links.cand[np.concatenate([added, removed])].ravel())
        if old_of_new is not None:
            self._W = None
        fresh = self.directed(added)
        for name in self.state:
            getattr(self.batch, name)[fresh] = 0
        self.deg_heard[fresh] = self.degree[self.edges.col[fresh]]
        if not self._fast():
            self.batch.forget(self)

    def still_connected(self, pairs):
        """Return True if every pair ``(i, j)`` of ``pairs`` has a common neighbour among the live edges.

        Then a graph that was connected before those links went down still is (each one is
        replaced by a path of two). False says nothing: check the whole graph.
        """
        if not len(pairs) or not self.compiled:
            return not len(pairs)
        from consensus.vectorized.compiled import range_rounds

        return range_rounds.all_bridged(self.edges, self.live, np.ascontiguousarray(pairs, dtype=np.int64))

    def rebase(self, links, old_of_new):
        """Carry every edge's state over to the edges of the rebuilt candidates ``links.cand``."""
        old_edges, old_pair = self.edges, self.pair
        self.edges, self.pair, self.ends = candidate_edges(links.cand, links.n, self.compiled)
        if not self.state and self.loss <= 0.0 and type(self.batch).__name__ == "DacBatch":
            # dac with every message arriving: each round hears every live edge's degree and x_j
            # before reading them, so nothing held is carried; the arrays only take the new size
            E = len(self.edges.col)
            self.deg_heard = self.degree[self.edges.col]
            self.batch.last, self.batch.heard = np.zeros((E,) + self.batch.last.shape[1:]), np.zeros(E, dtype=bool)
            return
        old_of_pair = np.full(len(old_pair) // 2 + 1, -1, dtype=np.int64)   # old pair -> its edge (i, j), i < j
        first = old_edges.row < old_edges.col
        old_of_pair[old_pair[first]] = np.flatnonzero(first)
        src = old_of_new[self.pair]
        kept = src >= 0
        e_old = old_of_pair[src[kept]]
        e_old = np.where(self.edges.row[kept] < self.edges.col[kept], e_old, old_edges.reverse[e_old])
        self.deg_heard = _carried(self.deg_heard, kept, e_old)
        for name in _EDGE_STATE.get(type(self.batch).__name__, ()):
            old = getattr(self.batch, name)
            if name in self.state:
                setattr(self.batch, name, _carried(old, kept, e_old))
            else:                                           # never read: only its size follows
                setattr(self.batch, name, np.zeros((len(kept),) + old.shape[1:], dtype=old.dtype))

    def depart(self, k):
        """Sensor ``k`` takes no part from now on (its links go down for good; the split check is the run's)."""
        self.alive[k] = False
        self.live &= self.alive[self.edges.row] & self.alive[self.edges.col]
        self._follow()
        self._W, self._touched = None, []
        self.batch.forget(self)

    def round(self, k, r):
        """Run round ``r`` of step ``k`` (compiled when :meth:`_fast`, else :meth:`BatchedRounds.round`)."""
        batch = self.batch
        if not self._fast():
            return super().round(k, r)
        from consensus.vectorized.compiled import range_rounds

        if type(batch).__name__ == "FlowBatch":
            batch.x = range_rounds.flow_round(self.edges, self.live, self.degree, self.deg_heard, batch.sent,
                                              batch.flows, batch.x, batch.phi)
        else:
            batch.x = self._rows().round(self.edges, self.degree, batch.x, *((batch._new, batch._old) if r == 0 else ()))

    def _rows(self):
        """Return the compiled rounds' :class:`~consensus.vectorized.compiled.range_rounds.DacRows`, brought to the step's links."""
        from consensus.vectorized.compiled import range_rounds

        if self._W is None:
            self._W = range_rounds.DacRows()
            self._W.update(self.edges, self.live)
        elif self._touched:
            self._W.update(self.edges, self.live, np.concatenate(self._touched))
        self._touched = []
        return self._W

    def fused_step(self, kernel, s, phi):
        """Return ``(s, phi, x, bad, range)`` of the move and round 0 in one compiled pass, or None where it does not apply.

        It applies to dac on the compiled rounds in 3D (``kernel`` the move's ``FlowKernel``)
        with every ``x_i`` and ``phi_i`` a symmetric matrix
        (:func:`consensus.vectorized.compiled.range_step.step_pass`).
        """
        x = self.batch.x
        if not (self._fast() and type(self.batch).__name__ == "DacBatch" and x.shape[1] == 9 and s.shape[1] == 3):
            return None
        from consensus.vectorized.compiled import range_rounds, range_step

        if not (range_rounds._symmetric(x) and range_rounds._symmetric(phi)):
            return None
        rows = self._rows()
        if self._bearings is None:
            self._bearings = range_step.Bearings(self.n)
        return range_step.step(kernel, rows, self.edges, self.degree, range_rounds._recip(self.n), s, x, phi,
                               self._bearings)


def _carried(old, kept, e_old):
    """Return a new per-edge array: ``old[e_old]`` on the ``kept`` edges, zero on the others."""
    out = np.zeros((len(kept),) + old.shape[1:], dtype=old.dtype)
    out[kept] = old[e_old]
    return out
