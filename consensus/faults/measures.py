"""The measures of a run with faults: every figure over the sensors alive at that step.

A :class:`FaultHistory` is a :class:`~consensus.problem.law.History` whose optimality
error, V_E and consensus error are taken over the survivors, against the lower bound of
the survivors' own weights (:func:`survivor_bound`).
"""

from dataclasses import dataclass

import numpy as np

from consensus.problem.bounds import irregularity, lower_bound
from consensus.problem.law import History
from consensus.problem.placement import V_I, local_term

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
    """Return (objective, optimality error, V_E, G) of the sensors flagged ``alive``."""
    idx = np.flatnonzero(alive)
    G = sum(local_term(s[i], law.p, law.c[i]) for i in idx)
    v_e = law.potential.restrict(idx).value(s[idx])
    _, bound = survivor_bound(law.c[idx], len(law.p))
    return V_I(G), float(np.sum(G * G)) - bound, v_e, G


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
    """
    positions, G_hat = np.asarray(positions, dtype=float), np.asarray(G_hat, dtype=float)
    alive = np.asarray(alive, dtype=bool)
    rows, errs = [], []
    for s, g, a in zip(positions, G_hat, alive):
        obj, err, v_e, G = survivor_measures(law, s, a)
        rows.append((obj, err, v_e))
        errs.append(consensus_errors(g, G, a))
    rows = np.array(rows).reshape(-1, 3)
    return FaultHistory(positions, rows[:, 0], rows[:, 1], rows[:, 2], G_hat,
                        alive=alive, consensus_error=np.array(errs))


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
