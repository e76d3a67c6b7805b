"""The distributed law with faults: sensors that leave and messages that are lost.

A single-process simulation of what the agent processes do when ``[faults]`` is set,
for the estimators ``"dac"`` (first-order dynamic average consensus, biased by faults)
and ``"flow"`` (edge flows with running sums, see :mod:`consensus.estimators.flow`). Sensor ``k``
leaving at step ``K`` takes no part from step ``K`` on; its neighbours drop it at once.
The message from ``j`` to ``i`` of (step, round) is lost when
``loss_draw(seed, i, j, step, round) < loss``; ``"dac"`` then reuses the last ``x_j``
that arrived (its own ``x_i`` if none has yet: the edge adds nothing that round),
``"flow"`` keeps the last flow and the last degree heard (the next message carries the
running sum). Every measure is taken over the sensors alive at that step.

A sensor that left may rejoin at a given step (``rejoins``, estimator ``"flow"``): it
starts afresh from its initial position with ``x = phi`` and no flow, and each of its
neighbours alive then takes it in with no flow on their edge (:func:`consensus.estimators.flow.flow_admit`),
so ``sum x = sum phi`` over the sensors in the run holds through the re-admission.
"""

from dataclasses import dataclass

import numpy as np

from consensus.problem.bounds import irregularity, lower_bound
from consensus.estimators.dac import first_round, mix, move
from consensus.problem.divergence import finite_step
from consensus.estimators.flow import flow_admit, flow_receive, flow_send, flow_state, flow_weights
from consensus.faults.loss import loss_draw
from consensus.network.graphs import GraphError, local_weights
from consensus.problem.law import History
from consensus.problem.placement import V_I, local_term

__all__ = ["FaultHistory", "consensus_errors", "fault_history", "run_with_faults", "survivor_bound",
           "survivor_components", "survivor_measures"]


@dataclass
class FaultHistory(History):
    """A :class:`~consensus.problem.law.History` whose measures are over the sensors alive.

    Attributes
    ----------
    alive : ndarray of bool, shape (K + 1, n)
    consensus_error : ndarray, shape (K + 1,)
        ``max_i ||G_hat_i - G||_F / ||G||_F`` over the sensors alive.
    lost : int
        Messages lost to the ``loss`` injection (simulator only).
    """

    alive: np.ndarray | None = None
    consensus_error: np.ndarray | None = None
    lost: int = 0


def survivor_bound(c, d):
    """Return ``(k0, lower bound of ||G||^2)`` of the weights ``c`` of the survivors in dimension d.

    With fewer sensors than dimensions every one is its own direction: the bound is
    ``sum_i c_i^4`` (orthogonal bearings) and k0 is the number of sensors.

    Examples
    --------
    >>> survivor_bound([1.0, 2.0], 3)
    (2, 17.0)
    """
    c = np.asarray(c, dtype=float)
    if len(c) < d:
        return len(c), float(np.sum(c ** 4))
    return irregularity(c, d), lower_bound(c, d)


def survivor_measures(law, s, alive):
    """Return (objective, optimality error, V_E, G) of the sensors flagged ``alive``."""
    idx = np.flatnonzero(alive)
    G = sum(local_term(s[i], law.p, law.c[i]) for i in idx)
    v_e = law.potential.restrict(idx).value(s[idx])
    _, bound = survivor_bound(law.c[idx], len(law.p))
    return V_I(G), float(np.sum(G * G)) - bound, v_e, G


def consensus_errors(G_hat, G, alive):
    """Return ``max_i ||G_hat_i - G||_F / ||G||_F`` over the sensors flagged ``alive``."""
    alive = np.asarray(alive, dtype=bool)
    mine = G_hat if alive.all() else G_hat[np.flatnonzero(alive)]      # no copy when nobody left
    diff = np.linalg.norm(mine - G, axis=(1, 2))
    return float(diff.max() / np.linalg.norm(G))


def fault_history(law, positions, G_hat, alive):
    """Return the :class:`FaultHistory` of recorded steps, every measure over the survivors.

    Parameters
    ----------
    law : Law
    positions : ndarray, shape (K + 1, n, d)
    G_hat : ndarray, shape (K + 1, n, d, d)
    alive : ndarray of bool, shape (K + 1, n)
    """
    positions, G_hat = np.asarray(positions, dtype=float), np.asarray(G_hat, dtype=float)
    alive = np.asarray(alive, dtype=bool)
    rows, errs = [], []
    for s, g, a in zip(positions, G_hat, alive):
        obj, err, v_e, G = survivor_measures(law, s, a)
        rows.append((obj, err, v_e))
        errs.append(consensus_errors(g, G, a))
    rows = np.array(rows).reshape(-1, 3)
    return FaultHistory(positions, rows[:, 0], rows[:, 1], rows[:, 2], G_hat,
                        alive=alive, consensus_error=np.array(errs))


