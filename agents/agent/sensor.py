"""The loop of one sensor: its own G_hat_i by consensus with its neighbours.

One gradient step is the exact per-sensor arithmetic of
:func:`consensus.estimators.dac.run_distributed` (``move``, ``local_term``, ``first_round``, ``mix``;
neighbours summed in increasing id order), on plain floats (:mod:`consensus.problem.local`),
one STATE message per round through the sensor's :class:`~agents.transport.link.SensorLink`,
and one TELEMETRY row (position, G_hat_i, drop counts) per step. A position or estimate
that stops being finite ends the loop (:class:`agents.agent.exits.Diverged`): the
step is not reported, the monitor is told. Without ``[network]``
every agent sends its phi_i to all others and moves with the exact G = sum_j phi_j
(increasing j): the all-to-all law, Euler only.

The life of the process around this loop (session, handshake, READY/START, DONE/END)
is :mod:`agents.agent.process`; which loop runs is decided in :mod:`agents.agent.roles`.
"""

from agents.agent.exits import check_finite
from agents.agent.fingerprint import check_fingerprints
from consensus.problem.local import first_round_floats, mix_floats
from scenarios.fields import ScenarioError

__all__ = ["Sensor"]


class Sensor:
    """The loop of one sensor: a thin shell over :mod:`consensus.estimators.dac`.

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
            self.rounds = net["rounds_per_step"]
            # Every weight kind from the whole graph (the degrees were checked above); the
            # optimal weights and finite-time plans were compared in the handshake.
            check_fingerprints(i, link)
            self.w_ii, self.w = plan.weights_of(i, net["weights"])

    def wait_for_law(self, step, s_i=None):
        """Return the law of gradient step ``step``, taken from position ``s_i``.

        Here the law never changes; a tracking sensor (:mod:`agents.agent.tracking`)
        measures, publishes and waits for the fusion's estimate in this hook, hence its
        name. ``s_i = None`` asks for the law of the initial local terms.
        """
        return self.law

    def run(self):
        """Run every step; return the last step reported."""
        return self._run_all_to_all() if self.all_to_all else self._run_dac()

    def _run_dac(self):
        # consensus.estimators.dac.run_distributed for one sensor, on plain floats (consensus.problem.local):
        # positions are d-tuples, x and G_hat flat row-major d * d sequences.
        link, i, n, w_ii = self.link, self.i, self.n, self.w_ii
        weights = [self.w[j] for j in link.neighbours]
        law = self.wait_for_law(0)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(i).phi(s)
        x = phi
        G_hat = [n * v for v in x]
        link.report(0, s, G_hat)
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.wait_for_law(k, s).local(i)
            link.send(k, 0, x)
            s = local.move(s, G_hat)
            check_finite(i, k + 1, s)
            phi_new = local.phi(s)
            x = first_round_floats(x, w_ii, zip(weights, link.gather(k, 0)), phi_new, phi)
            phi = phi_new
            for r in range(1, self.rounds):
                link.send(k, r, x)
                x = mix_floats(x, w_ii, zip(weights, link.gather(k, r)))
            k += 1
            G_hat = [n * v for v in x]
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
