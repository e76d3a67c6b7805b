"""When a run leaves the finite, sane range: the divergence of a step that is too large.

A forward-Euler step much larger than the law's time scale overshoots, and the positions
grow until they overflow. Two signs tell it, whichever comes first:

- a position or an estimate ``G_hat_i`` that is not finite (the runners stop before
  such a step and record it as :attr:`consensus.problem.law.History.diverged_at`);
- an optimality error below ``-SANE_MARGIN x`` the lower bound, which no placement can
  have (``||G||^2`` is at least the bound): the round-off of placements near overflow;
  or a measure (the optimality error, ``V_E``) that overflowed;
- the run's own energy: the law is a gradient descent on ``V = k_I V_I + k_E V_E``, so
  ``V`` of the swarm's true positions rising above ``ENERGY_FACTOR x (V(0) + bound)``
  (``bound`` the lower bound of ``||G||^2``, a floor in V's units) is divergence, however
  finite the numbers;
- a sensor more than ``BOX_FACTOR x max(1, spread)`` from where it started, ``spread``
  the largest minus the smallest coordinate of the start (:func:`start_box`,
  :func:`left_box`; checked at every stored row, and by the vectorized runners at every step).

Every engine cuts its history before the first such step (:func:`first_divergence`,
:func:`cut`), so the finite steps are kept and the run is never counted as converged.
"""

import dataclasses
import math

import numpy as np

from consensus.problem.bounds import lower_bound
from consensus.problem.local import PlacementError

__all__ = ["BOX_FACTOR", "ENERGY_FACTOR", "LEFT_BOX", "ROSE", "SANE_MARGIN", "cut", "cut_at_divergence", "divergence_reason", "finite_floats", "finite_step",
           "first_divergence", "left_box", "start_box", "tracking_check"]

#: An optimality error below ``-SANE_MARGIN x lower bound`` is impossible: divergence.
SANE_MARGIN = 1e-9

#: V above ``ENERGY_FACTOR x (V(0) + lower bound)`` is divergence (a descent never climbs so far).
ENERGY_FACTOR = 1e6

#: A sensor farther than ``BOX_FACTOR x max(1, spread of the start)`` from its start has diverged.
BOX_FACTOR = 1e6

#: What the reason says of a run whose energy rose past :data:`ENERGY_FACTOR`.
ROSE = "the energy V = k_I V_I + k_E V_E rose above 1e6 x its start"

#: What the reason says of a sensor that left the box of :func:`start_box`.
LEFT_BOX = "a sensor moved more than 1e6 x the start's spread from its start"


def start_box(s0):
    """Return ``(s0, half)``: the start and how far from it a sensor may go (:data:`BOX_FACTOR`).

    ``half = BOX_FACTOR x max(1, max(s0) - min(s0))``, the spread taken over every
    coordinate of every sensor (so it is the same whatever the array's layout).
    """
    s0 = np.asarray(s0, dtype=float)
    spread = float(s0.max() - s0.min()) if s0.size else 0.0
    return s0.copy(), BOX_FACTOR * max(1.0, spread)


def left_box(s, box) -> bool:
    """Return True when a coordinate of ``s`` is farther than the box allows from the start (or not finite)."""
    s0, half = box
    return not bool(np.abs(np.asarray(s, dtype=float) - s0).max(initial=0.0) <= half)


def finite_step(*arrays) -> bool:
    """Return True when every number of every array (or list of arrays) is finite."""
    return all(bool(np.isfinite(np.asarray(a, dtype=float)).all()) for a in arrays)


def finite_floats(values) -> bool:
    """Return True when every float of a plain sequence is finite (the agent loop's check).

    A finite sum says so at once (an infinity or a NaN among them makes the sum one); a
    sum that is not finite, which finite numbers may overflow to, is looked at number by number.
    """
    return math.isfinite(sum(values)) or all(map(math.isfinite, values))


