"""One sensor of a consensus-fusion tracking run (``tracking.fusion = "consensus"``).

No central filter: the sensor keeps its own estimate ``(x_i, P_i)`` (an extended
information filter, :mod:`consensus.tracking.infofilter`) and averages the filter information with
its neighbours in the same round messages as G_hat_i's state. Its round state is the flat
vector ``z_i = [x_G (d*d) | x_info (d*d + d)]`` of :mod:`consensus.tracking.info_rounds`, starting at
``[phi_i(s0, x0) | 0]``. Time step ``k`` (``t_k = k dt``):

1. ``k > 0``: ``(x_i, P_i) <- predict_i(x_i, P_i, dt=dt, q=q, model=...)`` (``tracking.process_model``;
   with ``"constant_velocity"`` the state is ``[p | v]`` and the sensor steers by its position part);
2. measure ``m_i = measure_range(p_k, s_i, sigma_i, z_ik)`` (its own noise stream) and
   compute ``c = contribution_i(x_i, s_i, m_i, sigma_i)``; its estimator node takes it in
   at once (``node.shift``: estimator ``"dac"`` ``x_info <- x_info + c - c_old``, ``"flow"``
   the local term becomes ``[phi_old | c]``);
3. ``gradient_steps_per_update`` times: send ``z_i``, move with
   ``replace(law, p=x_i).local(i).move(s_i, n_alive x_G)``, ``phi_new`` its phi there,
   ``node.inject`` it (G's block), then the step's rounds on the whole stacked vector
   (the estimator's own, :mod:`consensus.estimators.base`; dac's round 0 adds the change
   of phi to G's block only);
4. ``(x_i, P_i) <- fuse_i(x_i, P_i, x_info, n_alive)``.

With ``tracking.consensus = "hybrid"``, ``"information_weighted"``, ``"squared_ranges"``,
``"common_point"`` or ``"common_point_shared"`` the vector injected in step 2 and the fusion of step 4
are those of :mod:`consensus.tracking.weighted` (the contribution and the prior's information; for the
last three the range, where it was measured from and its sigma), as in the reference.

This is :func:`consensus.tracking.fusion.run_consensus_tracking` for one sensor, in the
same order with the same functions, so without faults a processes run reproduces the
reference bit for bit. Every telemetry row carries, after ``s_i`` and ``G_hat_i``, the
sensor's ``x_i`` and ``P_i`` after that gradient step (at the last gradient step of a time
step, after the fusion: the posterior of that time step). Nothing goes to a fusion: the
monitor only observes.
"""

from dataclasses import replace

import numpy as np

from agents.agent.robust import RobustSensor
from consensus.tracking.infofilter import contribution_i, predict_i
from consensus.tracking.weighted import block_size, contribute, fuse
from consensus.tracking.ranging import measure_range, noise_stream
from scenarios.tracking_schema import tracking_spec

__all__ = ["ConsensusTrackingSensor"]


class ConsensusTrackingSensor(RobustSensor):
    """A sensor that tracks the target with its own filter, fused by consensus.

    Parameters
    ----------
    scenario : scenarios.Scenario
        With ``[tracking]``, ``fusion = "consensus"`` and a ``[network]``.
    plan : agents.plan.RunPlan
    i : int
    link : agents.transport.link.SensorLink
        A :class:`~agents.transport.robust_link.RobustLink` when the run survives
        departures (estimator ``"flow"``); round messages of ``plan.round_size`` numbers.
    heard_degrees : dict int -> int
    """

    def __init__(self, scenario, plan, i, link, heard_degrees):
        super().__init__(scenario, plan, i, link, heard_degrees)
        spec = tracking_spec(scenario)
        self.law = scenario.law(p=spec.initial_estimate)
        self.robust = plan.survives_departures
        self.per_update, self.time_steps = spec.gradient_steps, spec.steps
        self.motion, self.dt, self.q = spec.motion, spec.dt, spec.process_noise
        self.x0, self.P0 = spec.filter_start()
        self.model = spec.process_model
        self.sigma = float(scenario["sensors"]["sigmas"][i])
        self.noise = noise_stream(scenario.seed, i)
        self.d = scenario.dim
        self.consensus = spec.consensus

    def n_alive(self):
        """Return how many sensors are in the run, as this sensor knows it."""
        return super().n_alive() if self.robust else self.n

    def run(self):
        """Run every time step; return the last gradient step reported."""
        link, i, d, io = self.link, self.i, self.d, self.io
        gd = d * d
        s = tuple(float(v) for v in self.s0)
        x, P = np.array(self.x0, dtype=float), np.array(self.P0, dtype=float)
        phi = self.law.local(i).phi(s)  # about the initial estimate
        c_old = [0.0] * block_size(d, self.consensus, self.model)
        node = self.start_node(list(phi) + c_old)
        link.report(0, s, [self.n * v for v in node.x[:gd]], self._row(x, P, d, x))
        step = 0
        for k in range(self.time_steps):
            if k:
                x, P = predict_i(x, P, dt=self.dt, q=self.q, model=self.model)
            m = measure_range(self.motion.position(k * self.dt), s, self.sigma, self.noise.standard_normal())
            c = contribute(self.consensus, x, P, contribution_i(x, s, m, self.sigma), self.n_alive(),
                           s_i=s, m_i=m, sigma_i=self.sigma).tolist()
            node.shift(gd, c, c_old)  # the information block takes the new contribution now
            c_old = c
            for g in range(self.per_update):
                if self.robust:
                    self.scheduled_fault(step)
                n_alive = self.n_alive()
                steer = x
                own = replace(self.law, p=x[:d]).local(i)
                io.send(step, 0, node.message(0, io.hood()))
                s = own.move(s, [n_alive * v for v in node.x[:gd]])
                phi_new = own.phi(s)
                node.inject(phi_new, phi)  # G's block; the information block stays
                for r in range(self.rounds):
                    if r:
                        io.send(step, r, node.message(r, io.hood()))
                    received = io.gather(step, r)
                    node.update(r, io.hood(), received)
                phi = phi_new
                step += 1
                if g == self.per_update - 1:
                    x, P = fuse(self.consensus, x, P, node.x[gd:], n_alive)
                link.report(step, s, [n_alive * v for v in node.x[:gd]], self._row(x, P, d, steer))
        return step

    def _row(self, x, P, d, steer):
        """Return the telemetry numbers of the filter: the position's estimate and covariance, with a
        velocity state also the position that steered the gradient step."""
        row = [*x[:d].tolist(), *np.ravel(P[:d, :d]).tolist()]
        return row + steer[:d].tolist() if self.model == "constant_velocity" else row
