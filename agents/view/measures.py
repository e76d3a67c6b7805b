"""The numbers the live view draws for one step, from what the agents reported.

The same measures as the results folder (:mod:`agents.summary`, :mod:`consensus.faults`):
the optimality error ``||G||^2 - bound`` of the true G of the placement (over the sensors
still in the run after departures, with their own bound) and the consensus error
``max_i ||G_hat_i - G||_F / ||G||_F``. A tracking run's optimality error is about the
true target of that time step, its consensus error about the estimate the sensors used.
"""

import math

import numpy as np

from consensus.faults import consensus_errors, survivor_measures
from consensus.placement import PlacementError

__all__ = ["step_measures"]


def step_measures(law, s, G_hat, alive, *, law_for_consensus=None):
    """Return ``(optimality error, consensus error)`` of one step (None where undefined).

    Parameters
    ----------
    law : consensus.law.Law
        The law whose target the optimality error is about.
    s : ndarray, shape (n, d)
        Positions (those of departed sensors are ignored).
    G_hat : ndarray, shape (n, d, d), or None
        The sensors' estimates (None: no consensus error, the all-to-all law).
    alive : ndarray of bool, shape (n,)
        The sensors in the run at that step.
    law_for_consensus : consensus.law.Law, optional
        The law whose G the estimates are compared with (default ``law``; None-valued
        estimates skip it).
    """
    try:
        _, err, _, G = survivor_measures(law, s, alive)
    except (PlacementError, ValueError, FloatingPointError):
        return None, None
    consensus = None
    if G_hat is not None:
        try:
            if law_for_consensus is not None and law_for_consensus is not law:
                _, _, _, G = survivor_measures(law_for_consensus, s, alive)
            consensus = consensus_errors(G_hat, G, alive)
        except (PlacementError, ValueError, FloatingPointError):
            consensus = None
    return _finite(err), _finite(consensus)


def _finite(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def as_list(array, digits=None):
    """Return ``array`` as nested lists of floats (NaN as None), rounded to ``digits`` decimals."""
    a = np.asarray(array, dtype=float)
    if digits is not None:
        a = np.round(a, digits)
    out = a.tolist()
    if not np.isfinite(a).all():
        out = _none_for_nan(out)
    return out


def _none_for_nan(value):
    if isinstance(value, list):
        return [_none_for_nan(v) for v in value]
    return value if math.isfinite(value) else None
