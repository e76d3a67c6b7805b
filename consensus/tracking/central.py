"""Algorithm 1: range measurements, EKF estimate, gradient steps about the estimate.

One time step ``k`` (``t_k = k dt``, ``k = 0 .. K-1``):

1. the true target is ``p_k = motion.position(t_k)``;
2. every sensor ``i`` draws the next number ``z_ik`` of its own stream
   :func:`noise_stream` ``(seed, i)`` and measures, from where it is,
   ``m_i = measure_range(p_k, s_i, sigma_i, z_ik)``;
3. the fusion step :func:`consensus.tracking.ekf.ekf_step` turns ``(x, P)``, all ``s_i`` and all
   ``m_i`` into the new estimate ``p_hat_k`` (``dt = 0`` at ``k = 0``: update only);
4. the sensors take ``gradient_steps`` steps of law (8) with ``p_hat_k`` as the target:
   all-to-all (:class:`AllToAll`), the dac law (:class:`Dac`, whose local terms
   ``phi_i`` are taken about ``p_hat_k`` too) or not at all (:class:`Still`).

Everything here maps arrays to arrays; the streams are created from the seed.
"""

from dataclasses import dataclass, replace

import numpy as np

from consensus.problem.bounds import optimality_error
from consensus.estimators.base import Setup
from consensus.estimators.dac import DAC
from consensus.estimators.rounds import Rounds
from consensus.tracking.ekf import ekf_step
from consensus.network.graphs import edges_of
from consensus.problem.law import INTEGRATORS, History
from consensus.problem.divergence import finite_floats, start_box, tracking_check
from consensus.problem.local import phi as local_phi
from consensus.problem.placement import PlacementError, bearings, fisher_G
from consensus.tracking.ranging import measure_range, noise_draws, noise_stream

__all__ = [
    "AllToAll",
    "Dac",
    "DacState",
    "Still",
    "TrackingRecord",
    "measure_range",
    "noise_draws",
    "noise_stream",
    "run_tracking",
    "tracking_history",
    "tracking_metrics",
    "true_optimality_error",
]


def true_optimality_error(s, p, c):
    """Return the optimality error of placement ``s`` about the (true) target ``p``."""
    return optimality_error(fisher_G(bearings(s, p), c), c)


@dataclass(frozen=True)
class AllToAll:
    """Every sensor knows the true G of the placement about the estimate (the paper)."""

    integrator: str = "euler"

    def start(self, s0, p_hat, c):
        """Return the initial state: the placement, shape (n, d)."""
        return np.array(s0, dtype=float)

    def step(self, state, law):
        """Return the placement after one step of ``law`` (its ``p`` is the estimate)."""
        return INTEGRATORS[self.integrator](law, state)

    def positions(self, state):
        """Return the placement of a state, shape (n, d)."""
        return state

    def G_hat(self, state):
        """Return None: there is no estimate of G."""
        return None


@dataclass(frozen=True)
class Still(AllToAll):
    """Sensors held at their initial placement (the paper's stationary comparison)."""

    def step(self, state, law):
        """Return the same placement."""
        return state


@dataclass
class DacState:
    """Per-sensor state of the dac law: positions, every sensor's estimator node, last local terms."""

    s: list
    net: object
    phi: list


