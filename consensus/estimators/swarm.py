"""The whole swarm in one process: every sensor runs its estimator's per-sensor definition.

The reference engine's distributed law, written once for every estimator: every sensor
moves with its own ``G_hat_i``, injects its new local term and runs the step's rounds
(:class:`~consensus.estimators.rounds.Rounds`: who is alive, which messages arrive,
departures and rejoins, the weights). The estimator itself is only its
:class:`~consensus.estimators.base.Node` methods, called in the order an agent process
calls them (:mod:`consensus.estimators.base`), on the same plain floats, so the reference
and the processes engines agree to the last bit.
"""

import numpy as np

from consensus.estimators.base import Setup
from consensus.estimators.plain import diverged as what_diverged, history as plain_history
from consensus.estimators.range_rounds import RangeRounds
from consensus.estimators.rounds import Rounds
from consensus.faults.measures import fault_history, survivor_measures
from consensus.network.graphs import edges_of
from consensus.problem.law import converged

__all__ = ["Swarm", "run_estimator", "setup_of"]


def setup_of(estimator, graph, dim, *, rounds_per_step=1, weights="metropolis", options=None, robust=False):
    """Return the :class:`~consensus.estimators.base.Setup` of a run on ``graph`` (nodes ``0..n-1``)."""
    return Setup(n=graph.number_of_nodes(), dim=dim, edges=edges_of(graph), weights=weights,
                 rounds_per_step=rounds_per_step, options=dict(options or {}), robust=robust)


def run_estimator(estimator, law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis", options=None,
                  robust=False, departures=None, rejoins=None, loss=0.0, seed=0, tolerance=0.0, links=None):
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
    links : RangeLinks, optional
        Range links (:mod:`consensus.estimators.range_rounds`), at ``s0`` (their pairs are
        ``graph``'s edges; robust only): the history's ``links`` is their
        :class:`~consensus.network.link_record.LinkRecord`, and a step whose links are
        split stops the run (``links.split`` says why).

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
    swarm = Swarm(estimator, law, s0, graph, setup, loss=loss, seed=seed, links=links)
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
        for k in range(steps):
            if swarm.converged(tolerance):
                break
            for i in sorted(i for i, when in departures.items() if when == k):
                swarm.depart(i)
            for i in sorted(i for i, when in rejoins.items() if when == k):
                swarm.rejoin(i)
            if k > 0 and links is not None and swarm.relink(k):
                break
            diverged = swarm.step(k)
            if diverged is not None:
                break
        return swarm.history(diverged)


class Swarm:
    """Every sensor's position and local term, and the rounds between their nodes; a shell."""

    def __init__(self, estimator, law, s0, graph, setup, *, loss=0.0, seed=0, links=None):
        s0 = np.asarray(s0, dtype=float)
        if s0.ndim != 2 or not np.isfinite(s0).all():
            raise ValueError(f"s0: expected a finite array of shape (n, d), got shape {s0.shape}")
        self.law, self.setup, self.s0 = law, setup, s0
        params = estimator.prepare(setup)
        self.rounds = estimator.rounds(setup, params)
        self.n = len(s0)
        self.laws = [law.local(i) for i in range(self.n)]
        self.s = [tuple(float(v) for v in row) for row in s0]
        self.phi = [self.laws[i].phi(self.s[i]) for i in range(self.n)]
        if links is None:
            self.net = Rounds(estimator, graph, setup, params, self.phi, loss=loss, seed=seed)
        else:
            self.net = RangeRounds(estimator, graph, setup, params, self.phi, links, loss=loss, seed=seed)
        self.record = [self._snapshot()]

    def converged(self, tolerance):
        """Return True when ``tolerance > 0`` and the last placement has converged to it."""
        if tolerance <= 0:
            return False
        if not self.setup.robust:
            return converged(self.law, np.array(self.s), tolerance)
        _, err, v_e, _ = survivor_measures(self.law, np.array(self.s), self.net.alive)
        return err < tolerance and v_e < tolerance

    def step(self, k):
        """Run gradient step ``k`` for every sensor alive; return what diverged, or None."""
        live, nodes = self.net.live(), self.net.nodes
        n_alive = len(live)
        for i in live:
            self.s[i] = self.laws[i].move(self.s[i], [n_alive * v for v in nodes[i].x])
        what = what_diverged([self.s[i] for i in live])
        if what is not None:
            return what
        for i in live:
            phi_new = self.laws[i].phi(self.s[i])
            nodes[i].inject(phi_new, self.phi[i])
            self.phi[i] = phi_new
        for r in range(self.rounds):
            self.net.round(k, r, live)
        what = what_diverged((), [[n_alive * v for v in nodes[i].x] for i in live])
        if what is not None:
            return what
        self.record.append(self._snapshot())
        self.net.traffic.close_step()
        return None

    def relink(self, k):
        """Decide the range links of step ``k`` from the positions now (:meth:`RangeRounds.relink`); return
        the failure reason when they are split, else ""."""
        return self.net.relink(k, self.s)

    def depart(self, k):
        """Sensor ``k`` takes no part from now on (:meth:`Rounds.depart`)."""
        self.net.depart(k)

    def rejoin(self, k):
        """Sensor ``k`` takes part again at its initial position, with a fresh node and fresh edges."""
        self.s[k] = tuple(float(v) for v in self.s0[k])
        self.phi[k] = self.laws[k].phi(self.s[k])
        self.net.rejoin(k, self.phi[k])
        s, xs, alive, scale = self.record[-1]  # this step's record counts it in, where it stands
        s, xs, alive, scale = list(s), list(xs), alive.copy(), list(scale)
        s[k], xs[k], alive[k], scale[k] = self.s[k], self.net.nodes[k].x, True, int(self.net.alive.sum())
        self.record[-1] = (s, xs, alive, scale)

    def _snapshot(self):
        """Return the step's record: positions, states, who is alive, and each ``G_hat_i``'s ``n_alive``."""
        alive = self.net.alive
        return list(self.s), [node.x for node in self.net.nodes], alive.copy(), [int(alive.sum())] * self.n

    def history(self, diverged=None):
        """Return the recorded steps: a History, or under faults a FaultHistory over the survivors."""
        positions = np.array([s for s, _, _, _ in self.record], dtype=float)
        at = None if diverged is None else (len(self.record), diverged)
        traffic = self.net.traffic.arrays()
        if not self.setup.robust:
            out = plain_history(self.law, positions, [xs for _, xs, _, _ in self.record], at)
            out.messages_sent, out.bytes_sent = traffic
            return out
        d = positions.shape[2]
        G_hat = np.array([[m * np.array(x, dtype=float).reshape(d, d) for x, m in zip(xs, scale)]
                          for _, xs, _, scale in self.record])
        alive = np.array([a for _, _, a, _ in self.record])
        out = fault_history(self.law, positions, G_hat, alive)
        if isinstance(self.net, RangeRounds):
            if self.net.log.records < len(self.record):  # the final placement's links, by the same rule
                self.net.relink(len(self.record) - 1, self.s, check=False)
            out.links = self.net.record()
        out.lost = self.net.lost
        out.messages_sent, out.bytes_sent = traffic
        if at is not None:
            out.diverged_at, out.diverged_what = at
        return out
