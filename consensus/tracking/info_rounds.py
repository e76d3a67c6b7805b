"""The consensus rounds of consensus tracking: G_hat_i and the filter information together.

Sensor ``i``'s round state is one flat vector ``z_i = [x_G (d*d) | x_info (d*d + d)]``:
``x_G`` is the dac (or flow) state of :mod:`consensus.estimators.dac` whose ``n`` multiple is
``G_hat_i``, ``x_info`` the dynamic average of the information contributions
``[U_i | y_i]`` of :mod:`consensus.tracking.infofilter`. Its local term is
``zeta_i = [phi_i | c_i]`` (``c_i`` the sensor's latest contribution). Both blocks ride in
the same round messages; the information block adds ``d*d + d`` float64 per state
(96 bytes in 3D, 48 in 2D).

Estimator ``"dac"``, per sensor:

- when it measures (time step k): ``x_info <- x_info + c_i(k) - c_i(k-1)``
  (:func:`consensus.tracking.infofilter.inject`; ``c_i(-1) = 0``, ``x_info = 0`` before the first);
- round 0 after a move: :func:`first_round_stacked` (every element mixed, the G block
  also gets ``phi_new - phi_old``); later rounds: :func:`consensus.estimators.dac.mix` of the whole
  vector.

So the G block is exactly the dac law's arithmetic, and the information block is
injected at measurement and mixed in every round of the time step
(``x_info(k) = W^(m g) (x_info(k-1) + c(k) - c(k-1))``, ``m`` rounds per gradient step,
``g`` gradient steps per update); ``sum_i x_info,i = sum_i c_i`` at every round.

Estimator ``"flow"`` (:mod:`consensus.estimators.flow`) runs on the stacked vectors unchanged:
``z_i = flow_state(zeta_i, flows)``; the new contribution enters ``zeta_i`` when the
sensor measures (``z_i`` recomputed then), the new ``phi_i`` after the move.

:class:`InfoNetwork` is the state of every sensor and the rounds over the graph, with
departures and lost messages as :func:`consensus.faults.runs.run_with_faults` decides them.
"""

import numpy as np

from consensus.estimators.dac import mix
from consensus.estimators.flow import flow_receive, flow_send, flow_state, flow_weights
from consensus.faults.loss import loss_draw
from consensus.network.graphs import GraphError, local_weights
from consensus.tracking.infofilter import info_size, inject

__all__ = ["InfoNetwork", "first_round_stacked", "stack"]


def stack(G_part, info_part) -> np.ndarray:
    """Return the flat round vector ``[G_part (d*d) | info_part (d*d + d)]``."""
    return np.concatenate([np.ravel(np.asarray(G_part, dtype=float)), np.asarray(info_part, dtype=float)])


def first_round_stacked(z_i, w_ii: float, weights, received, phi_new, phi_old) -> np.ndarray:
    """Return the round after a move on a stacked state, shape (2 d*d + d,).

    Parameters
    ----------
    z_i : ndarray, shape (2 d*d + d,)
    w_ii : float
    weights : mapping int -> float
    received : mapping int -> ndarray
        The neighbours' stacked states of this round.
    phi_new, phi_old : ndarray, shape (d, d)
        The local term after the move and the one injected last.

    The arithmetic of :func:`consensus.problem.local.first_round_stacked_floats`, element for element.
    """
    g = np.size(phi_new)
    if np.size(phi_old) != g or np.size(z_i) <= g:
        raise ValueError(f"phi_new, phi_old, z_i: expected {g}, {g} and more than {g} numbers, "
                         f"got {np.size(phi_new)}, {np.size(phi_old)} and {np.size(z_i)}")
    out = mix(z_i, w_ii, weights, received)
    out[:g] = out[:g] + np.ravel(phi_new) - np.ravel(phi_old)
    return out