@dataclass(frozen=True)
class Dac:
    """The dac law (estimator "dac", its per-sensor :class:`~consensus.estimators.dac.DacNode`) over
    ``graph``, with ``phi_i`` taken about the estimate.

    ``x_i(0) = phi_i(s_i(0), p_hat(0))`` with the initial estimate. After a move,
    ``x_i <- sum_j w_ij x_j + phi_i(new) - phi_i(old)`` where ``phi_i(old)`` is the term
    this sensor injected last (about the estimate of its time), so ``sum_i x_i`` stays
    ``sum_i phi_i`` as the estimate changes. The rounds are those of every other engine
    (:class:`consensus.estimators.rounds.Rounds`), on plain floats.
    """

    graph: object
    rounds_per_step: int = 1
    weights: str = "metropolis"

    def start(self, s0, p_hat, c):
        """Return the initial :class:`DacState`."""
        s = [tuple(float(v) for v in row) for row in np.asarray(s0, dtype=float)]
        p_hat = [float(v) for v in p_hat]
        phi = [local_phi(s[i], p_hat, float(c[i])) for i in range(len(s))]
        setup = Setup(n=len(s), dim=len(p_hat), edges=edges_of(self.graph), weights=self.weights,
                      rounds_per_step=self.rounds_per_step)
        return DacState(s, Rounds(DAC, self.graph, setup, None, phi), phi)

    def step(self, state, law):
        """Return the state after one move and ``rounds_per_step`` consensus rounds."""
        net, n = state.net, len(state.s)
        live = list(range(n))
        s = [law.local(i).move(state.s[i], [n * v for v in net.nodes[i].x]) for i in live]
        if not all(finite_floats(row) for row in s):
            raise PlacementError("the positions stopped being finite; their bearings are undefined")
        phi = [law.local(i).phi(s[i]) for i in live]
        for i in live:
            net.nodes[i].inject(phi[i], state.phi[i])
        for r in range(self.rounds_per_step):
            net.round(0, r, live)
        return DacState(s, net, phi)

    def positions(self, state):
        """Return the placement of a state, shape (n, d)."""
        return np.array(state.s)

    def G_hat(self, state):
        """Return every sensor's ``G_hat_i = n x_i``, shape (n, d, d)."""
        n, d = len(state.s), len(state.s[0])
        return n * np.array([node.x for node in state.net.nodes]).reshape(n, d, d)


@dataclass
class TrackingRecord:
    """What one tracking run produced; arrays over the K time steps or the gradient steps.

    Attributes
    ----------
    t, truth, estimate, P : ndarray, shapes (K,), (K, d), (K, d, d)
        Time, true target, EKF estimate after the update at ``t`` and its covariance.
    measured_from : ndarray, shape (K, n, d)
        The placement that took the measurements at ``t``.
    optimality_error : ndarray, shape (K,)
        That placement's optimality error about the true target.
    positions : ndarray, shape (K * gradient_steps + 1, n, d)
        The placement after each gradient step (row 0: the initial placement).
    steering : ndarray, shape (K * gradient_steps + 1, d)
        The estimate each placement was steered by (row 0: the initial estimate).
    G_hat : ndarray, shape (K * gradient_steps + 1, n, d, d) or None
    failure : str
        Why the run stopped early ("" if it ran all K steps).
    stored_steps : ndarray of int or None
        The gradient steps the rows of ``positions`` and ``G_hat`` are (None: every one).
    stored_times : ndarray of int or None
        The time steps the rows of ``measured_from`` are (None: every one).
    measures : ndarray, shape (K * gradient_steps + 1, 3), or None
        (objective, optimality error, V_E) of every gradient step about the estimate
        that steered it, when the engine measured them (None: computed from ``positions``).
    """

    t: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    P: np.ndarray
    measured_from: np.ndarray
    optimality_error: np.ndarray
    positions: np.ndarray
    steering: np.ndarray
    G_hat: np.ndarray | None
    failure: str = ""
    stored_steps: np.ndarray | None = None
    stored_times: np.ndarray | None = None
    measures: np.ndarray | None = None


