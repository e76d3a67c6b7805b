"""The swarm on plain floats: what the reference runners of the faster estimators share.

Positions are d-tuples, ``x`` and ``phi`` flat row-major d * d lists, one per sensor, as
in the agent loop (:mod:`consensus.problem.local`); the runners call the per-sensor functions on
exactly what a sensor process holds and receives, neighbours in increasing id order.
"""

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from consensus.problem.divergence import finite_floats
from consensus.problem.law import History, converged, history_from_positions

__all__ = ["Neighbourhood", "diverged", "gather", "history", "move_all", "neighbourhoods", "start", "stop_now"]


@dataclass(frozen=True)
class Neighbourhood:
    """Sensor ``i``'s weights: ``w_ii``, its neighbours (increasing) and their ``w_ij``."""

    w_ii: float
    ids: tuple
    weights: tuple


def neighbourhoods(local) -> list:
    """Return one :class:`Neighbourhood` per sensor from ``[(w_ii, {j: w_ij}), ...]``."""
    out = []
    for w_ii, w in local:
        ids = tuple(sorted(w))
        out.append(Neighbourhood(float(w_ii), ids, tuple(float(w[j]) for j in ids)))
    return out


def gather(hood: Neighbourhood, x) -> Iterable:
    """Return ``(w_ij, x_j)`` for each neighbour in increasing order: what a round receives."""
    return zip(hood.weights, [x[j] for j in hood.ids])


def start(law, s0) -> tuple[list, list, list]:
    """Return ``(laws, s, phi)``: every sensor's LocalLaw, position tuple and local term."""
    s0 = np.asarray(s0, dtype=float)
    if s0.ndim != 2 or not np.isfinite(s0).all():
        raise ValueError(f"s0: expected a finite array of shape (n, d), got shape {s0.shape}")
    laws = [law.local(i) for i in range(len(s0))]
    s = [tuple(float(v) for v in row) for row in s0]
    return laws, s, [laws[i].phi(s[i]) for i in range(len(s))]


def move_all(laws, s, x) -> list:
    """Return every sensor's position after one Euler step with its own ``G_hat_i = n x_i``."""
    n = len(s)
    return [laws[i].move(s[i], [n * v for v in x[i]]) for i in range(n)]


def stop_now(law, s, tolerance: float) -> bool:
    """Return True when ``tolerance > 0`` and the placement ``s`` has converged to it."""
    return tolerance > 0 and converged(law, np.array(s), tolerance)


def diverged(s, x=()) -> str | None:
    """Return what stopped being finite in a step (positions, then estimates), or None.

    Check the positions right after the move (a local term of a non-finite position is
    undefined) and the estimates after the rounds.
    """
    if not all(finite_floats(row) for row in s):
        return "the positions stopped being finite"
    if not all(finite_floats(row) for row in x):
        return "the estimates G_hat stopped being finite"
    return None


def history(law, positions, xs, diverged_at=None) -> History:
    """Return the :class:`~consensus.problem.law.History` of recorded positions and states ``x``.

    ``diverged_at`` is ``(step, what)`` of a step that was not kept because it stopped
    being finite (:func:`diverged`), or None.
    """
    positions = np.array(positions, dtype=float)
    K, n, d = positions.shape
    G_hat = n * np.array(xs, dtype=float).reshape(K, n, d, d)
    with np.errstate(over="ignore", invalid="ignore"):
        out = history_from_positions(law, positions, G_hat)
    if diverged_at is not None:
        out.diverged_at, out.diverged_what = diverged_at
    return out
