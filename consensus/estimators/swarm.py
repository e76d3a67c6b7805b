"""The whole swarm in one process: every sensor runs its estimator's per-sensor definition.

This is the network side of the reference engine, written once for every estimator: who
is alive, which messages arrive (:func:`consensus.faults.loss.loss_draw`), departures and
rejoins, the neighbourhoods' weights, and what each round hands to each sensor (one payload
for all, or one block per neighbour). The estimator itself is only its
:class:`~consensus.estimators.base.Node` methods, called in the order an agent process
calls them (:mod:`consensus.estimators.base`), on the same plain floats, so the reference
and the processes engines agree to the last bit.

Without faults the weights are the graph's (``network.weights``); a run that survives
faults (:attr:`~consensus.estimators.base.Setup.robust`) takes Metropolis weights from the
degrees each sensor last heard, as the agents do from their messages' headers.
"""

import numpy as np

from consensus.estimators.base import Hood, Setup
from consensus.estimators.plain import diverged as what_diverged, history as plain_history
from consensus.faults.loss import loss_draw
from consensus.faults.measures import fault_history, survivor_components, survivor_measures
from consensus.network.graphs import GraphError, edges_of, local_weights, sensor_weights
from consensus.problem.law import converged

__all__ = ["Swarm", "run_estimator", "setup_of"]


def setup_of(estimator, graph, dim, *, rounds_per_step=1, weights="metropolis", options=None, robust=False):
    """Return the :class:`~consensus.estimators.base.Setup` of a run on ``graph`` (nodes ``0..n-1``)."""
    return Setup(n=graph.number_of_nodes(), dim=dim, edges=edges_of(graph), weights=weights,
                 rounds_per_step=rounds_per_step, options=dict(options or {}), robust=robust)


def run_estimator(estimator, law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis", options=None,
                  robust=False, departures=None, rejoins=None, loss=0.0, seed=0, tolerance=0.0):
    """Return the history of ``estimator`` run by every sensor of ``graph`` in this process.

    Parameters
    ----------
    estimator : Estimator
    law : Law
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    steps : int
    rounds_per_step, weights, options
        As in :class:`~consensus.estimators.base.Setup`.
    robust : bool
        Run as under ``[faults]``: a :class:`~consensus.faults.runs.FaultHistory` over the
        survivors is returned; else a :class:`~consensus.problem.law.History`.
    departures, rejoins : mapping int -> int, optional
        Sensor -> the step from which it takes no part / takes part again (robust only).
    loss : float
        Probability that one message is lost (robust only).
    seed : int
        Root of the loss draws.
    tolerance : float, optional
        Stop before the first step whose placement already has an optimality error and
        V_E both below it (0: never).

    A step whose positions or estimates are not finite is not kept: the run stops before
    it and the history's ``diverged_at`` says which step it was.
    """
    if not isinstance(rounds_per_step, int) or rounds_per_step < 1:
        raise ValueError(f"rounds_per_step: expected an integer >= 1, got {rounds_per_step!r}")
    departures, rejoins = dict(departures or {}), dict(rejoins or {})
    if (departures or rejoins or loss > 0) and not robust:
        raise ValueError("run_estimator: departures, rejoins and loss need robust=True")
    setup = setup_of(estimator, graph, len(law.p), rounds_per_step=rounds_per_step, weights=weights,
                     options=options, robust=robust)
    swarm = Swarm(estimator, law, s0, graph, setup, loss=loss, seed=seed)
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
        for k in range(steps):
            if swarm.converged(tolerance):
                break
            for i in sorted(i for i, when in departures.items() if when == k):
                swarm.depart(i)
            for i in sorted(i for i, when in rejoins.items() if when == k):
                swarm.rejoin(i)
            diverged = swarm.step(k)
            if diverged is not None:
                break
        return swarm.history(diverged)


