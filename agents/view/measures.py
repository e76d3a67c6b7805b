"""The numbers the live view draws for one step, from what the agents reported.

The same measures as the results folder (:mod:`agents.results.summary`, :mod:`consensus.faults.runs`):
the optimality error ``||G||^2 - bound`` of the true G of the placement (over the sensors
still in the run after departures, with their own bound) and the consensus error
``max_i ||G_hat_i - G||_F / ||G||_F``. A tracking run's optimality error is about the
true target of that time step, its consensus error about the estimate the sensors used.
"""

import math

import numpy as np

from consensus.faults.runs import survivor_bound
from consensus.problem.placement import PlacementError, bearings, fisher_G

__all__ = ["as_list", "run_step_measures", "step_measures"]


def step_measures(law, s, G_hat, alive, *, law_for_consensus=None, bounds=None):
    """Return ``(optimality error, consensus error)`` of one step (None where undefined).

    Vectorised over the sensors (the results folder's :func:`consensus.faults.runs.survivor_measures`
    loops over them on plain floats; the two agree to round-off, tested).

    Parameters
    ----------
    law : consensus.problem.law.Law
        The law whose target the optimality error is about.
    s : ndarray, shape (n, d)
        Positions (those of departed sensors are ignored).
    G_hat : ndarray, shape (n, d, d), or None
        The sensors' estimates (None: no consensus error, the all-to-all law).
    alive : ndarray of bool, shape (n,)
        The sensors in the run at that step.
    law_for_consensus : consensus.problem.law.Law, optional
        The law whose G the estimates are compared with (default ``law``).
    bounds : dict, optional
        A cache of the survivors' lower bounds, keyed by the alive mask's bytes.
    """
    idx = np.flatnonzero(alive)
    if idx.size == 0:
        return None, None
    key = np.asarray(alive, dtype=bool).tobytes()
    bound = None if bounds is None else bounds.get(key)
    if bound is None:
        bound = survivor_bound(law.c[idx], len(law.p))[1]
        if bounds is not None:
            bounds[key] = bound
    try:
        G = fisher_G(bearings(s[idx], law.p), law.c[idx])
        err = float(np.sum(G * G)) - bound
        consensus = None
        if G_hat is not None:
            if law_for_consensus is not None and law_for_consensus is not law:
                G = fisher_G(bearings(s[idx], law_for_consensus.p), law.c[idx])
            diff = np.linalg.norm(np.asarray(G_hat)[idx] - G, axis=(1, 2))
            consensus = float(diff.max() / np.linalg.norm(G))
    except (PlacementError, ValueError, FloatingPointError):
        return None, None
    return _finite(err), _finite(consensus)


def run_step_measures(scenario, law, spec, k, s, G_hat, alive, estimate_at, bounds=None):
    """Return ``(optimality error, consensus error)`` of step ``k`` of a run (None where undefined).

    A tracking run's (``spec`` not None) optimality error is about the true target of step k's
    time step j, its consensus error about the estimate ``estimate_at(j)`` the sensors used
    (None: no consensus error); otherwise :func:`step_measures` with ``law``.
    """
    if spec is None:
        return step_measures(law, s, G_hat, alive, bounds=bounds)
    j = min(k // spec.gradient_steps, spec.steps - 1)
    truth = scenario.law(p=spec.motion.position(j * spec.dt))
    used = estimate_at(j)
    return step_measures(truth, s, G_hat if used is not None else None, alive, bounds=bounds,
                         law_for_consensus=None if used is None else scenario.law(p=used))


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
