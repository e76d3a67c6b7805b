"""Tracking with no central filter on arrays: :func:`consensus.tracking.fusion.run_consensus_tracking`, all at once.

The same time steps in the same order as the reference (departures, predict, measure,
contribute and inject, ``gradient_steps`` moves each with ``rounds_per_step`` rounds on
the stacked state, fuse), every sensor still taking part at once:

- the filters are :mod:`consensus.vectorized.infofilter` (the per-sensor filter's bits);
- the move is :meth:`consensus.problem.local.LocalLaw.move` with each sensor's own estimate as its
  target (:func:`~consensus.vectorized.arith.local_move` with one target per sensor) and
  ``G_hat_i = n_alive x_G,i``, the local terms :func:`consensus.problem.local.phi` about it;
- the rounds are :class:`~consensus.vectorized.info_network.InfoArrays`.

It returns the reference's :class:`~consensus.tracking.fusion.ConsensusTrackingRecord`
(every step kept, as the reference keeps it).
"""

import numpy as np

from consensus.tracking.fusion import ConsensusTrackingRecord, TrackingRun, _checked, survivor_optimality_error
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from consensus.vectorized.info_network import InfoArrays
from consensus.tracking.weighted import block_size
from consensus.vectorized.infofilter import contribute_all, contributions, fuse_kind_all, measure_ranges, predict_all
from consensus.vectorized.network import edges_of

__all__ = ["run_consensus_tracking"]


def run_consensus_tracking(law, s0, graph, motion, z, sigmas, x0, P0, *, dt: float, q: float,
                           gradient_steps: int = 1, rounds_per_step: int = 1, weights: str = "metropolis",
                           estimator: str = "dac", moving: bool = True, departures=None, loss: float = 0.0,
                           seed: int = 0, consensus: str = "measurements",
                           model: str = "random_walk") -> ConsensusTrackingRecord:
    """Return the :class:`ConsensusTrackingRecord` of :func:`consensus.tracking.fusion.run_consensus_tracking`.

    Same arguments (without ``fuse``: the filter is that of ``consensus``, :mod:`consensus.tracking.weighted`),
    ``graph`` a networkx graph on nodes ``0..n-1``. Departures and lost messages need
    ``estimator = "flow"`` here (what the scenarios allow).

    Raises
    ------
    ValueError
        For inconsistent shapes, non-finite numbers or counts below 1 (the reference's
        checks), and for departures or loss with estimator "dac".
    consensus.problem.placement.PlacementError
        If ``x0`` sits on a sensor.
    """
    s0, z, sigmas, x0, P0 = _checked(s0, graph, z, sigmas, x0, P0, gradient_steps, rounds_per_step, model)
    departures = dict(departures or {})
    if departures and estimator != "flow":
        raise ValueError("departures: the vectorized consensus tracking runs them with estimator 'flow' only")
    arrays = LawArrays.of(law)
    d = s0.shape[1]
    g0, _ = local_bearings(np.ascontiguousarray(s0.T), x0[:d])
    net = InfoArrays(edges_of(graph, len(s0)), local_phi(g0, arrays.c2), estimator=estimator, weights=weights,
                     loss=loss, seed=seed, block=block_size(d, consensus, model))
    run = _Run(law, arrays, s0, sigmas, x0, P0, departures, net)
    run.consensus, run.model = consensus, model
    return run.drive(motion, z, dt, q, gradient_steps, rounds_per_step, moving)


class _Run(TrackingRun):
    """The state of every sensor: positions, own filters, the consensus arrays."""

    def __init__(self, law, arrays, s0, sigmas, x0, P0, departures, net):
        self.law, self.arrays, self.sigmas, self.departures, self.net = law, arrays, sigmas, departures, net
        self.n, self.d = np.shape(s0)
        self.s = np.array(s0, dtype=float)
        self.x = np.tile(np.asarray(x0, dtype=float), (self.n, 1))
        self.P = np.tile(np.asarray(P0, dtype=float), (self.n, 1, 1))
        self.rows, self.failure, self.left = [], "", {}
        self.traj = [self._snapshot()]

    def _snapshot(self):
        n, d = self.n, self.d
        return self.s.copy(), self.x[:, :d].copy(), self.net.G_hat().reshape(n, d, d), self.net.alive.copy()

    def time_step(self, k, t, p, z_k, dt, q, gradient_steps, m, moving):
        self._leave(k * gradient_steps)
        live = self.net.live()
        measured_from = self.s.copy()
        if k:
            self.x[live], self.P[live] = predict_all(self.x[live], self.P[live], dt=dt, q=q, model=self.model)
        ranges = measure_ranges(p, self.s[live], self.sigmas[live], z_k[live])
        c = contributions(self.x[live], self.s[live], ranges, self.sigmas[live])
        self.net.measured(live, contribute_all(self.consensus, self.x[live], self.P[live], c, len(live),
                                               self.s[live], ranges, self.sigmas[live]))
        opt = survivor_optimality_error(measured_from, p, self.law.c, self.net.alive)
        for g in range(gradient_steps):
            if g:
                self._leave(k * gradient_steps + g)
            self._gradient_step(k * gradient_steps + g, m, moving)
        live = self.net.live()
        n_alive = int(self.net.alive.sum())
        self.x[live], self.P[live] = fuse_kind_all(self.consensus, self.x[live], self.P[live], self.net.info()[live],
                                                   n_alive)
        d = self.d
        self.check(self.x[:, :d])
        self.rows.append((t, p, measured_from, opt, self.net.alive.copy(), self.x[:, :d].copy(),
                          self.P[:, :d, :d].copy()))

    def _gradient_step(self, step, m, moving):
        live = self.net.live()
        own = self.arrays.rows(live).about(np.ascontiguousarray(self.x[live, :self.d].T))
        if moving:
            G_hat = self.net.G_hat()[live]
            self.s[live] = local_move(own, np.ascontiguousarray(self.s[live].T), G_hat).T
        self.check()
        g, _ = local_bearings(np.ascontiguousarray(self.s[live].T), own.p)
        self.net.rounds(step, m, local_phi(g, own.c2))
        self.traj.append(self._snapshot())

