"""Algorithm 1 on arrays: :func:`consensus.tracking.central.run_tracking`, every sensor at once.

The same time steps in the same order (truth, ranges, EKF, ``gradient_steps`` steps of
the law about the estimate) with the movers of :mod:`consensus.tracking.central`
(:class:`~consensus.tracking.central.AllToAll`, :class:`~consensus.tracking.central.Dac`,
:class:`~consensus.tracking.central.Still`). The ranges are measured all at once and the EKF
update is its information form (:func:`ekf_update_information`): the same estimate as
filterpy's Kalman-gain form up to round-off, in O(n d^2) instead of an n x n inverse.
"""

from dataclasses import replace

import numpy as np

from consensus.tracking.cubature import cubature_update
from consensus.tracking.ekf import ekf_predict, range_jacobian, ranges
from consensus.problem.law import INTEGRATORS, Law
from consensus.problem.divergence import start_box, tracking_check
from consensus.problem.placement import PlacementError, bearings, fisher_G
from consensus.tracking.central import AllToAll, Dac, Still, TrackingRecord
from consensus.vectorized.arith import LawArrays
from consensus.vectorized.network import consensus_matrix, edges_of
from consensus.vectorized.record import Recorder, check_every, measures, run_bound
from consensus.vectorized.dac import DacPlan, dac_start, dac_step
from consensus.vectorized.runs import _placement

__all__ = ["ekf_update_information", "run_tracking"]