def tracking_check(k, s, box, h, x=None):
    """Raise a :class:`~consensus.problem.local.PlacementError` saying a tracking run diverged at step ``k``.

    A tracking run's target moves, so its energy is no descent: it is judged by the box of
    the start (:func:`start_box`) and by its estimate ``x`` (when given) staying finite.
    The message is :func:`divergence_reason`'s, for the runners' ``failure``.
    """
    if x is not None and not np.isfinite(np.asarray(x, dtype=float)).all():
        raise PlacementError(divergence_reason(k, "the target estimate stopped being finite", h))
    if left_box(s, box):
        finite = bool(np.isfinite(np.asarray(s, dtype=float)).all())
        raise PlacementError(divergence_reason(k, LEFT_BOX if finite else "the positions stopped being finite", h))


def first_divergence(history, c, dim: int, gains=(1.0, 1.0)):
    """Return ``(k, what)`` of the first step of ``history`` out of the sane range, or None.

    Parameters
    ----------
    history : consensus.problem.law.History
        Any history; its ``diverged_at`` (the step a runner refused) counts too.
    c : array_like, shape (n,)
        The weights ``1 / sigma_i`` (the lower bound of the whole swarm is the scale).
    dim : int
    gains : tuple of float
        ``(k_I, k_E)`` of the law, for the energy ``V = k_I V_I + k_E V_E``.

    Returns
    -------
    tuple (int, str) or None
        The step and what left the range: ``"the positions stopped being finite"``,
        ``"the estimates G_hat stopped being finite"`` or ``"the optimality error fell
        to <e>, below the lower bound"``, ``"the external potential V_E overflowed"``,
        :data:`ROSE` or :data:`LEFT_BOX`.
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
    found += _insane(history, positions, step_of, lower_bound(c, dim), gains)  # last: the plainer words win a tie
    return min(found, key=lambda kw: kw[0]) if found else None


def _insane(history, positions, step_of, bound, gains):
    """Return ``[(k, what)]`` of the first finite step out of the box and the first whose V rose too far."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _far(positions, step_of) + _rose(history, bound, gains)


def _far(positions, step_of):
    """Return ``[(k, LEFT_BOX)]`` of the first stored row with a sensor out of the start's box, or []."""
    if len(positions):
        box = start_box(positions[0])
        far = np.abs(positions - box[0]).reshape(len(positions), -1).max(axis=1, initial=0.0) > box[1]
        if far.any():
            return [(int(step_of[np.flatnonzero(far)[0]]), LEFT_BOX)]
    return []


def _rose(history, bound, gains):
    """Return ``[(k, ROSE)]`` of the first step whose energy V rose past :data:`ENERGY_FACTOR`, or []."""
    k_I, k_E = gains
    V = k_I * np.asarray(history.objective, dtype=float) + k_E * np.asarray(history.constraint_residual, dtype=float)
    if len(V) and np.isfinite(V[0]):
        high = np.flatnonzero(V > ENERGY_FACTOR * (abs(V[0]) + bound))
        if high.size:
            return [(int(high[0]), ROSE)]
    return []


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
    if getattr(history, "links", None) is not None:
        changes["links"] = history.links.cut(last)
    return dataclasses.replace(history, **changes)


def divergence_reason(k: int, what: str, h: float, label: str = "") -> str:
    """Return the one-line reason of a run that diverged at step ``k`` with step ``h``.

    >>> divergence_reason(7, "the positions stopped being finite", 50.0)
    'diverged at step 7: lower control.step (now 50); the positions stopped being finite'
    """
    return f"{label}diverged at step {k}: lower control.step (now {h:g}); {what}"


def cut_at_divergence(history, c, dim: int, h: float, label: str = "", gains=(1.0, 1.0)):
    """Return ``(history, reason)``: the history cut before its first step out of the sane range.

    ``reason`` is ``""`` when the whole history is sane, else :func:`divergence_reason`
    (``label`` names whose run it was, e.g. ``"the baseline "``); ``gains`` are the law's
    ``(k_I, k_E)`` (:func:`first_divergence`).
    """
    found = first_divergence(history, c, dim, gains)
    if found is None:
        return history, ""
    k, what = found
    return cut(history, max(k - 1, 0)), divergence_reason(k, what, h, label)
