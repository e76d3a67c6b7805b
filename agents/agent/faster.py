"""The loops of one sensor for the estimators "accelerated" and "finite_time".

Each step is the exact per-sensor arithmetic of the one-process runner
(:func:`consensus.estimators.accelerated.run_accelerated`, :func:`consensus.estimators.finite_time.run_finite_time`)
on plain floats, in the same order, neighbours in increasing id order, so the processes
engine reproduces the reference engine bit for bit. Both send ``x_i`` only (one STATE
message of d * d floats per round, as "dac"); the weights, the momentum (resolved into
the scenario) and the finite-time plan are computed by every agent from the graph.

- ``"accelerated"``: registers ``x = x' = phi_i(0)``; a step: move with ``G_hat_i = n x``,
  shift both registers by the change of ``phi_i``, then ``m`` rounds
  (:func:`~consensus.estimators.accelerated.accelerated_round`). Unlike "dac", round 0 is sent after
  the move and the shift.
- ``"finite_time"``: a step: move, restart from ``x = phi_i(new)``, then the plan's K
  rounds (:func:`~consensus.estimators.finite_time.finite_time_round`); ``rounds_per_step`` is K.
"""

from agents.agent.exits import check_finite
from agents.agent.sensor import Sensor
from consensus.estimators.accelerated import accelerated_round, accelerated_shift, check_momentum
from consensus.estimators.finite_time import finite_time_round, plan_for

__all__ = ["FASTER_ESTIMATORS", "FasterSensor"]

#: The estimators of this loop.
FASTER_ESTIMATORS = ("accelerated", "finite_time")


class FasterSensor(Sensor):
    """The loop of one sensor with estimator "accelerated" or "finite_time".

    Parameters
    ----------
    As :class:`agents.agent.sensor.Sensor`.
    """

    def __init__(self, scenario, plan, i, link, heard_degrees):
        super().__init__(scenario, plan, i, link, heard_degrees)
        net = scenario["network"]
        self.estimator = net["estimator"]
        if self.estimator not in FASTER_ESTIMATORS:
            raise ValueError(f"network.estimator: FasterSensor runs {FASTER_ESTIMATORS}, not {self.estimator!r}")
        if self.estimator == "accelerated":
            self.momentum = check_momentum(net["momentum"])
        else:
            self.plan = plan_for(plan.edges(), self.n, net["weights"])

    def run(self):
        """Run every step; return the last step reported."""
        return self._run_accelerated() if self.estimator == "accelerated" else self._run_finite_time()

    def _start(self):
        law = self.wait_for_law(0)
        s = tuple(float(v) for v in self.s0)
        phi = law.local(self.i).phi(s)
        self.link.report(0, s, [self.n * v for v in phi])
        return s, phi

    def _run_accelerated(self):
        link, i, n, w_ii, beta = self.link, self.i, self.n, self.w_ii, self.momentum
        weights = [self.w[j] for j in link.neighbours]
        s, phi = self._start()
        x, prev = list(phi), list(phi)
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.wait_for_law(k, s).local(i)
            s = local.move(s, [n * v for v in x])
            check_finite(i, k + 1, s)
            phi_new = local.phi(s)
            x, prev = accelerated_shift(x, prev, phi_new, phi)
            phi = phi_new
            for r in range(self.rounds):
                link.send(k, r, x)
                x, prev = accelerated_round(x, prev, w_ii, zip(weights, link.gather(k, r)), beta)
            k += 1
            G_hat = [n * v for v in x]
            check_finite(i, k, s, G_hat)
            link.report(k, s, G_hat)
        return k

    def _run_finite_time(self):
        link, i, n, w_ii = self.link, self.i, self.n, self.w_ii
        weights = [self.w[j] for j in link.neighbours]
        s, phi = self._start()
        x = list(phi)
        k = 0
        while k < self.steps and not link.agree_stop(k):
            local = self.wait_for_law(k, s).local(i)
            s = local.move(s, [n * v for v in x])
            check_finite(i, k + 1, s)
            x = list(local.phi(s))
            for r, (root, divisor) in enumerate(zip(self.plan.roots, self.plan.divisors)):
                link.send(k, r, x)
                x = finite_time_round(x, w_ii, zip(weights, link.gather(k, r)), root, divisor)
            k += 1
            G_hat = [n * v for v in x]
            check_finite(i, k, s, G_hat)
            link.report(k, s, G_hat)
        return k