def survivor_components(graph, alive):
    """Return the connected components of the survivors' graph, each a sorted list of ids.

    Parameters
    ----------
    graph : networkx.Graph
        The full communication graph, nodes ``0..n-1``.
    alive : sequence of bool
    """
    import networkx as nx  # here, not at the top: agent processes import this module

    live = [i for i, a in enumerate(alive) if a]
    sub = graph.subgraph(live)
    return sorted(sorted(int(v) for v in c) for c in nx.connected_components(sub))


def run_with_faults(law, s0, graph, steps, *, rounds_per_step=1, estimator="flow",
                    departures=None, loss=0.0, seed=0, tolerance=0.0, rejoins=None):
    """Return the :class:`FaultHistory` of the distributed law under faults.

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    steps : int
    rounds_per_step : int
    estimator : {"flow", "dac"}
    departures : mapping int -> int, optional
        Sensor -> the step from which it takes no part.
    loss : float
        Probability that one message is lost.
    seed : int
        Root of the loss draws.
    tolerance : float, optional
        Stop before the first step whose placement already has the survivors' optimality
        error and V_E both below it (0: never), as :func:`consensus.estimators.dac.run_distributed`.
    rejoins : mapping int -> int, optional
        Sensor that left -> the step from which it takes part again (estimator "flow"):
        it stands at its initial position, ``x = phi``, and the recorded step counts it in.

    A step whose positions or estimates are not finite is not kept: the run stops
    before it and the history's ``diverged_at`` says which step it was.

    Raises
    ------
    GraphError
        If the survivors' graph is disconnected.
    """
    sim = _Swarm(law, s0, graph, estimator, loss, seed)
    departures, rejoins = dict(departures or {}), dict(rejoins or {})
    if rejoins and estimator != "flow":
        raise ValueError(f"run_with_faults: rejoins need estimator 'flow', got {estimator!r}")
    for i, when in rejoins.items():
        if departures.get(i, when) >= when:
            raise ValueError(f"run_with_faults: sensor {i} rejoins at step {when} but does not leave before")
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
        for k in range(steps):
            if tolerance > 0 and sim.converged(tolerance):
                break
            for i in sorted(i for i, when in departures.items() if when == k):
                sim.depart(i)
            for i in sorted(i for i, when in rejoins.items() if when == k):
                sim.rejoin(i)
            diverged = sim.step(k, rounds_per_step)
            if diverged is not None:
                break
        history = sim.history()
    if diverged is not None:
        history.diverged_at, history.diverged_what = k + 1, diverged
    return history


