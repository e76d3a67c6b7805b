"""The loop of one sensor: its own G_hat_i by its estimator's per-sensor definition.

One gradient step is what :mod:`consensus.estimators.swarm` does for every sensor in one
process, here for this sensor only, on plain floats: move with ``G_hat_i = n x_i``
(``n_alive`` under faults), ``node.inject`` the new local term, then each round
``node.message`` out through the link and ``node.update`` with what came back
(:mod:`consensus.estimators.base`). The network side of one agent is :class:`FixedRounds`
on a fixed graph and :class:`agents.agent.robust.HeardRounds` in a run that survives
faults. One TELEMETRY row (position, G_hat_i, drop counts) per step. A position or
estimate that stops being finite ends the loop (:class:`agents.agent.exits.Diverged`):
the step is not reported, the monitor is told. Without ``[network]`` every agent sends
its phi_i to all others and moves with the exact G = sum_j phi_j (increasing j): the
all-to-all law, Euler only.

The life of the process around this loop (session, handshake, READY/START, DONE/END)
is :mod:`agents.agent.process`; which loop runs is decided in :mod:`agents.agent.roles`.
"""

from agents.agent.exits import check_finite
from agents.agent.fingerprint import check_fingerprints
from agents.plan import estimator_setup
from consensus.estimators.base import Hood
from scenarios.fields import ScenarioError

__all__ = ["FixedRounds", "Sensor"]


class FixedRounds:
    """The network side of a sensor on a fixed graph: the plan's weights, every message arrives.

    With ``skips`` (an estimator whose message may be None) a None goes out as a skip
    (:meth:`agents.transport.link.SensorLink.skip`) and comes back as None.
    """

    def __init__(self, link, w_ii, w, skips=False):
        self.link = link
        ids = tuple(link.neighbours)
        self._hood = Hood(link.i, w_ii, ids, tuple(w[j] for j in ids))
        self.send = link.send
        self.gather = link.gather
        if skips:
            link.header_only = True
            self.send, self.gather = self._send_or_header, self._gather_or_none

    def _send_or_header(self, k, r, payload):
        if payload is None:
            self.link.skip(k, r)
        else:
            self.link.send(k, r, payload)

    def _gather_or_none(self, k, r):
        return [x if len(x) else None for x in self.link.gather(k, r)]

    def hood(self):
        """Return the sensor's :class:`~consensus.estimators.base.Hood` (it never changes here)."""
        return self._hood


class Sensor:
    """The loop of one sensor: a thin shell over its estimator's :class:`~consensus.estimators.base.Node`.

    Parameters
    ----------
    scenario : scenarios.Scenario
    plan : agents.plan.RunPlan
    i : int
    link : agents.transport.link.SensorLink
    heard_degrees : dict int -> int
        The neighbours' degrees from their hellos.
    """

    def __init__(self, scenario, plan, i, link, heard_degrees):
        self.i, self.n, self.link = i, scenario.n, link
        self.law = scenario.law()
        self.s0 = scenario.positions[i]
        self.steps = scenario["control"]["steps"]
        self.all_to_all = scenario.all_to_all
        # The neighbours that shook hands (a fault-surviving run may start without some).
        neighbours, degrees = tuple(link.neighbours), plan.degrees
        for j in neighbours:
            if heard_degrees.get(j) != degrees[j]:
                raise ScenarioError(f"sensor {i}: neighbour {j} reports degree {heard_degrees.get(j)} but "
                                    f"the scenario's graph gives {degrees[j]}: the agents run different scenarios")
        if not self.all_to_all:
            net = scenario["network"]
            self.estimator, self.setup = estimator_setup(scenario, plan)
            self.params = self.estimator.prepare(self.setup)
            self.rounds = self.estimator.rounds(self.setup, self.params)
            if not plan.survives_departures:
                # Every weight kind from the whole graph (the degrees were checked above); the
                # optimal weights and finite-time plans were compared in the handshake.
                check_fingerprints(i, link)
                self.io = FixedRounds(link, *plan.weights_of(i, net["weights"]),
                                      skips=self.estimator.skips_rounds)

    def wait_for_law(self, step, s_i=None):
        """Return the law of gradient step ``step``, taken from position ``s_i``.

        Here the law never changes; a tracking sensor (:mod:`agents.agent.tracking`)
        measures, publishes and waits for the fusion's estimate in this hook, hence its
        name. ``s_i = None`` asks for the law of the initial local terms.
        """
        return self.law

    def n_alive(self):
        """Return how many sensors are in the run, as this sensor knows it (all n here)."""
        return self.n

    def run(self):
        """Run every step; return the last step reported."""
        return self._run_all_to_all() if self.all_to_all else self.run_estimator()

    def start_node(self, phi):
        """Return this sensor's estimator node with local term ``phi`` (at its start, or a rejoin)."""
        return self.estimator.node(self.setup, self.params, self.i, phi)

    #: Round 0 goes out after the move even for an estimator that sends it before (range
    #: links: every round message of step k carries the position after the move of step k).
    moves_first = False

    def top_of_step(self, k):
        """What happens at the top of step ``k`` before the law is asked for (faults, rejoins)."""

    def after_move(self, k, s):
        """Return the position after the move of step ``k`` to ``s`` (range links filter and publish it)."""
        return s

    def run_estimator(self, start=0):
        """Run the steps from ``start`` on; return the last step reported (see the module)."""
        link, i, io = self.link, self.i, self.io
        before = self.estimator.sends_before_move and not self.moves_first
        rounds, hood = self.rounds, io.hood
        law = self.wait_for_law(start)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(i).phi(s)
        node = self.start_node(phi)
        # G_hat_i as last reported, of (scale, node.x): the move of the next step uses it
        # when neither changed (a node replaces its x, never changes it in place).
        G_scale, x = self.n_alive(), node.x
        G_hat = [G_scale * v for v in x]
        link.report(start, s, G_hat)
        k = start
        while k < self.steps and not link.agree_stop(k):
            self.top_of_step(k)
            local, scale = self.wait_for_law(k, s).local(i), self.n_alive()
            if before:
                io.send(k, 0, node.message(0, hood()))
            if node.x is not x or scale != G_scale:
                G_hat = [scale * v for v in node.x]
            s = local.move(s, G_hat)
            check_finite(i, k + 1, s)
            s = self.after_move(k, s)
            phi_new = local.phi(s)
            node.inject(phi_new, phi)
            phi = phi_new
            for r in range(rounds):
                if r or not before:
                    io.send(k, r, node.message(r, hood()))
                received = io.gather(k, r)
                node.update(r, hood(), received)
            k += 1
            x, G_scale = node.x, scale
            G_hat = [scale * v for v in x]
            check_finite(i, k, s, G_hat)
            link.report(k, s, G_hat)
        return k

    def _run_all_to_all(self):
        link, i = self.link, self.i
        law = self.wait_for_law(0)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(i).phi(s)
        link.report(0, s, [self.n * v for v in phi])
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.wait_for_law(k, s).local(i)
            phi = local.phi(s)  # about this step's target
            link.send(k, 0, phi)
            terms = link.gather(k, 0)  # every other sensor, in increasing id order
            terms.insert(i, phi)
            G = terms[0]
            for term in terms[1:]:
                G = [a + b for a, b in zip(G, term)]
            s = local.move(s, G)
            k += 1
            check_finite(i, k, s)
            link.report(k, s, G)
        return k
