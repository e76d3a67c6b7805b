"""The consensus rounds of every sensor in one process: the network side, written once.

:class:`Rounds` keeps every sensor's :class:`~consensus.estimators.base.Node` and runs the
rounds over the graph the way the agent processes do over Zenoh: who is alive, which
messages arrive (:func:`consensus.faults.loss.loss_draw`), the neighbourhoods' weights,
and what each round hands to each sensor (one payload for all, or one block per
neighbour). Without faults the weights are the graph's (``network.weights``); a run that
survives faults (:attr:`~consensus.estimators.base.Setup.robust`) takes Metropolis weights
from the degrees each sensor last heard, as an agent does from its messages' headers.

The placement runner (:mod:`consensus.estimators.swarm`) and the consensus-fusion tracking
rounds (:mod:`consensus.tracking.info_rounds`) are both built on it.
"""

import numpy as np

from consensus.estimators.base import Hood
from consensus.faults.loss import loss_draw
from consensus.faults.measures import survivor_components
from consensus.network.graphs import GraphError, sensor_weights, local_weights
from consensus.network.traffic import Traffic

__all__ = ["Rounds"]


class Rounds:
    """Every sensor's node over ``graph``, the sensors alive, and the rounds between them.

    Parameters
    ----------
    estimator : Estimator
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    setup : Setup
    params : object
        ``estimator.prepare(setup)``.
    terms : sequence of sequence of float
        Every sensor's initial local term (its node starts there).
    loss : float
        Probability that one message is lost.
    seed : int
        Root of the loss draws.
    """

    def __init__(self, estimator, graph, setup, params, terms, *, loss=0.0, seed=0):
        self.est, self.graph, self.setup, self.params = estimator, graph, setup, params
        self.loss, self.seed, self.lost = loss, seed, 0
        #: The round messages sent, as the processes engine puts them on the wire.
        self.traffic = Traffic()
        self.n = n = graph.number_of_nodes()
        self.nodes = [estimator.node(setup, params, i, terms[i]) for i in range(n)]
        self.alive = np.ones(n, dtype=bool)
        self.nbrs = {i: set(graph.neighbors(i)) for i in range(n)}
        self.heard = {i: {j: len(self.nbrs[j]) for j in self.nbrs[i]} for i in range(n)}
        self.fixed = None if setup.robust else [
            Hood.of(i, w_ii, w) for i, (w_ii, w) in enumerate(sensor_weights(graph, setup.weights))]

    def hood(self, i):
        """Return sensor ``i``'s :class:`Hood` now: the graph's weights, or Metropolis from the degrees heard."""
        if self.fixed is not None:
            return self.fixed[i]
        return Hood.heard(i, self.heard[i])

    def live(self):
        """Return the ids of the sensors taking part, increasing."""
        return [i for i in range(self.n) if self.alive[i]]

    def round(self, k, r, live):
        """Run round ``r`` of step ``k``: every live sensor's message out (counted), then its update."""
        nodes, per_neighbour = self.nodes, self.est.per_neighbour
        payload = {i: nodes[i].message(r, self.hood(i)) for i in live}
        for i in live:
            self.traffic.sent(payload[i])
        for i in live:
            arrived = self._arrived(i, k, r)
            for j in arrived:
                self.heard[i][j] = len(self.nbrs[j])
            hood = self.hood(i)
            received = [(payload[j][i] if per_neighbour else payload[j]) if j in arrived else None
                        for j in hood.ids]
            nodes[i].update(r, hood, received)

    def _arrived(self, i, k, r):
        if self.loss <= 0:
            return self.nbrs[i]
        got = {j for j in self.nbrs[i] if loss_draw(self.seed, i, j, k, r) >= self.loss}
        self.lost += len(self.nbrs[i]) - len(got)
        return got

    def depart(self, k):
        """Sensor ``k`` takes no part from now on; its neighbours forget it at once.

        Raises
        ------
        GraphError
            If the survivors' graph is disconnected.
        """
        self.alive[k] = False
        for i in sorted(self.nbrs.pop(k)):
            self.unlink(i, k)
        self.nbrs[k] = set()
        self.check_survivors(k)

    def unlink(self, i, j):
        """Sensor ``i`` drops its neighbour ``j``: no edge, no degree heard, ``node.forget(j)``."""
        self.nbrs[i].discard(j)
        self.heard[i].pop(j, None)
        self.nodes[i].forget(j)

    def check_survivors(self, k):
        """Raise GraphError when the survivors' graph is split after sensor ``k`` left; follow the degrees."""
        parts = survivor_components(self.graph, self.alive)
        if len(parts) > 1:
            raise GraphError(f"the survivors' graph is disconnected after sensor {k} left: components {parts}")
        if self.fixed is not None:
            self._follow_degrees()

    def _follow_degrees(self):
        """Weights of the graph's kind from the survivors' degrees (a run that does not hear them)."""
        degrees = {i: len(self.nbrs[i]) for i in self.live()}
        top = max(self.graph.degree[i] for i in range(self.n))
        for i in self.live():
            self.fixed[i] = Hood.of(i, *local_weights(i, degrees, self.nbrs[i], kind=self.setup.weights,
                                                      max_degree=top))

    def rejoin(self, k, term):
        """Sensor ``k`` takes part again with a fresh node at local term ``term``, fresh edges to the alive."""
        self.alive[k] = True
        self.nodes[k] = self.est.node(self.setup, self.params, k, term)
        self.nbrs[k] = {j for j in self.graph.neighbors(k) if self.alive[j]}
        self.heard[k] = {}
        for j in sorted(self.nbrs[k]):
            self.nbrs[j].add(k)
        for j in sorted(self.nbrs[k]):
            self.heard[j][k] = len(self.nbrs[k])
            self.nodes[j].admit(k)
            self.heard[k][j] = len(self.nbrs[j])
            self.nodes[k].admit(j)
