"""The event-triggered and compressed form under ``[faults]`` on arrays: every sensor at once.

:class:`SparseBatch` is :class:`consensus.estimators.sparse.SparseNode` for every row, run
by the network side on arrays (:class:`~consensus.vectorized.batched.BatchedRounds`), as
the runs with faults of :mod:`consensus.vectorized.faults` run every batch: Metropolis
weights from the degrees heard, and a departure that takes the sensor's edges out of every
sum. Every message arrives (lost messages are refused with these rounds), so the copy a
sensor holds of a neighbour is that neighbour's public copy, row ``col[e]`` of
``public``. A round: the sensors alive whose state moved by more than the trigger make it
(or its compressed change) their public copy; every live directed edge ``e = (i, j)``
accumulates ``f_e <- f_e + w_e (xhat_i - xhat_j)``; then ``x_i = phi_i - f_e1 - f_e2 - ...``
over ``i``'s live edges, neighbours increasing, one neighbour slot at a time. The same
operations in the same order as the nodes, so positions and ``G_hat`` are the reference
engine's bits. What is sent is counted in :attr:`SparseBatch.traffic` as the reference
engine counts it (a skip is an empty message).
"""

import numpy as np

from consensus.estimators.batch import Batch
from consensus.estimators.sparse import level
from consensus.network.compress import Packed
from consensus.network.traffic import Traffic, message_bytes
from consensus.vectorized.sparse import _deadband, _publish

__all__ = ["SparseBatch"]


class SparseBatch(Batch):
    """Every sensor of a sparse form at once: public copies (n, k), flows on the directed edges (E, k).

    Parameters
    ----------
    phi : ndarray, shape (n, k)
        Every sensor's initial local term (full d * d rows).
    net : BatchedRounds
    trigger, codec, feedback, shape
        As :class:`~consensus.estimators.sparse.SparseNode`'s.
    """

    def __init__(self, phi, net, trigger, codec=None, feedback=True, shape=(0.0, 0.0, 0.0)):
        self.phi, self.x = phi, phi.copy()
        self.public, self.flows = np.zeros_like(phi), None
        self.trigger, self.codec, self.feedback, self.shape = float(trigger), codec, feedback, tuple(shape)
        self.t = 0
        #: The round messages sent so far (cumulative by step once the caller closes each step).
        self.traffic = Traffic()
        self.forget(net)

    def forget(self, net):
        """Rebuild the neighbour slots over the live edges (a departed sensor's edges drop out)."""
        edges = net.edges
        live = np.flatnonzero(net.live)
        rows = edges.row[live]
        first = np.searchsorted(rows, rows, side="left")       # edges are sorted by (row, col)
        rank = np.arange(len(live)) - first
        self.slots = [(rows[rank == s], live[rank == s]) for s in range(int(rank.max(initial=-1)) + 1)]

    def inject(self, phi_new, phi_old):
        self.phi = phi_new

    def message(self, r, net):
        trigger = level(self.trigger, self.shape, self.t)
        self.t += 1
        alive = net.alive
        self.public, size, count = _publish(self.x, self.public, trigger, self.codec, self.feedback, alive)
        n_alive = int(alive.sum())
        self.traffic.messages += n_alive
        self.traffic.bytes += size + (n_alive - count) * message_bytes(None)
        return self.public

    def update(self, r, net, sent, arrived):
        edges = net.edges
        step = net.heard_weights()[:, None] * _deadband(sent, edges.row, edges.col, self.shape[2])
        self.flows = step if self.flows is None else self.flows + step
        x = self.phi.copy()
        for who, e in self.slots:
            x[who] = x[who] - self.flows[e]
        self.x = net.keep(self.x, x)


class LossyBatch(SparseBatch):
    """Every sensor of the event-triggered form under loss at once (:mod:`consensus.estimators.sparse_loss`).

    Rows ``public`` and ``total`` (``xhat_i``, ``B_i``); on the directed edges ``e = (i, j)``
    sensor ``i``'s copy of ``xhat_j`` and estimate of ``B_j``, whether it doubts them, and the
    weight ``1 / (1 + max(d_i, d_j))`` of the degrees at the start; ``asked``: who sends next
    round whatever its state. The same operations in the same order as
    :class:`~consensus.estimators.sparse_loss.LossySparseNode`.
    """

    def __init__(self, phi, net, trigger, shape=(0.0, 0.0, 0.0), codec=None, feedback=True):
        super().__init__(phi, net, trigger, codec, feedback, shape)
        edges = net.edges
        E, degree = len(edges.row), edges.degree
        self.total = np.zeros_like(phi)
        self.copies, self.sums = np.zeros((E, phi.shape[1])), np.zeros((E, phi.shape[1]))
        self.doubt, self.asked = np.zeros(E, dtype=bool), np.zeros(len(phi), dtype=bool)
        self.w = (1.0 / (1.0 + np.maximum(degree[edges.row], degree[edges.col])))[:, None]
        self.size = message_bytes([0.0] * (2 * phi.shape[1] + 1))

    def message(self, r, net):
        trigger = level(self.trigger, self.shape, self.t)
        self.t += 1
        alive, live, row = net.alive, net.live, net.edges.row
        flag = np.bincount(row[live & self.doubt], minlength=len(alive)) > 0
        forced = (self.asked | flag) & alive
        self.asked = np.zeros_like(self.asked)
        if self.codec is None or trigger > 0.0:
            change = np.max(np.abs(self.x - self.public), axis=1, initial=0.0)
            moved = change > trigger * np.max(np.abs(self.public), axis=1, initial=0.0)
        else:
            moved = np.ones(len(alive), dtype=bool)
        if self.codec is None:
            absolute, packed = (moved | forced) & alive, np.zeros(len(alive), dtype=bool)
            self.public = np.where((moved & alive)[:, None], self.x, self.public)
            size, delta = 0, None
        else:
            absolute, packed = forced, moved & alive & ~forced
            self.public = np.where(absolute[:, None], self.x, self.public)
            size, delta = self._compress(packed)
        self.total = self.total + self.public
        self.traffic.messages += int(alive.sum())
        self.traffic.bytes += self.size * int(absolute.sum()) + size
        return absolute, packed, delta, flag

    def _compress(self, rows):
        """Send the compressed change (or state) of ``rows``: return its bytes and every row's decoded change."""
        public, codec, width = self.public.copy(), self.codec, self.x.shape[1]
        delta, size = np.zeros_like(public), 0
        for i in np.flatnonzero(rows):
            data = codec.encode(self.x[i] - public[i] if self.feedback else self.x[i])
            delta[i] = codec.decode(data, width)
            public[i] = public[i] + delta[i] if self.feedback else delta[i]
            size += message_bytes(Packed(data))
        self.public = public
        return size, delta

    def update(self, r, net, sent, arrived):
        absolute, packed, delta, flag = sent
        edges, live = net.edges, net.live
        row, col = edges.row, edges.col
        got = arrived & absolute[col]
        self.copies[got], self.sums[got] = self.public[col[got]], self.total[col[got]]
        change = arrived & packed[col]                              # the copy follows a compressed change
        if change.any():
            self.copies[change] = self.copies[change] + delta[col[change]] if self.feedback else delta[col[change]]
        on = live & ~got                                            # a skip, a change or a lost message
        self.sums[on] = self.sums[on] + self.copies[on]
        self.doubt = (self.doubt | (live & ~arrived)) & ~got
        self.asked[row[got & flag[col]]] = True
        flows = self.w * (self.total[row] - self.sums)
        x = self.phi.copy()
        for who, e in self.slots:
            x[who] = x[who] - flows[e]
        self.x = net.keep(self.x, x)
