"""The distributed law: every sensor keeps ``G_hat_i = n x_i`` by dynamic average consensus.

Estimator ``"dac"`` (first-order dynamic average consensus), one gradient step k:

1. every sensor moves with the Euler step, using its own ``G_hat_i`` in place of G;
2. ``x_i <- sum_j w_ij x_j + phi_i(new) - phi_i(old)`` (the ``x_j`` of before the step);
3. ``m - 1`` further plain rounds ``x_i <- sum_j w_ij x_j``.

The per-sensor functions here are the only arithmetic of the distributed law: the
reference engine loops over sensors calling them, and each agent process calls their
plain-float twins in :mod:`consensus.problem.local` (the same operations in the same order) on
what it received, so the two engines agree to the last bit.
"""

import numpy as np

from consensus.problem.divergence import finite_step
from consensus.network.graphs import sensor_weights
from consensus.problem.law import converged, history_from_positions
from consensus.problem.placement import local_term

__all__ = ["dac_step", "first_round", "mix", "move", "run_distributed"]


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
    s = [np.array(row, dtype=float) for row in s0]
    n = len(s)
    local = sensor_weights(graph, weights)
    phi = [local_term(s[i], law.p, law.c[i]) for i in range(n)]
    x = list(phi)
    positions, G_hat = [np.array(s)], [n * np.array(x)]
    diverged = None
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
        for _ in range(steps):
            if tolerance > 0 and converged(law, positions[-1], tolerance):
                break
            s, x_new, phi_new = dac_step(law, s, x, phi, local, rounds_per_step)
            if x_new is None:
                diverged = (len(positions), "the positions stopped being finite")
                break
            x, phi = x_new, phi_new
            if not finite_step(x, n * np.array(x)):
                diverged = (len(positions), "the estimates G_hat stopped being finite")
                break
            positions.append(np.array(s))
            G_hat.append(n * np.array(x))
        history = history_from_positions(law, np.array(positions), np.array(G_hat))
    if diverged is not None:
        history.diverged_at, history.diverged_what = diverged
    return history