class InfoNetwork:
    """Every sensor's stacked consensus state over a graph; sensors may leave.

    Parameters
    ----------
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    phi0 : sequence of ndarray, shape (d, d)
        Every sensor's initial local term (``x_G`` starts there, ``x_info`` at 0).
    estimator : {"dac", "flow"}
    weights : {"metropolis", "max_degree"}
    loss : float
        Probability that one message is lost.
    seed : int
        Root of the loss draws (:func:`consensus.faults.loss.loss_draw`).
    """

    def __init__(self, graph, phi0, *, estimator="dac", weights="metropolis", loss=0.0, seed=0):
        if estimator not in ("dac", "flow"):
            raise ValueError(f"estimator: expected 'dac' or 'flow', got {estimator!r}")
        self.n = len(phi0)
        self.d = d = np.shape(phi0[0])[0]
        self.estimator, self.kind, self.loss, self.seed = estimator, weights, loss, seed
        self.alive = np.ones(self.n, dtype=bool)
        self.nbrs = {i: set(graph.neighbors(i)) for i in range(self.n)}
        self.zeta = [stack(phi0[i], np.zeros(info_size(d))) for i in range(self.n)]
        self.z = [v.copy() for v in self.zeta]
        self.last = {i: {} for i in range(self.n)}      # dac: last z_j received
        self.sent = {i: {} for i in range(self.n)}      # flow: A_ij
        self.flows = {i: {} for i in range(self.n)}     # flow: f_ij
        self.degs = {i: {j: len(self.nbrs[j]) for j in self.nbrs[i]} for i in range(self.n)}
        full = {i: len(self.nbrs[i]) for i in range(self.n)}
        self._max_degree = max(full.values())
        self.lost = 0

    # -- what a sensor reads ------------------------------------------------------------
    def live(self):
        """Return the ids of the sensors still taking part, increasing."""
        return [i for i in range(self.n) if self.alive[i]]

    def G_hat(self, i):
        """Return sensor ``i``'s ``G_hat_i = n_alive x_G,i``, shape (d, d)."""
        d = self.d
        return int(self.alive.sum()) * self.z[i][: d * d].reshape(d, d)

    def info(self, i):
        """Return sensor ``i``'s estimate of the average contribution, shape (d*d + d,)."""
        return self.z[i][self.d * self.d:]

    # -- what a sensor does -------------------------------------------------------------
    def measured(self, i, c_new):
        """Inject sensor ``i``'s new contribution ``c_new`` (it replaces the last one)."""
        g = self.d * self.d
        c_old = self.zeta[i][g:]
        if self.estimator == "dac":
            self.z[i] = np.concatenate([self.z[i][:g], inject(self.z[i][g:], c_new, c_old)])
        self.zeta[i] = np.concatenate([self.zeta[i][:g], np.asarray(c_new, dtype=float)])
        if self.estimator == "flow":
            self.z[i] = flow_state(self.zeta[i], self.flows[i])

    def rounds(self, step, m, phi_new):
        """Run the ``m`` rounds of gradient step ``step``; ``phi_new[i]`` after the moves."""
        live = self.live()
        phi_old = {i: self.zeta[i][: self.d * self.d] for i in live}
        for i in live:
            self.zeta[i] = np.concatenate([np.ravel(phi_new[i]), self.zeta[i][self.d * self.d:]])
        for r in range(m):
            arrived = {i: [j for j in sorted(self.nbrs[i])
                           if loss_draw(self.seed, i, j, step, r) >= self.loss] for i in live}
            self.lost += sum(len(self.nbrs[i]) - len(arrived[i]) for i in live)
            if self.estimator == "flow":
                self._flow_round(live, arrived)
            else:
                self._dac_round(live, arrived, phi_new if r == 0 else None, phi_old)

    def _dac_round(self, live, arrived, phi_new, phi_old):
        degrees = {i: len(self.nbrs[i]) for i in live}
        new = {}
        for i in live:
            for j in arrived[i]:
                self.last[i][j] = self.z[j]
            w_ii, w = local_weights(i, degrees, self.nbrs[i], kind=self.kind,
                                    max_degree=self._max_degree)
            received = {j: self.last[i].get(j, self.z[i]) for j in w}
            if phi_new is None:
                new[i] = mix(self.z[i], w_ii, w, received)
            else:
                new[i] = first_round_stacked(self.z[i], w_ii, w, received, phi_new[i], phi_old[i])
        for i in live:
            self.z[i] = new[i]

    def _flow_round(self, live, arrived):
        sent = {}
        for i in live:
            sent[i] = flow_send(self.sent[i], flow_weights(len(self.nbrs[i]), self.degs[i]), self.z[i])
        for i in live:
            received = {j: sent[j][i] for j in arrived[i]}
            for j in arrived[i]:
                self.degs[i][j] = len(self.nbrs[j])
            self.sent[i] = sent[i]
            self.flows[i] = flow_receive(self.flows[i], sent[i], received)
            self.z[i] = flow_state(self.zeta[i], self.flows[i])

    def depart(self, k):
        """Remove sensor ``k``: its neighbours forget it at once (flows, terms, degrees).

        Raises
        ------
        GraphError
            If the survivors' graph is disconnected.
        """
        import networkx as nx  # here, not at the top: agent processes import this module

        self.alive[k] = False
        for i in self.nbrs.pop(k):
            self.nbrs[i].discard(k)
            for table in (self.last[i], self.sent[i], self.flows[i], self.degs[i]):
                table.pop(k, None)
            if self.estimator == "flow":
                self.z[i] = flow_state(self.zeta[i], self.flows[i])
        self.nbrs[k] = set()
        live = self.live()
        sub = nx.Graph([(i, j) for i in live for j in self.nbrs[i]])
        sub.add_nodes_from(live)
        if not nx.is_connected(sub):
            parts = sorted(sorted(c) for c in nx.connected_components(sub))
            raise GraphError(f"the survivors' graph is disconnected after sensor {k} left: "
                             f"components {parts}")
