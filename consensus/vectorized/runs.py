"""The all-to-all law and the dac law on arrays: the reference runners, every sensor at once.

:func:`run_all_to_all` and :func:`run_distributed` take the arguments of
:func:`consensus.problem.law.run_all_to_all` and :func:`consensus.estimators.dac.run_distributed` (plus
``every``) and run the same steps in the same order. The all-to-all law is already
written on arrays (it calls the same :data:`consensus.problem.law.INTEGRATORS`); the dac law
runs :mod:`consensus.vectorized.dac` (the per-sensor arithmetic of
:mod:`consensus.vectorized.arith`, the consensus matrix of :mod:`consensus.vectorized.network`),
so its positions and ``G_hat`` are the reference's bits.
"""

import numpy as np

from consensus.problem.law import INTEGRATORS, History, Law
from consensus.problem.placement import V_I
from consensus.vectorized.arith import LawArrays
from consensus.vectorized.dac import DacPlan, consensus_error_of, dac_start, dac_step
from consensus.vectorized.network import consensus_matrix, edges_of
from consensus.vectorized.record import Recorder, check_every, measures, run_bound

__all__ = ["run_all_to_all", "run_distributed"]


def _placement(s0, law):
    s = np.array(s0, dtype=float)
    if s.ndim != 2 or s.shape[1] != len(law.p) or s.shape[0] != len(law.c):
        raise ValueError(f"s0: expected shape ({len(law.c)}, {len(law.p)}), got {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError("s0: positions must be finite")
    return s


def _steps(steps):
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f"steps: expected an integer >= 0, got {steps!r}")
    return int(steps)


def run_all_to_all(law: Law, s0: np.ndarray, steps: int, *, integrator: str = "euler",
                   tolerance: float = 0.0, every: int = 1) -> History:
    """Return the :class:`~consensus.problem.law.History` of :func:`consensus.problem.law.run_all_to_all`.

    The same steps as the reference (the same integrator functions), with the placement
    stored every ``every``-th step and at the last one (``History.stored_steps``) and
    the measures taken at every step.

    Parameters
    ----------
    law : consensus.problem.law.Law
    s0 : ndarray, shape (n, d)
    steps : int
    integrator : {"euler", "rk4"}
    tolerance : float
        Stop early once both the optimality error and V_E are below it (0: never).
    every : int
        Keep the placement of every ``every``-th step (and of the last).
    """
    step, s, steps = INTEGRATORS[integrator], _placement(s0, law), _steps(steps)
    rec, bound = Recorder(steps, check_every(every), s.shape, False, box=True), run_bound(law)
    row, _ = measures(law, s, bound)
    rec.add(0, s, None, row)
    for k in range(1, steps + 1):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        s = step(law, s)
        row, _ = measures(law, s, bound)
        rec.add(k, s, None, row)
        if rec.left is not None:
            break
    return rec.history()


def run_distributed(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
                    weights: str = "metropolis", tolerance: float = 0.0, every: int = 1) -> History:
    """Return the :class:`~consensus.problem.law.History` of :func:`consensus.estimators.dac.run_distributed`.

    Same arguments, plus ``every`` (see :func:`run_all_to_all`); ``graph`` is a
    networkx graph on nodes ``0..n-1`` (or an :class:`~consensus.vectorized.network.Edges`).
    Positions and ``G_hat`` are the reference's bits. The measures of every step are
    taken from G = ``sum_i phi_i`` (the reference: from the bearings of the placement,
    the same G up to round-off); the history also holds ``consensus_error`` of every step.

    Raises
    ------
    consensus.problem.local.PlacementError
        If a sensor reaches the target (or the placement stops being finite), as the reference.
    """
    s, steps = _placement(s0, law), _steps(steps)
    if isinstance(rounds_per_step, bool) or not isinstance(rounds_per_step, (int, np.integer)) \
            or rounds_per_step < 1:
        raise ValueError(f"rounds_per_step: expected an integer >= 1, got {rounds_per_step!r}")
    edges = graph if hasattr(graph, "reverse") else edges_of(graph, len(s))
    plan = DacPlan(LawArrays.of(law), consensus_matrix(edges, weights), rounds_per_step)
    rec, bound = Recorder(steps, check_every(every), s.shape, True, box=True), run_bound(law)
    state, errors, spare = dac_start(plan, s), [], None
    row = _dac_record(rec, 0, plan, state, bound)
    for k in range(1, steps + 1):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        spare, (state, error) = state, dac_step(plan, state, spare)
        errors.append(error)
        row = _dac_record(rec, k, plan, state, bound)
        if rec.left is not None:
            break
    errors.append(consensus_error_of(plan, state))
    return rec.history(consensus=np.array(errors))


def _dac_record(rec, k, plan, state, bound):
    objective = V_I(state.G)          # float(np.sum(G * G)), as the reference takes both numbers
    row = (objective, objective - bound, state.V_E)
    rec.add(k, state.positions, lambda out: state.G_hat(plan, out), row)
    return row
