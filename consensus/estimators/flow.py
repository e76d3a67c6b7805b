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

import numpy as np

from consensus.estimators.base import Estimator, Node
from consensus.network.metropolis import metropolis_weight

__all__ = [
    "FLOW",
    "Flow",
    "FlowNode",
    "flow_admit",
    "flow_receive",
    "flow_send",
    "flow_state",
    "flow_weights",
]

def flow_weights(deg_i, degrees):
    """Return Metropolis weights ``{j: 1 / (1 + max(deg_i, deg_j))}`` for the known degrees."""
    return {j: metropolis_weight(deg_i, degrees[j]) for j in sorted(degrees)}


def flow_admit(degrees, sent, flows, j, degree_j):
    """Return ``(degrees, sent, flows)`` of sensor i with neighbour ``j`` taken in (again).

    The edge starts afresh on both of its ends at the same round: ``j``'s degree is
    ``degree_j`` until a message says otherwise, and neither a running sum ``A_ij`` nor a
    flow ``f_ij`` exists yet (both count as zero). A rejoiner starts with no table at all,
    so ``x_i = flow_state(phi_i, {}) = phi_i``. Since ``f_ij = f_ji = 0`` on the new edge,
    ``sum_i x_i = sum_i phi_i`` over the sensors in the run holds through the re-admission.

    Examples
    --------
    >>> flow_admit({1: 2}, {1: 0.5, 3: 1.0}, {3: -1.0}, 3, 4)
    ({1: 2, 3: 4}, {1: 0.5}, {})
    """
    degrees = {**degrees, j: int(degree_j)}
    return degrees, {k: v for k, v in sent.items() if k != j}, {k: v for k, v in flows.items() if k != j}


def flow_send(sent, weights, x_i):
    """Return the running sums ``A_ij + w_ij x_i`` to send this round, one per neighbour.

    Parameters
    ----------
    sent : mapping int -> ndarray, shape (d, d)
        ``A_ij`` through the previous round (missing: zero).
    weights : mapping int -> float
        ``w_ij`` of this round.
    x_i : ndarray, shape (d, d)
    """
    out = {}
    for j in sorted(weights):
        previous = sent.get(j)
        out[j] = weights[j] * x_i if previous is None else previous + weights[j] * x_i
    return out


def flow_receive(flows, sent, received):
    """Return the flows ``f_ij = A_ij - A_ji`` updated for the neighbours heard this round.

    Parameters
    ----------
    flows : mapping int -> ndarray, shape (d, d)
        The flows as of the last message from each neighbour.
    sent : mapping int -> ndarray
        ``A_ij`` through this round (from :func:`flow_send`).
    received : mapping int -> ndarray
        ``A_ji`` through this round, for the neighbours whose message arrived.
    """
    out = dict(flows)
    for j in sorted(received):
        out[j] = sent[j] - received[j]
    return out


def flow_state(phi_i, flows):
    """Return ``x_i = phi_i - sum_j f_ij``, neighbours summed in increasing order."""
    out = np.array(phi_i, dtype=float)
    for j in sorted(flows):
        out = out - flows[j]
    return out


class FlowNode(Node):
    """One sensor of estimator "flow": its running sums ``A_ij`` and flows ``f_ij``, on plain floats.

    Round ``r``: send ``A_ij <- A_ij + w_ij x_i`` to each neighbour ``j`` (its own block);
    on receipt of ``A_ji``, ``f_ij = A_ij - A_ji``; then ``x_i = phi_i - sum_j f_ij``
    (neighbours in increasing order). A lost message keeps the edge's last flow; a
    neighbour that leaves takes its flow with it (:meth:`forget`); one that rejoins starts
    its edge with no flow (:meth:`admit`). The operations are those of :func:`flow_send`,
    :func:`flow_receive` and :func:`flow_state` on arrays, element by element.
    """

    __slots__ = ("phi", "sent", "flows", "_next")

    def __init__(self, phi):
        self.phi = list(phi)
        self.x = list(phi)
        self.sent, self.flows, self._next = {}, {}, {}

    def inject(self, phi_new, phi_old):
        self.phi = phi_new

    def message(self, r, hood):
        x, sent, out = self.x, self.sent, {}
        for j, w in zip(hood.ids, hood.weights):
            previous = sent.get(j)
            out[j] = [w * v for v in x] if previous is None else [a + w * v for a, v in zip(previous, x)]
        self._next = out
        return out

    def update(self, r, hood, received):
        nxt, flows = self._next, self.flows
        self.sent = {j: nxt[j] for j in hood.ids if j in nxt}
        for j, a_ji in zip(hood.ids, received):
            if a_ji is not None:
                flows[j] = [a - b for a, b in zip(self.sent[j], a_ji)]
        self.refresh()

    def refresh(self):
        """Set and return ``x_i = phi_i - sum_j f_ij`` (neighbours in increasing order)."""
        x, flows = self.phi, self.flows
        for j in sorted(flows):
            x = [a - b for a, b in zip(x, flows[j])]
        self.x = x
        return x

    def forget(self, j):
        for table in (self.sent, self.flows, self._next):
            table.pop(j, None)

    def admit(self, j):
        self.sent.pop(j, None)
        self.flows.pop(j, None)


class Flow(Estimator):
    """Estimator "flow": dynamic average consensus on edge flows with running sums (see the module)."""

    name = "flow"
    survives_departures = True
    survives_loss = True
    runs_with_faults = True
    weights = ("metropolis",)
    tracking_fusion = True
    per_neighbour = True
    sends_before_move = True
    batched = "consensus.vectorized.faults:run_flow"

    def node(self, setup, params, i, phi):
        return FlowNode(phi)


#: The declaration of estimator "flow".
FLOW = Flow()