def ekf_update_information(x: np.ndarray, P: np.ndarray, s: np.ndarray, m: np.ndarray,
                           sigmas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the posterior ``(x, P)`` of :func:`consensus.tracking.ekf.ekf_update`, in information form.

    ``P+ = (P^-1 + H^T R^-1 H)^-1`` and ``x+ = x + P+ H^T R^-1 (m - h(x))`` with
    ``R = diag(sigmas^2)`` and ``H`` the range Jacobian at ``x``: equal to the gain form
    ``K = P H^T (H P H^T + R)^-1`` with the Joseph update in exact arithmetic.

    Parameters
    ----------
    x : ndarray, shape (D,)
        The position first (``D = d``, or ``2 d`` with a velocity: ``H = [J | 0]``).
    P : ndarray, shape (D, D)
    s : ndarray, shape (n, d)
    m : ndarray, shape (n,)
    sigmas : ndarray, shape (n,)

    Raises
    ------
    consensus.problem.placement.PlacementError
        If the estimate sits on a sensor.
    """
    x, P, s = np.asarray(x, dtype=float), np.asarray(P, dtype=float), np.asarray(s, dtype=float)
    m, sigmas = np.asarray(m, dtype=float), np.asarray(sigmas, dtype=float)
    D = len(x)
    d = s.shape[1] if s.ndim == 2 else -1
    if P.shape != (D, D) or D not in (d, 2 * d) or m.shape != (len(s),) or sigmas.shape != (len(s),):
        raise ValueError(f"ekf_update_information: shapes x {x.shape}, P {P.shape}, s {s.shape}, "
                         f"m {m.shape}, sigmas {sigmas.shape} do not fit")
    H = range_jacobian(x[:d], s)
    if D != d:
        H = np.hstack([H, np.zeros((len(s), D - d))])
    r_inv = 1.0 / (sigmas * sigmas)
    information = np.linalg.inv(P) + H.T @ (r_inv[:, None] * H)
    P_new = np.linalg.inv(information)
    x_new = x + P_new @ (H.T @ (r_inv * (m - ranges(x[:d], s))))
    return x_new, P_new


def run_tracking(law: Law, s0: np.ndarray, motion, z, sigmas: np.ndarray, x0: np.ndarray, P0: np.ndarray,
                 *, dt: float, q: float, gradient_steps: int = 1, mover=None, every: int = 1,
                 model: str = "random_walk", update: str = "ekf") -> TrackingRecord:
    """Return the :class:`~consensus.tracking.central.TrackingRecord` of :func:`consensus.tracking.central.run_tracking`.

    Same arguments (``mover``: an ``AllToAll``, ``Dac`` or ``Still`` of
    :mod:`consensus.tracking.central`, default ``AllToAll()``; ``z[k]`` is the row of the n draws
    of time step k), plus ``every``: ``positions`` and ``G_hat`` are kept every
    ``every``-th gradient step and at the last (``stored_steps``), ``measured_from``
    every ``every``-th time step and at the last (``stored_times``). ``measures`` holds
    (objective, optimality error, V_E) of every gradient step about the estimate that
    steered it, what :func:`consensus.tracking.central.tracking_history` computes.
    """
    mover = AllToAll() if mover is None else mover
    s0, sigmas = _placement(s0, law), np.asarray(sigmas, dtype=float)
    x, P = np.array(x0, dtype=float), np.array(P0, dtype=float)
    d = s0.shape[1]
    x_pos = x[:d]
    K, every = len(z), check_every(every)
    move = _mover(mover, law, s0, x_pos)
    traj = Recorder(K * gradient_steps, every, s0.shape, move.G_hat() is not None)
    seen = Recorder(max(K - 1, 0), every, s0.shape, False)
    bound, rows, steering, failure = run_bound(law), [], [x_pos], ""
    traj.add(0, move.s, move.G_hat(), measures(replace(law, p=x_pos), move.s, bound)[0])
    box = start_box(move.s)
    try:
        for k in range(K):
            t, s = k * dt, move.s
            p = motion.position(t)
            diff = p - s
            m = np.sqrt(np.einsum("ij,ij->i", diff, diff)) + sigmas * np.asarray(z[k], dtype=float)
            x, P = ekf_predict(x, P, dt=dt if k else 0.0, q=q, model=model)
            if update == "cubature":  # the reference's arithmetic, the same bits
                x, P = cubature_update(x, P, s, m, sigmas)
            else:
                x, P = ekf_update_information(x, P, s, m, sigmas)
            x_pos = x[:d]
            tracking_check(len(steering), s, box, law.h, x_pos)
            G = fisher_G(bearings(s, p), law.c)
            rows.append((t, p, x_pos, P[:d, :d], float(np.sum(G * G)) - bound))
            seen.add(k, s, None, ())
            steer = replace(law, p=x_pos)
            for _ in range(gradient_steps):
                move.step(steer)
                tracking_check(len(steering), move.s, box, law.h)
                steering.append(x_pos)
                traj.add(len(steering) - 1, move.s, move.G_hat(), measures(steer, move.s, bound)[0])
    except PlacementError as exc:
        failure = f"time step {len(rows)}: {exc}"
    return _record(rows, traj, seen, steering, s0.shape, failure)


class _mover:
    """The array state of one of :mod:`consensus.tracking.central`'s movers, stepped in place."""

    def __init__(self, mover, law, s0, x0):
        self.still = isinstance(mover, Still)
        self.s, self.state = s0, None
        if isinstance(mover, Dac):
            W = consensus_matrix(edges_of(mover.graph, len(s0)), mover.weights)
            self.plan = DacPlan(LawArrays.of(law).about(x0), W, mover.rounds_per_step)
            self.state = dac_start(self.plan, s0)
        elif not self.still:
            self.integrator = INTEGRATORS[mover.integrator]

    def step(self, steer):
        if self.state is not None:
            self.state, _ = dac_step(self.plan.about(steer.p), self.state)
            self.s = self.state.positions
        elif not self.still:
            self.s = self.integrator(steer, self.s)

    def G_hat(self):
        if self.state is None:
            return None
        state, plan = self.state, self.plan
        return lambda out: state.G_hat(plan, out)


def _record(rows, traj, seen, steering, shape, failure):
    n, d = shape
    cols = list(zip(*rows)) if rows else [[] for _ in range(5)]
    positions, G_hat, stored = traj.arrays()
    if seen.rows:
        measured_from, _, stored_times = seen.arrays()
    else:
        measured_from, stored_times = np.empty((0, n, d)), np.empty(0, dtype=np.int64)
    table = np.array(traj.rows, dtype=float).reshape(-1, 3)
    return TrackingRecord(
        t=np.array(cols[0], dtype=float),
        truth=np.array(cols[1], dtype=float).reshape(-1, d),
        estimate=np.array(cols[2], dtype=float).reshape(-1, d),
        P=np.array(cols[3], dtype=float).reshape(-1, d, d),
        measured_from=measured_from,
        optimality_error=np.array(cols[4], dtype=float),
        positions=positions,
        steering=np.array(steering, dtype=float).reshape(-1, d),
        G_hat=None if G_hat is None else G_hat.reshape(-1, n, d, d),
        failure=failure,
        stored_steps=stored,
        stored_times=stored_times,
        measures=table,
    )
