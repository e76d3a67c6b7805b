"""When a run's error settles: the step from which it stays at or below a tolerance to the end.

One function for ``settled_steps_to_1e-6`` of summary.json (and the sweep table) and for
the Python API's :meth:`agents.outcome.Trajectory.steps_to`; ``steps_to_1e-6`` is the first
crossing (:func:`agents.results.summary.steps_to`), which a fault or a divergence may undo.
"""

import numpy as np

from agents.checks import check_number

__all__ = ["settled_step"]


def settled_step(errors, tol):
    """Return the first step from which ``errors`` stay at or below ``tol`` to the end, or None.

    A NaN counts as above ``tol``; an empty array has no such step.

    Examples
    --------
    >>> settled_step(np.array([3.0, 0.5, 2.0, 0.1, 0.0]), 1.0)
    3
    >>> settled_step(np.array([3.0, 0.5]), 0.1) is None
    True
    """
    check_number(tol, "tol")
    errors = np.asarray(errors, dtype=float)
    above = np.flatnonzero(~(errors <= tol))
    if errors.size == 0 or (above.size and above[-1] == errors.size - 1):
        return None
    return int(above[-1]) + 1 if above.size else 0