class Swarm:
    """Every sensor's position, local term and :class:`~consensus.estimators.base.Node`; a shell."""

    def __init__(self, estimator, law, s0, graph, setup, *, loss=0.0, seed=0):
        s0 = np.asarray(s0, dtype=float)
        if s0.ndim != 2 or not np.isfinite(s0).all():
            raise ValueError(f"s0: expected a finite array of shape (n, d), got shape {s0.shape}")
        self.est, self.law, self.setup, self.loss, self.seed = estimator, law, setup, loss, seed
        self.params = estimator.prepare(setup)
        self.rounds = estimator.rounds(setup, self.params)
        self.n, self.graph, self.s0 = len(s0), graph, s0
        self.laws = [law.local(i) for i in range(self.n)]
        self.s = [tuple(float(v) for v in row) for row in s0]
        self.phi = [self.laws[i].phi(self.s[i]) for i in range(self.n)]
        self.nodes = [estimator.node(setup, self.params, i, self.phi[i]) for i in range(self.n)]
        self.alive = np.ones(self.n, dtype=bool)
        self.nbrs = {i: set(graph.neighbors(i)) for i in range(self.n)}
        self.heard = {i: {j: len(self.nbrs[j]) for j in self.nbrs[i]} for i in range(self.n)}
        self.fixed = None if setup.robust else [
            Hood(i, float(w_ii), tuple(sorted(w)), tuple(float(w[j]) for j in sorted(w)))
            for i, (w_ii, w) in enumerate(sensor_weights(graph, setup.weights))]
        self.lost = 0
        self.record = [self._snapshot()]

    def hood(self, i):
        """Return sensor ``i``'s :class:`Hood` now: the graph's weights, or Metropolis from the degrees heard."""
        if self.fixed is not None:
            return self.fixed[i]
        heard = self.heard[i]
        w_ii, w = local_weights(i, {i: len(heard), **heard}, heard)
        ids = tuple(sorted(w))
        return Hood(i, w_ii, ids, tuple(w[j] for j in ids))

    def live(self):
        return [i for i in range(self.n) if self.alive[i]]

    def converged(self, tolerance):
        """Return True when ``tolerance > 0`` and the last placement has converged to it."""
        if tolerance <= 0:
            return False
        if not self.setup.robust:
            return converged(self.law, np.array(self.s), tolerance)
        _, err, v_e, _ = survivor_measures(self.law, np.array(self.s), self.alive)
        return err < tolerance and v_e < tolerance

    def step(self, k):
        """Run gradient step ``k`` for every sensor alive; return what diverged, or None."""
        live, nodes = self.live(), self.nodes
        n_alive = len(live)
        for i in live:
            self.s[i] = self.laws[i].move(self.s[i], [n_alive * v for v in nodes[i].x])
        what = what_diverged([self.s[i] for i in live])
        if what is not None:
            return what
        phi_new = {i: self.laws[i].phi(self.s[i]) for i in live}
        for i in live:
            nodes[i].inject(phi_new[i], self.phi[i])
            self.phi[i] = phi_new[i]
        for r in range(self.rounds):
            self._round(k, r, live)
        what = what_diverged((), [[n_alive * v for v in nodes[i].x] for i in live])
        if what is not None:
            return what
        self.record.append(self._snapshot())
        return None

    def _round(self, k, r, live):
        nodes, per_neighbour = self.nodes, self.est.per_neighbour
        payload = {i: nodes[i].message(r, self.hood(i)) for i in live}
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
        """Sensor ``k`` takes no part from now on; its neighbours forget it at once."""
        self.alive[k] = False
        for i in sorted(self.nbrs.pop(k)):
            self.nbrs[i].discard(k)
            self.heard[i].pop(k, None)
            self.nodes[i].forget(k)
        self.nbrs[k] = set()
        parts = survivor_components(self.graph, self.alive)
        if len(parts) > 1:
            raise GraphError(f"the survivors' graph is disconnected after sensor {k} left: components {parts}")

    def rejoin(self, k):
        """Sensor ``k`` takes part again: its initial position, a fresh node, fresh edges to the alive."""
        self.alive[k] = True
        self.s[k] = tuple(float(v) for v in self.s0[k])
        self.phi[k] = self.laws[k].phi(self.s[k])
        self.nodes[k] = self.est.node(self.setup, self.params, k, self.phi[k])
        self.nbrs[k] = {j for j in self.graph.neighbors(k) if self.alive[j]}
        self.heard[k] = {}
        for j in sorted(self.nbrs[k]):
            self.nbrs[j].add(k)
        for j in sorted(self.nbrs[k]):
            self.heard[j][k] = len(self.nbrs[k])
            self.nodes[j].admit(k)
            self.heard[k][j] = len(self.nbrs[j])
            self.nodes[k].admit(j)
        s, xs, alive, scale = self.record[-1]  # this step's record counts it in, where it stands
        s, xs, alive, scale = list(s), list(xs), alive.copy(), list(scale)
        s[k], xs[k], alive[k], scale[k] = self.s[k], self.nodes[k].x, True, int(self.alive.sum())
        self.record[-1] = (s, xs, alive, scale)

    def _snapshot(self):
        """Return the step's record: positions, states, who is alive, and each ``G_hat_i``'s ``n_alive``."""
        return list(self.s), [node.x for node in self.nodes], self.alive.copy(), [int(self.alive.sum())] * self.n

    def history(self, diverged=None):
        """Return the recorded steps: a History, or under faults a FaultHistory over the survivors."""
        positions = np.array([s for s, _, _, _ in self.record], dtype=float)
        at = None if diverged is None else (len(self.record), diverged)
        if not self.setup.robust:
            return plain_history(self.law, positions, [xs for _, xs, _, _ in self.record], at)
        d = positions.shape[2]
        G_hat = np.array([[m * np.array(x, dtype=float).reshape(d, d) for x, m in zip(xs, scale)]
                          for _, xs, _, scale in self.record])
        alive = np.array([a for _, _, a, _ in self.record])
        out = fault_history(self.law, positions, G_hat, alive)
        out.lost = self.lost
        if at is not None:
            out.diverged_at, out.diverged_what = at
        return out
