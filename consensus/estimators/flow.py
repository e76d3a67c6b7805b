"""Estimator ``"flow"``: dynamic average consensus on edge flows with running sums.

The first-order ``"dac"`` estimator keeps the invariant ``sum_i x_i = sum_i phi_i`` only
while nothing goes wrong: a sensor that leaves takes its share of the mass with it, and
a lost message breaks the symmetry of one exchange. Both leave a permanent bias.

``"flow"`` writes the same iteration on the edges. Sensor ``i`` keeps, for every
neighbour ``j``, the running sum ``A_ij = sum_t w_ij(t) x_i(t)`` of what it has sent
towards ``j`` and the flow ``f_ij = A_ij - A_ji`` as of the last message it received from
``j``; its state is

    x_i = phi_i - sum_j f_ij.

Flows are antisymmetric by construction (``f_ij = -f_ji`` once both ends have heard each
other through the same round), so ``sum_i x_i = sum_i phi_i`` over any set of sensors
that drop their flows with the ones that left: a departure is handled by forgetting
``f_ik``. A lost message only delays the flow of one edge: the next message carries the
running sum, so nothing is lost for good (running-sum consensus). Without faults it is
the ``"dac"`` iteration, ``x_i(r+1) - x_i(r) = dphi_i - sum_j w_ij (x_i(r) - x_j(r))``,
up to round-off.
"""

from operator import add, sub

import numpy as np

from consensus.estimators.base import Estimator, Node
from consensus.estimators.batch import Batch

__all__ = ["FLOW", "Flow", "FlowBatch", "FlowNode"]


class FlowNode(Node):
    """One sensor of estimator "flow": its running sums ``A_ij`` and flows ``f_ij``, on plain floats.

    Round ``r``: send ``A_ij <- A_ij + w_ij x_i`` to each neighbour ``j`` (its own block);
    on receipt of ``A_ji``, ``f_ij = A_ij - A_ji``; then ``x_i = phi_i - sum_j f_ij``
    (neighbours in increasing order). A lost message keeps the edge's last flow; a
    neighbour that leaves takes its flow with it (:meth:`forget`); one that rejoins starts
    its edge afresh on both ends at the same round (:meth:`admit`): neither ``A_ij`` nor
    ``f_ij`` exists yet, so ``f_ij = f_ji = 0`` and ``sum_i x_i = sum_i phi_i`` over the
    sensors in the run holds through the re-admission (a rejoiner starts with ``x_i = phi_i``).
    """

    __slots__ = ("phi", "sent", "flows", "_next")

    def __init__(self, phi):
        self.phi = list(phi)
        self.x = list(phi)
        self.sent, self.flows, self._next = {}, {}, {}

    def inject(self, phi_new, phi_old):
        phi = self.phi
        self.phi = phi_new if len(phi_new) == len(phi) else list(phi_new) + phi[len(phi_new):]

    def shift(self, offset, new, old):
        self.phi = list(self.phi[:offset]) + list(new)
        self.refresh()

    def message(self, r, hood):
        x, sent, out = self.x, self.sent, {}
        for j, w in zip(hood.ids, hood.weights):
            previous = sent.get(j)
            wx = map(float(w).__mul__, x)  # w_ij * v, element by element (no Python frame per list)
            out[j] = list(wx) if previous is None else list(map(add, previous, wx))
        self._next = out
        return out

    def update(self, r, hood, received):
        nxt, flows = self._next, self.flows
        self.sent = {j: nxt[j] for j in hood.ids if j in nxt}
        for j, a_ji in zip(hood.ids, received):
            if a_ji is not None:
                flows[j] = list(map(sub, self.sent[j], a_ji))
        self.refresh()

    def refresh(self):
        """Set and return ``x_i = phi_i - sum_j f_ij`` (neighbours in increasing order)."""
        x, flows = self.phi, self.flows
        for j in sorted(flows):
            x = list(map(sub, x, flows[j]))
        self.x = x
        return x

    def forget(self, j):
        for table in (self.sent, self.flows, self._next):
            table.pop(j, None)

    def admit(self, j):
        self.sent.pop(j, None)
        self.flows.pop(j, None)


class FlowBatch(Batch):
    """Every sensor of estimator "flow" at once: the running sums ``A_e`` and flows ``f_e`` on the directed edges.

    Round ``r``: ``A_e <- A_e + w_e x_row(e)`` on every live edge (``w_e`` Metropolis from
    the degrees heard), ``f_e = A_e - A_reverse(e)`` where the message arrived, then
    ``x_i = phi_i - sum_e f_e`` (one sparse product on the stack ``[phi; f]``, the edges of
    ``i`` increasing), as :class:`FlowNode` does. With every sensor alive and no loss the
    round may run in the compiled pass of :mod:`consensus.vectorized.compiled.fused_flow`
    (the same bits).
    """

    fast = True

    def __init__(self, setup, params, phi, net):
        E = len(net.edges.row)
        self.phi = self.x = phi
        self.sent, self.flows = np.zeros((E, phi.shape[1])), np.zeros((E, phi.shape[1]))
        self.forget(net)

    def forget(self, net):
        self.M = net.summing(np.ones(net.n), np.full(len(net.edges.row), -1.0))

    def inject(self, phi_new, phi_old):
        if phi_new.shape[1] == self.phi.shape[1]:
            self.phi = phi_new
        else:
            phi = self.phi.copy()
            phi[:, :phi_new.shape[1]] = phi_new
            self.phi = phi

    def shift(self, offset, rows, new, old):
        phi = self.phi.copy()
        phi[rows, offset:] = new
        self.phi = phi
        self.refresh(rows)

    def refresh(self, rows):
        """Set ``x_i = phi_i - sum_e f_e`` of the sensors ``rows`` (the others keep theirs)."""
        x = self.x.copy()
        x[rows] = (self.M @ np.concatenate([self.phi, self.flows]))[rows]
        self.x = x

    def message(self, r, net):
        live, row, sent = net.live, net.edges.row, self.sent   # changed in place: nobody else holds it
        sent[live] = sent[live] + net.heard_weights()[live, None] * self.x[row[live]]
        return sent

    def update(self, r, net, sent, arrived):
        self.flows[arrived] = sent[arrived] - sent[net.edges.reverse[arrived]]
        self.x = net.keep(self.x, self.M @ np.concatenate([self.phi, self.flows]))

    def fused(self, r, net):
        from consensus.vectorized.compiled.fused_flow import flow_round

        self.x = flow_round(net.edges, net.degree, net.deg_heard, self.sent, self.flows, self.x, self.phi, self.M)
        return True


class Flow(Estimator):
    """Estimator "flow": dynamic average consensus on edge flows with running sums (see the module)."""

    name = "flow"
    survives_departures = True
    survives_loss = True
    runs_with_faults = True
    survives_link_changes = True
    weights = ("metropolis",)
    tracking_fusion = True
    per_neighbour = True
    sends_before_move = True
    sparse_rounds = True
    batched = FlowBatch
    #: Its plain runs are runs with faults that have none (a FaultHistory).
    batched_run = "consensus.vectorized.faults:run_flow"

    def node(self, setup, params, i, phi):
        return FlowNode(phi)


#: The declaration of estimator "flow".
FLOW = Flow()
