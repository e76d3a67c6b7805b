"""The distributed law: every sensor keeps ``G_hat_i = n x_i`` by dynamic average consensus.

Estimator ``"dac"`` (first-order dynamic average consensus), one gradient step k:

1. every sensor moves with the Euler step, using its own ``G_hat_i`` in place of G;
2. ``x_i <- sum_j w_ij x_j + phi_i(new) - phi_i(old)`` (the ``x_j`` of before the step);
3. ``m - 1`` further plain rounds ``x_i <- sum_j w_ij x_j``.

:class:`DacNode` is the estimator's per-sensor form (:data:`DAC` its declaration): every
engine that runs one sensor at a time runs it, the reference engine for every sensor
(:mod:`consensus.estimators.swarm`) and each agent process for its own, on the plain floats
of :mod:`consensus.problem.local`, so the two engines agree to the last bit. The array
functions below (:func:`mix`, :func:`first_round`, :func:`dac_step`) are its twins on
numpy arrays, for the tracking movers, with the same operations in the same order.
"""

import numpy as np

from consensus.problem.divergence import finite_step

from consensus.estimators.base import Estimator, Node
from consensus.estimators.swarm import run_estimator
from consensus.problem.local import first_round_floats, mix_floats
from consensus.problem.placement import local_term

__all__ = ["DAC", "Dac", "DacNode", "dac_step", "first_round", "mix", "move", "run_distributed"]


class DacNode(Node):
    """One sensor of estimator "dac": its state ``x_i`` (and, under faults, the last ``x_j`` heard).

    Round 0 is ``x_i <- w_ii x_i + sum_j w_ij x_j + phi_i(new) - phi_i(old)``, the others
    ``x_i <- w_ii x_i + sum_j w_ij x_j``, neighbours summed in increasing order. Under
    faults a lost message is replaced by the last ``x_j`` that arrived (``x_i`` if none
    has yet: the edge adds nothing that round).
    """

    __slots__ = ("_new", "_old", "last")

    def __init__(self, phi, robust):
        self.x = list(phi)
        self._new = self._old = None
        self.last = {} if robust else None

    def inject(self, phi_new, phi_old):
        self._new, self._old = phi_new, phi_old

    def update(self, r, hood, received):
        if self.last is not None:
            received = self._held(hood, received)
        weighted = zip(hood.weights, received)
        if r == 0:
            self.x = first_round_floats(self.x, hood.w_ii, weighted, self._new, self._old)
        else:
            self.x = mix_floats(self.x, hood.w_ii, weighted)

    def _held(self, hood, received):
        last, x = self.last, self.x
        for j, value in zip(hood.ids, received):
            if value is not None:
                last[j] = value
        return [last.get(j, x) for j in hood.ids]

    def forget(self, j):
        if self.last is not None:
            self.last.pop(j, None)


class Dac(Estimator):
    """Estimator "dac": first-order dynamic average consensus, as the paper's Remark 1 reads."""

    name = "dac"
    runs_with_faults = True
    tracking_fusion = True
    central_tracking = True
    sends_before_move = True
    batched = "consensus.vectorized.runs:run_distributed"

    def node(self, setup, params, i, phi):
        return DacNode(phi, setup.robust)


#: The declaration of estimator "dac".
DAC = Dac()


def move(law, i, s_i, G_hat_i):
    """Return sensor ``i``'s position after one Euler step with its own estimate, shape (d,).

    The arithmetic is :meth:`consensus.problem.local.LocalLaw.move`'s (the agent loop's), bit for bit.
    """
    s_i = np.asarray(s_i, dtype=float).tolist()
    return np.array(law.local(i).move(s_i, np.ravel(np.asarray(G_hat_i, dtype=float)).tolist()))


def mix(x_i, w_ii, weights, received):
    """Return ``w_ii x_i + sum_j w_ij x_j``, neighbours summed in increasing order.

    Parameters
    ----------
    x_i : ndarray, shape (d, d)
    w_ii : float
    weights : mapping int -> float
        ``w_ij`` for each neighbour.
    received : mapping int -> ndarray, shape (d, d)
        The neighbours' ``x_j`` of this round (a list indexed by sensor will do).
    """
    out = w_ii * np.asarray(x_i, dtype=float)
    for j in sorted(weights):
        out = out + weights[j] * received[j]
    return out


def first_round(x_i, w_ii, weights, received, phi_new, phi_old):
    """Return ``sum_j w_ij x_j + phi_i(new) - phi_i(old)``: the round that follows a move."""
    return mix(x_i, w_ii, weights, received) + phi_new - phi_old


def dac_step(law, s, x, phi, local, rounds_per_step):
    """Return ``(s, x, phi)`` after one gradient step of the dac law, every sensor in turn.

    Every sensor moves with its own ``G_hat_i = n x_i`` (:func:`move`); then
    :func:`first_round` with its new local term and ``rounds_per_step - 1`` rounds of
    :func:`mix`, the ``x_j`` of each round being those of the round before. The one
    orchestration of a dac step: the reference runner and the tracking mover call it.

    Parameters
    ----------
    law : Law
    s, x, phi : list of ndarray
        Positions (d,), consensus states (d, d) and the local terms injected last (d, d).
    local : list of (float, dict)
        ``(w_ii, {j: w_ij})`` of every sensor.
    rounds_per_step : int

    Returns
    -------
    tuple
        ``(s, x, phi)``; ``x`` and ``phi`` are None when a new position is not finite
        (the local terms of such a step are undefined).
    """
    n = len(s)
    s = [move(law, i, s[i], n * x[i]) for i in range(n)]
    if not finite_step(s):
        return s, None, None
    phi_new = [local_term(s[i], law.p, law.c[i]) for i in range(n)]
    x = [first_round(x[i], *local[i], x, phi_new[i], phi[i]) for i in range(n)]
    for _ in range(rounds_per_step - 1):
        x = [mix(x[i], *local[i], x) for i in range(n)]
    return s, x, phi_new


def run_distributed(law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis",
                    tolerance=0.0):
    """Return the :class:`~consensus.problem.law.History` (with ``G_hat``) of the dac law.

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    steps : int
    rounds_per_step : int
        ``m >= 1`` consensus rounds per gradient step.
    weights : {"metropolis", "max_degree", "optimal"}
        See :func:`consensus.network.graphs.sensor_weights`.
    tolerance : float, optional
        Stop before the first step whose placement already has a true optimality error
        and V_E both below it (0: never). It only decides when to stop; the arithmetic
        of the steps that are run does not change.

    A step whose positions or estimates are not finite is not kept: the run stops
    before it and the history's ``diverged_at`` says which step it was.
    """
    return run_estimator(DAC, law, s0, graph, steps, rounds_per_step=rounds_per_step, weights=weights,
                         tolerance=tolerance)