def run_tracking(law, s0, motion, z, sigmas, x0, P0, *, dt, q, gradient_steps=1, mover=AllToAll(),
                 model="random_walk", update="ekf"):
    """Return the :class:`TrackingRecord` of Algorithm 1 over ``len(z)`` time steps.

    Parameters
    ----------
    law : consensus.problem.law.Law
        The gradient law; its ``p`` is replaced by the estimate at every time step.
    s0 : ndarray, shape (n, d)
    motion : object with ``position(t)``
        The true target (:mod:`consensus.tracking.motion`).
    z : ndarray, shape (K, n)
        Standard normal draws, ``z[k, i]`` for sensor ``i`` at step ``k`` (:func:`noise_draws`).
    sigmas : ndarray, shape (n,)
    x0 : ndarray, shape (D,)
        Initial state: the estimate (d), with ``model = "constant_velocity"`` followed by the
        velocity's (d).
    P0 : ndarray, shape (D, D)
        Its covariance.
    dt, q : float
        Time step (s) and process-noise spectral density (:mod:`consensus.tracking.process`).
    gradient_steps : int
        Steps of the law between two EKF updates.
    mover : AllToAll, Dac or Still
    model : {"random_walk", "constant_velocity"}
        The process model. The record holds the position part of the state and of its covariance.
    update : {"ekf", "cubature"}
        The measurement update (``tracking.update``, :func:`consensus.tracking.ekf.ekf_step`).
    """
    sigmas = np.asarray(sigmas, dtype=float)
    x, P = np.array(x0, dtype=float), np.array(P0, dtype=float)
    d = np.shape(s0)[1]
    state = mover.start(s0, x[:d], law.c)
    rows, traj = [], [(mover.positions(state), x[:d], mover.G_hat(state))]
    failure, box = "", start_box(s0)
    try:
        for k in range(len(z)):
            t = k * dt
            p = motion.position(t)
            s = mover.positions(state)
            m = [measure_range(p, s[i], sigmas[i], z[k, i]) for i in range(len(s))]
            x, P = ekf_step(x, P, s, m, sigmas, dt=dt if k else 0.0, q=q, model=model, update=update)
            p_hat = x[:d]
            tracking_check(len(traj), s, box, law.h, p_hat)
            rows.append((t, p, p_hat, P[:d, :d], s, true_optimality_error(s, p, law.c)))
            steer = replace(law, p=p_hat)
            for _ in range(gradient_steps):
                state = mover.step(state, steer)
                tracking_check(len(traj), mover.positions(state), box, law.h)
                traj.append((mover.positions(state), p_hat, mover.G_hat(state)))
    except PlacementError as exc:
        failure = f"time step {len(rows)}: {exc}"
    return _record(rows, traj, len(s0), d, failure)


def _record(rows, traj, n, d, failure):
    cols = list(zip(*rows)) if rows else [[] for _ in range(6)]
    G_hat = None if traj[0][2] is None else np.array([g for _, _, g in traj])
    return TrackingRecord(
        t=np.array(cols[0], dtype=float),
        truth=np.array(cols[1], dtype=float).reshape(-1, d),
        estimate=np.array(cols[2], dtype=float).reshape(-1, d),
        P=np.array(cols[3], dtype=float).reshape(-1, d, d),
        measured_from=np.array(cols[4], dtype=float).reshape(-1, n, d),
        optimality_error=np.array(cols[5], dtype=float),
        positions=np.array([s for s, _, _ in traj]),
        steering=np.array([p for _, p, _ in traj]),
        G_hat=G_hat,
        failure=failure,
    )


def tracking_history(law, record):
    """Return the swarm :class:`~consensus.problem.law.History` of a tracking run.

    Row k is the placement after k gradient steps; its objective and optimality error
    are measured about ``record.steering[k]``, the estimate that steered it. A record
    with ``measures`` (every step) and ``stored_steps`` gives a history with the same.
    """
    if record.measures is not None:
        rows = np.asarray(record.measures, dtype=float).reshape(-1, 3)
        return History(record.positions, rows[:, 0], rows[:, 1], rows[:, 2], record.G_hat,
                       stored_steps=record.stored_steps)
    rows = np.array([replace(law, p=p).measures(s)
                     for s, p in zip(record.positions, record.steering)]).reshape(-1, 3)
    return History(record.positions, rows[:, 0], rows[:, 1], rows[:, 2], record.G_hat)


def tracking_metrics(record):
    """Return ``rmse``, ``final_error`` and ``mean_optimality_error`` of a run (floats).

    ``rmse`` is ``sqrt(mean_k ||p_hat_k - p_k||^2)`` over every time step, the initial
    transient included; ``mean_optimality_error`` averages the optimality error of the
    measuring placement about the true target over the time steps.
    """
    if len(record.t) == 0:
        return {"rmse": None, "final_error": None, "mean_optimality_error": None}
    err = np.linalg.norm(record.estimate - record.truth, axis=1)
    return {
        "rmse": float(np.sqrt(np.mean(err * err))),
        "final_error": float(err[-1]),
        "mean_optimality_error": float(np.mean(record.optimality_error)),
    }
