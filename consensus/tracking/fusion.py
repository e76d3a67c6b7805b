"""Tracking with no central filter: every sensor runs its own information filter.

``tracking.fusion = "consensus"``. One time step ``k`` (``t_k = k dt``) of
:func:`run_consensus_tracking`, for every sensor ``i`` still taking part:

1. the true target is ``p_k = motion.position(t_k)``;
2. predict its own filter, ``(x_i, P_i) <- predict_i(x_i, P_i, dt=dt, q=q)`` (not at
   ``k = 0``), measure ``m_i = measure_range(p_k, s_i, sigma_i, z_ik)``, compute its
   contribution ``c_i = contribution_i(x_i, s_i, m_i, sigma_i)`` about its prior and
   inject it into its information state (:meth:`InfoNetwork.measured`);
3. ``gradient_steps`` times: move by the dac law with its own estimate as the target,
   ``move(replace(law, p=x_i), i, s_i, G_hat_i)``, ``phi_i = local_term(s_i, x_i, c_i)``,
   then ``rounds_per_step`` consensus rounds on ``[x_G | x_info]``
   (:mod:`consensus.tracking.info_rounds`);
4. fuse: ``(x_i, P_i) <- fuse_i(x_i, P_i, x_info,i, n_alive)``; this posterior is the
   sensor's estimate of ``p_k``.

A sensor thus steers the gradient steps of time step k by its prior (its posterior of
step k - 1: ``F = I``), and fuses the time step's measurements after the ``m g`` rounds
that spread them. At ``k = 0`` the information state starts at 0, so after the rounds
``x_info = W^(m g) c(0)``: with one round a sensor knows its neighbours' first ranges
but not those further away; the lag is part of the dynamic average, and ``n`` times it
is still the information of every measurement, taken over the network (each
measurement's weight in a sensor's running information tends to 1, see docs/tracking.md).

Everything maps arrays to arrays; the noise is the one of :mod:`consensus.tracking.ranging`.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from consensus.estimators.dac import move
from consensus.faults.runs import survivor_bound
from consensus.network.graphs import GraphError
from consensus.problem.divergence import start_box, tracking_check
from consensus.tracking.info_rounds import InfoNetwork
from consensus.tracking.process import state_dim
from consensus.tracking.infofilter import contribution_i, fuse_i, predict_i
from consensus.tracking.weighted import block_size, contribute, fuse as fuse_kind
from consensus.problem.placement import PlacementError, bearings, fisher_G, local_term
from consensus.tracking.ranging import measure_range
from consensus.tracking.central import TrackingRecord

__all__ = ["ConsensusTrackingRecord", "TrackingRun", "run_consensus_tracking"]


@dataclass
class ConsensusTrackingRecord(TrackingRecord):
    """A :class:`~consensus.tracking.central.TrackingRecord` with every sensor's own filter.

    The inherited ``estimate`` / ``P`` are the mean over the sensors taking part of
    their posteriors / covariances, ``steering`` the mean of their steering estimates.

    Attributes
    ----------
    sensor_estimate : ndarray, shape (K, n, d)
        Every sensor's posterior at ``t_k`` (a sensor that left keeps its last one).
    sensor_P : ndarray, shape (K, n, d, d)
    sensor_steering : ndarray, shape (K * gradient_steps + 1, n, d)
        The estimate each sensor steered each gradient step by (row 0: the initial one).
    alive : ndarray of bool, shape (K, n)
        Who took part in the fusion of ``t_k``.
    departures : dict
        Sensor -> the gradient step from which it took no part (those that happened).
    lost : int
        Round messages lost to the ``loss`` injection.
    """

    sensor_estimate: np.ndarray | None = None
    sensor_P: np.ndarray | None = None
    sensor_steering: np.ndarray | None = None
    alive: np.ndarray | None = None
    departures: dict = field(default_factory=dict)
    lost: int = 0


def survivor_optimality_error(s, p, c, alive) -> float:
    """Return the optimality error about ``p`` of the sensors flagged ``alive``."""
    idx = np.flatnonzero(alive)
    G = fisher_G(bearings(s[idx], p), c[idx])
    return float(np.sum(G * G)) - survivor_bound(c[idx], len(p))[1]


def run_consensus_tracking(law, s0, graph, motion, z, sigmas, x0, P0, *, dt: float, q: float,
                           gradient_steps: int = 1, rounds_per_step: int = 1, weights: str = "metropolis",
                           estimator: str = "dac", moving: bool = True, departures=None, loss: float = 0.0,
                           seed: int = 0, fuse=fuse_i, consensus: str = "measurements",
                           model: str = "random_walk") -> ConsensusTrackingRecord:
    """Return the :class:`ConsensusTrackingRecord` of consensus tracking over ``len(z)`` steps.

    Parameters
    ----------
    law : consensus.problem.law.Law
        The gradient law; each sensor replaces its ``p`` by its own estimate.
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``: the rounds' graph.
    motion : object with ``position(t)``
    z : ndarray, shape (K, n)
        Standard normal draws (:func:`consensus.tracking.ranging.noise_draws`).
    sigmas : ndarray, shape (n,)
    x0 : ndarray, shape (D,)
        Every sensor's initial state: the estimate (d), with ``model = "constant_velocity"``
        followed by the velocity (d); the record holds the position part.
    P0 : ndarray, shape (D, D)
    dt, q : float
    gradient_steps : int
        Gradient steps (each with ``rounds_per_step`` rounds) per time step.
    rounds_per_step : int
    weights : {"metropolis", "max_degree"}
    estimator : {"dac", "flow"}
    moving : bool
        False: the sensors hold their initial placement (the rounds still run).
    departures : mapping int -> int, optional
        Sensor -> the gradient step from which it takes no part (it neither measures nor
        moves nor sends from then on).
    loss : float
        Probability that one round message is lost (:func:`consensus.faults.loss.loss_draw`).
    seed : int
        Root of the loss draws.
    fuse : callable, optional
        ``fuse(x_i, P_i, info_i, n_alive) -> (x, P)``, :func:`consensus.tracking.infofilter.fuse_i`
        (a variant may be put in its place, e.g. to show what double counting does); used
        with ``consensus = "measurements"`` only.
    consensus : {"measurements", "hybrid", "information_weighted", "squared_ranges", "common_point", "common_point_shared"}
        ``tracking.consensus``: what the information block averages and how it is fused
        (:mod:`consensus.tracking.weighted`).
    model : {"random_walk", "constant_velocity"}
        The filters' process model (:mod:`consensus.tracking.process`).

    A run whose estimate or target reaches a sensor, whose survivors' graph falls apart
    or whose fused information is not positive definite stops early; the record keeps
    what ran and says why in ``failure``.

    Raises
    ------
    ValueError
        For inconsistent shapes, non-finite numbers or counts below 1.
    consensus.problem.placement.PlacementError
        If ``x0`` sits on a sensor (there is no first local term).
    """
    s0, z, sigmas, x0, P0 = _checked(s0, graph, z, sigmas, x0, P0, gradient_steps, rounds_per_step, model)
    if consensus != "measurements":
        fuse = lambda x_i, P_i, info_i, n: fuse_kind(consensus, x_i, P_i, info_i, n)  # noqa: E731
    d = s0.shape[1]
    run = _Run(law, s0, sigmas, x0, P0, dict(departures or {}), fuse,
               InfoNetwork(graph, [local_term(s0[i], x0[:d], law.c[i]) for i in range(len(s0))],
                           estimator=estimator, weights=weights, loss=loss, seed=seed,
                           block=block_size(d, consensus, model)))
    run.consensus, run.model = consensus, model
    return run.drive(motion, z, dt, q, gradient_steps, rounds_per_step, moving)


def _checked(s0, graph, z, sigmas, x0, P0, gradient_steps, rounds_per_step, model="random_walk"):
    s0, z = np.asarray(s0, dtype=float), np.asarray(z, dtype=float)
    sigmas, x0, P0 = (np.asarray(v, dtype=float) for v in (sigmas, x0, P0))
    if s0.ndim != 2 or graph.number_of_nodes() != len(s0):
        raise ValueError(f"s0: expected shape (n, d) with n = {graph.number_of_nodes()} graph nodes, "
                         f"got {s0.shape}")
    n, d = s0.shape
    D = state_dim(d, model)
    for name, v, shape in (("z", z, (len(z), n)), ("sigmas", sigmas, (n,)), ("x0", x0, (D,)), ("P0", P0, (D, D))):
        if v.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {v.shape}")
    if not all(np.isfinite(v).all() for v in (s0, z, sigmas, x0, P0)):
        raise ValueError("s0, z, sigmas, x0, P0: not finite")
    if gradient_steps < 1 or rounds_per_step < 1:
        raise ValueError(f"gradient_steps, rounds_per_step: expected >= 1, got {gradient_steps}, "
                         f"{rounds_per_step}")
    return s0, z, sigmas, x0, P0


class TrackingRun:
    """What the reference and the vectorized consensus-tracking runners share: the time loop,
    the departures, the record.

    A subclass sets ``n``, ``d``, ``departures``, ``net`` (with ``depart``, ``lost``) and
    ``rows``, ``traj``, ``failure``, ``left``, and defines ``time_step``.
    """

    def drive(self, motion, z, dt, q, gradient_steps, rounds_per_step, moving):
        """Run every time step of ``z``; stop at the first failure; return the record."""
        try:
            for k in range(len(z)):
                self.time_step(k, k * dt, motion.position(k * dt), z[k], dt if k else 0.0, q,
                               gradient_steps, rounds_per_step, moving)
        except (PlacementError, GraphError, np.linalg.LinAlgError) as exc:
            self.failure = f"time step {len(self.rows)}: {exc}"
        return self.record()

    def check(self, x=None):
        """Stop the run (a PlacementError) at a sensor out of the start's box or an estimate not finite.

        :func:`consensus.problem.divergence.tracking_check` of the positions (and ``x``, the
        estimates, when given), naming step ``len(traj)``: the gradient step being taken.
        """
        if getattr(self, "box", None) is None:
            self.box = start_box(self.traj[0][0])
        tracking_check(len(self.traj), np.asarray(self.s), self.box, self.law.h, x)

    def _leave(self, step):
        for i in sorted(i for i, when in self.departures.items() if when == step):
            self.left[i] = step
            self.net.depart(i)

    def record(self):
        """Return the :class:`ConsensusTrackingRecord` of the rows (one per measurement: t,
        truth, measured from, optimality error, alive, every x_i, every P_i) and the
        trajectory (one per gradient step: positions, steering, G_hat, live)."""
        n, d, rows = self.n, self.d, self.rows
        if rows:
            t, p, s, opt, alive, x, P = (np.array(col) for col in zip(*rows))
        else:
            t, p, s, opt = np.zeros(0), np.zeros((0, d)), np.zeros((0, n, d)), np.zeros(0)
            alive, x, P = np.zeros((0, n), bool), np.zeros((0, n, d)), np.zeros((0, n, d, d))
        positions, steer, G_hat, live = (np.array(col) for col in zip(*self.traj))
        w = alive[..., None] / alive.sum(axis=1)[:, None, None]
        w_steer = live[..., None] / live.sum(axis=1)[:, None, None]
        return ConsensusTrackingRecord(
            t=t.astype(float),
            truth=p.reshape(-1, d), estimate=(w * x).sum(axis=1),
            P=(w[..., None] * P).sum(axis=1), measured_from=s.reshape(-1, n, d),
            optimality_error=opt.astype(float), positions=positions,
            steering=(w_steer * steer).sum(axis=1), G_hat=G_hat, failure=self.failure,
            sensor_estimate=x.reshape(-1, n, d), sensor_P=P.reshape(-1, n, d, d),
            sensor_steering=steer, alive=alive.reshape(-1, n),
            departures=dict(self.left), lost=self.net.lost)


class _Run(TrackingRun):
    """The state of every sensor: positions, own filters, the consensus network."""

    def __init__(self, law, s0, sigmas, x0, P0, departures, fuse, net):
        self.law, self.sigmas, self.departures, self.fuse, self.net = law, sigmas, departures, fuse, net
        self.n, self.d = np.shape(s0)
        self.s = [np.array(row, dtype=float) for row in s0]
        self.x = [np.array(x0, dtype=float) for _ in range(self.n)]
        self.P = [np.array(P0, dtype=float) for _ in range(self.n)]
        self.rows, self.failure, self.left = [], "", {}
        self.traj = [self._snapshot()]

    def _snapshot(self):
        G_hat = np.array([self.net.G_hat(i) for i in range(self.n)])
        return np.array(self.s), np.array(self.x)[:, :self.d], G_hat, self.net.alive.copy()

    def time_step(self, k, t, p, z_k, dt, q, gradient_steps, m, moving):
        self._leave(k * gradient_steps)
        live = self.net.live()
        measured_from = np.array(self.s)
        for i in live:
            if k:
                self.x[i], self.P[i] = predict_i(self.x[i], self.P[i], dt=dt, q=q, model=self.model)
            m_i = measure_range(p, self.s[i], self.sigmas[i], z_k[i])
            c_i = contribution_i(self.x[i], self.s[i], m_i, self.sigmas[i])
            self.net.measured(i, contribute(self.consensus, self.x[i], self.P[i], c_i, len(live),
                                            s_i=self.s[i], m_i=m_i, sigma_i=self.sigmas[i]))
        opt = survivor_optimality_error(measured_from, p, self.law.c, self.net.alive)
        for g in range(gradient_steps):
            if g:
                self._leave(k * gradient_steps + g)
            self._gradient_step(k * gradient_steps + g, m, moving)
        n_alive = int(self.net.alive.sum())
        for i in self.net.live():
            self.x[i], self.P[i] = self.fuse(self.x[i], self.P[i], self.net.info(i), n_alive)
        d = self.d
        self.check(np.array(self.x)[:, :d])
        self.rows.append((t, p, measured_from, opt, self.net.alive.copy(), np.array(self.x)[:, :d],
                          np.array(self.P)[:, :d, :d]))

    def _gradient_step(self, step, m, moving):
        live, law = self.net.live(), self.law
        phi_new = {}
        d = self.d
        for i in live:
            law_i = replace(law, p=self.x[i][:d])
            if moving:
                self.s[i] = move(law_i, i, self.s[i], self.net.G_hat(i))
        self.check()
        for i in live:
            phi_new[i] = local_term(self.s[i], self.x[i][:d], law.c[i])
        self.net.rounds(step, m, phi_new)
        self.traj.append(self._snapshot())