class _Swarm:
    """The state of every sensor; a shell over the per-sensor functions."""

    def __init__(self, law, s0, graph, estimator, loss, seed):
        self.law, self.estimator, self.loss, self.seed = law, estimator, loss, seed
        self.n, self.s0, self.graph = len(s0), np.asarray(s0, dtype=float), graph
        self.s = [np.array(row, dtype=float) for row in s0]
        self.alive = np.ones(self.n, dtype=bool)
        self.nbrs = {i: set(graph.neighbors(i)) for i in range(self.n)}
        self.phi = [local_term(self.s[i], law.p, law.c[i]) for i in range(self.n)]
        self.x = list(self.phi)
        self.last = {i: {} for i in range(self.n)}          # dac: last x_j received
        self.sent = {i: {} for i in range(self.n)}          # flow: A_ij
        self.flows = {i: {} for i in range(self.n)}         # flow: f_ij
        self.degs = {i: {j: len(self.nbrs[j]) for j in self.nbrs[i]} for i in range(self.n)}
        self.record = [self._snapshot()]
        self.lost = 0

    def depart(self, k):
        self.alive[k] = False
        for i in self.nbrs.pop(k):
            self.nbrs[i].discard(k)
            for table in (self.last[i], self.sent[i], self.flows[i], self.degs[i]):
                table.pop(k, None)
        import networkx as nx

        live = [i for i in range(self.n) if self.alive[i]]
        sub = nx.Graph([(i, j) for i in live for j in self.nbrs[i]])
        sub.add_nodes_from(live)
        if not nx.is_connected(sub):
            parts = sorted(sorted(c) for c in nx.connected_components(sub))
            raise GraphError(f"the survivors' graph is disconnected after sensor {k} left: "
                             f"components {parts}")

    def rejoin(self, k):
        """Sensor ``k`` takes part again: initial position, ``x = phi``, fresh edges to the alive."""
        self.alive[k] = True
        self.s[k] = np.array(self.s0[k], dtype=float)
        self.phi[k] = local_term(self.s[k], self.law.p, self.law.c[k])
        self.x[k] = flow_state(self.phi[k], {})
        self.nbrs[k] = {j for j in self.graph.neighbors(k) if self.alive[j]}
        self.sent[k], self.flows[k], self.last[k], self.degs[k] = {}, {}, {}, {}
        for j in sorted(self.nbrs[k]):
            self.nbrs[j].add(k)
        for j in sorted(self.nbrs[k]):
            self.degs[j], self.sent[j], self.flows[j] = flow_admit(self.degs[j], self.sent[j], self.flows[j],
                                                                   k, len(self.nbrs[k]))
            self.degs[k], self.sent[k], self.flows[k] = flow_admit(self.degs[k], self.sent[k], self.flows[k],
                                                                   j, len(self.nbrs[j]))
        s, G_hat, alive = self.record[-1]  # this step's record counts it in, where it stands
        n_alive = int(self.alive.sum())
        s, G_hat, alive = s.copy(), G_hat.copy(), alive.copy()
        s[k], G_hat[k], alive[k] = self.s[k], n_alive * self.x[k], True
        self.record[-1] = (s, G_hat, alive)

    def live(self):
        return [i for i in range(self.n) if self.alive[i]]

    def converged(self, tolerance):
        s, _, alive = self.record[-1]
        _, err, v_e, _ = survivor_measures(self.law, s, alive)
        return err < tolerance and v_e < tolerance

    def step(self, k, m):
        n_alive = int(self.alive.sum())
        live = self.live()
        for i in live:
            self.s[i] = move(self.law, i, self.s[i], n_alive * self.x[i])
        if not finite_step([self.s[i] for i in live]):
            return "the positions stopped being finite"
        phi_new = {i: local_term(self.s[i], self.law.p, self.law.c[i]) for i in live}
        for r in range(m):
            arrived = {i: [j for j in sorted(self.nbrs[i])
                           if loss_draw(self.seed, i, j, k, r) >= self.loss] for i in live}
            self.lost += sum(len(self.nbrs[i]) - len(arrived[i]) for i in live)
            if self.estimator == "flow":
                self._flow_round(live, phi_new, arrived)
            else:
                self._dac_round(live, phi_new if r == 0 else None, arrived)
        for i in live:
            self.phi[i] = phi_new[i]
        if not finite_step([n_alive * self.x[i] for i in live]):
            return "the estimates G_hat stopped being finite"
        self.record.append(self._snapshot())
        return None

    def _dac_round(self, live, phi_new, arrived):
        degrees = {i: len(self.nbrs[i]) for i in live}
        new = {}
        for i in live:
            for j in arrived[i]:
                self.last[i][j] = self.x[j]
            w_ii, w = local_weights(i, degrees, self.nbrs[i])
            received = {j: self.last[i].get(j, self.x[i]) for j in w}
            if phi_new is None:
                new[i] = mix(self.x[i], w_ii, w, received)
            else:
                new[i] = first_round(self.x[i], w_ii, w, received, phi_new[i], self.phi[i])
        for i in live:
            self.x[i] = new[i]

    def _flow_round(self, live, phi_new, arrived):
        sent = {}
        for i in live:
            w = flow_weights(len(self.nbrs[i]), self.degs[i])
            sent[i] = flow_send(self.sent[i], w, self.x[i])
        for i in live:
            received = {j: sent[j][i] for j in arrived[i]}
            for j in arrived[i]:
                self.degs[i][j] = len(self.nbrs[j])
            self.sent[i] = sent[i]
            self.flows[i] = flow_receive(self.flows[i], sent[i], received)
            self.x[i] = flow_state(phi_new[i], self.flows[i])

    def _snapshot(self):
        n_alive = int(self.alive.sum())
        G_hat = np.array([n_alive * x for x in self.x])
        return np.array(self.s), G_hat, self.alive.copy()

    def history(self):
        positions = np.array([p for p, _, _ in self.record])
        G_hat = np.array([g for _, g, _ in self.record])
        alive = np.array([a for _, _, a in self.record])
        history = fault_history(self.law, positions, G_hat, alive)
        history.lost = self.lost
        return history
