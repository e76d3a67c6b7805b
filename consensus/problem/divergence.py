"""When a run leaves the finite, sane range: the divergence of a step that is too large.

A forward-Euler step much larger than the law's time scale overshoots, and the positions
grow until they overflow. Two signs tell it, whichever comes first:

- a position or an estimate ``G_hat_i`` that is not finite (the runners stop before
  such a step and record it as :attr:`consensus.problem.law.History.diverged_at`);
- an optimality error below ``-SANE_MARGIN x`` the lower bound, which no placement can
  have (``||G||^2`` is at least the bound): the round-off of placements near overflow;
  or a measure (the optimality error, ``V_E``) that overflowed.

Every engine cuts its history before the first such step (:func:`first_divergence`,
:func:`cut`), so the finite steps are kept and the run is never counted as converged.
"""

import dataclasses
import math

import numpy as np

from consensus.problem.bounds import lower_bound

__all__ = ["SANE_MARGIN", "cut", "cut_at_divergence", "divergence_reason", "finite_floats", "finite_step",
           "first_divergence"]

#: An optimality error below ``-SANE_MARGIN x lower bound`` is impossible: divergence.
SANE_MARGIN = 1e-9


def finite_step(*arrays) -> bool:
    """Return True when every number of every array (or list of arrays) is finite."""
    return all(bool(np.isfinite(np.asarray(a, dtype=float)).all()) for a in arrays)


def finite_floats(values) -> bool:
    """Return True when every float of a plain sequence is finite (the agent loop's check)."""
    return all(map(math.isfinite, values))


def first_divergence(history, c, dim: int):
    """Return ``(k, what)`` of the first step of ``history`` out of the sane range, or None.

    Parameters
    ----------
    history : consensus.problem.law.History
        Any history; its ``diverged_at`` (the step a runner refused) counts too.
    c : array_like, shape (n,)
        The weights ``1 / sigma_i`` (the lower bound of the whole swarm is the scale).
    dim : int

    Returns
    -------
    tuple (int, str) or None
        The step and what left the range: ``"the positions stopped being finite"``,
        ``"the estimates G_hat stopped being finite"`` or ``"the optimality error fell
        to <e>, below the lower bound"`` or ``"the external potential V_E overflowed"``.
    """
    found = []
    refused = getattr(history, "diverged_at", None)
    if refused is not None:
        found.append((int(refused), history.diverged_what or "the positions stopped being finite"))
    positions = np.asarray(history.positions, dtype=float)
    stored = getattr(history, "stored_steps", None)  # the steps of the rows kept ([output] every)
    step_of = np.arange(len(positions)) if stored is None else np.asarray(stored, dtype=int)
    finite_rows = np.isfinite(positions).reshape(len(positions), -1).all(axis=1)
    bad = np.flatnonzero(~finite_rows)
    if bad.size:
        found.append((int(step_of[bad[0]]), "the positions stopped being finite"))
    if history.G_hat is not None:
        G_hat = np.asarray(history.G_hat, dtype=float)
        bad = np.flatnonzero(~np.isfinite(G_hat).reshape(len(G_hat), -1).all(axis=1))
        if bad.size:
            found.append((int(step_of[bad[0]]), "the estimates G_hat stopped being finite"))
    err = np.asarray(history.optimality_error, dtype=float)
    floor = -SANE_MARGIN * lower_bound(c, dim)
    finite_steps = finite_rows if stored is None else np.isfinite(err)
    bad = np.flatnonzero(~(err >= floor) & finite_steps)
    if bad.size:
        k = int(bad[0])
        found.append((k, f"the optimality error fell to {err[k]:.3g}, below the lower bound"))
    v_e = np.asarray(history.constraint_residual, dtype=float)
    bad = np.flatnonzero(~np.isfinite(v_e))
    if bad.size:
        found.append((int(bad[0]), "the external potential V_E overflowed"))
    return min(found, key=lambda kw: kw[0]) if found else None


def cut(history, last: int):
    """Return ``history`` keeping steps ``0..last`` (every per-step array sliced).

    With ``stored_steps`` (rows kept every k-th step) the stored rows up to ``last`` are
    kept and the per-step measures are cut at ``last``.
    """
    length = len(history.optimality_error)
    rows = len(history.positions)
    stored = getattr(history, "stored_steps", None)
    keep = None if stored is None else np.asarray(stored) <= last
    changes = {}
    for f in dataclasses.fields(history):
        value = getattr(history, f.name)
        if not isinstance(value, np.ndarray) or value.ndim < 1:
            continue
        if keep is not None and len(value) == rows:
            changes[f.name] = value[keep]
        elif len(value) == length:
            changes[f.name] = value[:last + 1]
    return dataclasses.replace(history, **changes)


def divergence_reason(k: int, what: str, h: float, label: str = "") -> str:
    """Return the one-line reason of a run that diverged at step ``k`` with step ``h``.

    >>> divergence_reason(7, "the positions stopped being finite", 50.0)
    'diverged at step 7: lower control.step (now 50); the positions stopped being finite'
    """
    return f"{label}diverged at step {k}: lower control.step (now {h:g}); {what}"


def cut_at_divergence(history, c, dim: int, h: float, label: str = ""):
    """Return ``(history, reason)``: the history cut before its first step out of the sane range.

    ``reason`` is ``""`` when the whole history is sane, else :func:`divergence_reason`
    (``label`` names whose run it was, e.g. ``"the baseline "``).
    """
    found = first_divergence(history, c, dim)
    if found is None:
        return history, ""
    k, what = found
    return cut(history, max(k - 1, 0)), divergence_reason(k, what, h, label)
