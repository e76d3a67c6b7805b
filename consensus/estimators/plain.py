"""The swarm on plain floats: when a step diverged, and the History of what was recorded.

Positions are d-tuples, ``x`` flat row-major d * d lists, one per sensor, as in the agent
loop (:mod:`consensus.problem.local`) and the one-process runner
(:mod:`consensus.estimators.swarm`).
"""

import numpy as np

from consensus.problem.divergence import finite_floats
from consensus.problem.law import History, history_from_positions

__all__ = ["diverged", "history"]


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
