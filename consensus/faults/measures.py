"""The measures of a run with faults: every figure over the sensors alive at that step.

A :class:`FaultHistory` is a :class:`~consensus.problem.law.History` whose optimality
error, V_E and consensus error are taken over the survivors, against the lower bound of
the survivors' own weights (:func:`survivor_bound`).
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from consensus.problem.bounds import irregularity, lower_bound
from consensus.problem.law import History, consensus_errors_of
from consensus.problem import local
from consensus.problem.placement import V_I

__all__ = ["FaultHistory", "consensus_errors", "fault_history", "survivor_bound", "survivor_components",
           "survivor_measures"]


@dataclass
class FaultHistory(History):
    """A :class:`~consensus.problem.law.History` whose measures are over the sensors alive.

    Attributes
    ----------
    alive : ndarray of bool, shape (K + 1, n)
    consensus_error : ndarray, shape (K + 1,)
        ``max_i ||G_hat_i - G||_F / ||G||_F`` over the sensors alive.
    lost : int
        Messages lost to the ``loss`` injection (simulator only).
    """

    alive: np.ndarray | None = None
    consensus_error: np.ndarray | None = None
    lost: int = 0


def survivor_bound(c, d):
    """Return ``(k0, lower bound of ||G||^2)`` of the weights ``c`` of the survivors in dimension d.

    With fewer sensors than dimensions every one is its own direction: the bound is
    ``sum_i c_i^4`` (orthogonal bearings) and k0 is the number of sensors.

    Examples
    --------
    >>> survivor_bound([1.0, 2.0], 3)
    (2, 17.0)
    """
    c = np.asarray(c, dtype=float)
    if len(c) < d:
        return len(c), float(np.sum(c ** 4))
    return irregularity(c, d), lower_bound(c, d)


def survivor_measures(law, s, alive):
    """Return (objective, optimality error, V_E, G) of the sensors flagged ``alive``.

    ``G`` is the sum over the survivors, in increasing id order, of their local terms
    (:func:`consensus.problem.local.phi`, the arithmetic of
    :func:`consensus.problem.placement.local_term`), on plain
    floats; the bound of a set of survivors is computed once.
    """
    idx = np.flatnonzero(alive)
    G = _sum_of_terms(np.asarray(s, dtype=float)[idx], np.asarray(law.p, dtype=float), law.c[idx])
    v_e = law.potential.restrict(idx).value(s[idx])
    return V_I(G), float(np.sum(G * G)) - _survivor_bound_of(law, alive), v_e, G


def _sum_of_terms(s, p, c):
    """Return ``sum_i c_i^2 g_i g_i^T`` over the rows of ``s``, shape (d, d), with the bits of the per-sensor sum.

    Every operation is :func:`consensus.problem.local.phi`'s, element by element (the
    squares of the range summed from 0 in coordinate order, one correctly rounded square
    root, ``c_i^2 (g_a g_b)``), and the terms are added in row order from 0
    (``np.add.accumulate``, not numpy's pairwise sum), as ``sum(local_term(...))`` adds them.
    """
    d = len(p)
    r = s - p
    rn2 = np.zeros(len(s))
    for a in range(d):
        rn2 = rn2 + r[:, a] * r[:, a]
    rn = np.sqrt(rn2)
    bad = np.flatnonzero(~(rn >= local.MIN_RANGE))
    if len(bad):
        raise local.at_target(float(rn[bad[0]]))
    g = r / rn[:, None]
    c2 = c * c
    terms = c2[:, None, None] * (g[:, :, None] * g[:, None, :])
    return np.add.accumulate(np.concatenate([np.zeros((1, d, d)), terms]), axis=0)[-1]


def _survivor_bound_of(law, alive):
    """Return the lower bound of ``||G||^2`` of the survivors ``alive`` (:func:`survivor_bound`)."""
    return _bound(np.asarray(law.c, dtype=float).tobytes(), len(law.p), np.asarray(alive, dtype=bool).tobytes())


@lru_cache(maxsize=256)
def _bound(c_bytes, d, alive_bytes):
    """The survivors' bound, once per weights, dimension and set of survivors (a run has few sets)."""
    c, alive = np.frombuffer(c_bytes), np.frombuffer(alive_bytes, dtype=bool)
    return survivor_bound(c[np.flatnonzero(alive)], d)[1]


def consensus_errors(G_hat, G, alive):
    """Return ``max_i ||G_hat_i - G||_F / ||G||_F`` over the sensors flagged ``alive``."""
    alive = np.asarray(alive, dtype=bool)
    mine = G_hat if alive.all() else G_hat[np.flatnonzero(alive)]      # no copy when nobody left
    diff = np.linalg.norm(mine - G, axis=(1, 2))
    return float(diff.max() / np.linalg.norm(G))


def fault_history(law, positions, G_hat, alive):
    """Return the :class:`FaultHistory` of recorded steps, every measure over the survivors.

    Parameters
    ----------
    law : Law
    positions : ndarray, shape (K + 1, n, d)
    G_hat : ndarray, shape (K + 1, n, d, d)
    alive : ndarray of bool, shape (K + 1, n)

    The steps with the same survivors are measured together (:func:`_measure_alike`),
    with the bits of :func:`survivor_measures` and :func:`consensus_errors` step by step.
    """
    positions, G_hat = np.asarray(positions, dtype=float), np.asarray(G_hat, dtype=float)
    alive = np.asarray(alive, dtype=bool)
    rows, errs = np.empty((len(positions), 3)), np.empty(len(positions))
    if len(positions):
        sets, which = np.unique(alive, axis=0, return_inverse=True)
        try:
            for a, ks in ((a, np.flatnonzero(which.ravel() == m)) for m, a in enumerate(sets)):
                rows[ks], errs[ks] = _measure_alike(law, positions[ks], G_hat[ks], a)
        except local.PlacementError:  # the error of the first such step
            for k, (s, g, a) in enumerate(zip(positions, G_hat, alive)):
                *rows[k], G = survivor_measures(law, s, a)
                errs[k] = consensus_errors(g, G, a)
    return FaultHistory(positions, rows[:, 0], rows[:, 1], rows[:, 2], G_hat,
                        alive=alive, consensus_error=errs)


def _measure_alike(law, positions, G_hat, alive):
    """Return the rows (objective, optimality error, V_E) and consensus errors of steps with survivors ``alive``.

    :func:`_sum_of_terms` of every step at once (the same operations, element by
    element, the terms added in row order from 0), then each step's sums as
    :func:`survivor_measures` and :func:`consensus_errors` take them.
    """
    idx = np.flatnonzero(alive)
    s, p, c = positions[:, idx], np.asarray(law.p, dtype=float), law.c[idx]
    d = len(p)
    r = s - p
    rn2 = np.zeros(s.shape[:2])
    for a in range(d):
        rn2 = rn2 + r[..., a] * r[..., a]
    rn = np.sqrt(rn2)
    if not (rn >= local.MIN_RANGE).all():
        raise local.at_target(float(rn[~(rn >= local.MIN_RANGE)][0]))
    g = r / rn[..., None]
    c2 = c * c
    terms = c2[:, None, None] * (g[..., :, None] * g[..., None, :])
    G = np.zeros((len(s), d, d))
    for i in range(len(idx)):
        G = G + terms[:, i]
    bound, potential = _survivor_bound_of(law, alive), law.potential.restrict(idx)
    mine = G_hat if alive.all() else G_hat[:, idx]
    flat = G.reshape(len(G), d * d)
    rows = np.empty((len(s), 3))
    rows[:, 0] = np.add.reduce(flat * flat, axis=1)  # each np.sum(G * G): one pass over its d * d numbers
    rows[:, 1] = rows[:, 0] - bound
    rows[:, 2] = [potential.value(s_k) for s_k in s]
    # np.linalg.norm's numbers step by step, as consensus_errors takes them
    return rows, consensus_errors_of(G, np.ones(len(G), dtype=bool), mine)


def survivor_components(graph, alive):
    """Return the connected components of the survivors' graph, each a sorted list of ids.

    Parameters
    ----------
    graph : networkx.Graph
        The full communication graph, nodes ``0..n-1``.
    alive : sequence of bool
    """
    import networkx as nx  # here, not at the top: agent processes import this module

    live = [i for i, a in enumerate(alive) if a]
    sub = graph.subgraph(live)
    return sorted(sorted(int(v) for v in c) for c in nx.connected_components(sub))
