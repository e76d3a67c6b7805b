"""The all-to-all law and the dac law on arrays: the reference runners, every sensor at once.

:func:`run_all_to_all` and :func:`run_distributed` take the arguments of
:func:`consensus.law.run_all_to_all` and :func:`consensus.dac.run_distributed` (plus
``every``) and run the same steps in the same order. The all-to-all law is already
written on arrays (it calls the same :data:`consensus.law.INTEGRATORS`); the dac law
uses the per-sensor arithmetic of :mod:`consensus.vectorized.arith` and the consensus
matrix of :mod:`consensus.vectorized.network`, so its positions and ``G_hat`` are the
reference's bits. The measures of every step are the reference's (:meth:`Law.measures`).
"""

import numpy as np

from consensus.law import INTEGRATORS
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from consensus.vectorized.network import consensus_matrix, edges_of
from consensus.vectorized.record import Recorder, check_every, consensus_error, measures, run_bound

__all__ = ["DacArrays", "dac_start", "dac_step", "run_all_to_all", "run_distributed"]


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


def run_all_to_all(law, s0, steps, *, integrator="euler", tolerance=0.0, every=1):
    """Return the :class:`~consensus.law.History` of :func:`consensus.law.run_all_to_all`.

    The same steps as the reference (the same integrator functions), with the placement
    stored every ``every``-th step and at the last one (``History.stored_steps``) and
    the measures taken at every step.

    Parameters
    ----------
    law : consensus.law.Law
    s0 : ndarray, shape (n, d)
    steps : int
    integrator : {"euler", "rk4"}
    tolerance : float
        Stop early once both the optimality error and V_E are below it (0: never).
    every : int
        Keep the placement of every ``every``-th step (and of the last).
    """
    step, s, steps = INTEGRATORS[integrator], _placement(s0, law), _steps(steps)
    rec, bound = Recorder(steps, check_every(every), s.shape, False), run_bound(law)
    row, _ = measures(law, s, bound)
    rec.add(0, s, None, row)
    for k in range(1, steps + 1):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        s = step(law, s)
        row, _ = measures(law, s, bound)
        rec.add(k, s, None, row)
    return rec.history()


class DacArrays:
    """The dac state of every sensor: positions ``s``, consensus variables ``x``, local terms ``phi``.

    ``x`` and ``phi`` have shape (n, d * d) (row-major matrices); ``G_hat = n x``.
    """

    __slots__ = ("s", "x", "phi")

    def __init__(self, s, x, phi):
        self.s, self.x, self.phi = s, x, phi


def dac_start(arrays, s0):
    """Return the initial :class:`DacArrays`: ``x_i(0) = phi_i(s_i(0))`` about ``arrays.p``."""
    g, _ = local_bearings(s0, arrays.p)
    phi = local_phi(g, arrays.c2)
    return DacArrays(s0, phi, phi)


def dac_step(arrays, state, W, rounds_per_step):
    """Return the state after one move and ``rounds_per_step`` rounds (the steps of :mod:`consensus.dac`).

    1. every sensor moves with its own ``G_hat_i = n x_i``;
    2. ``x <- W x + phi(new) - phi(old)``;
    3. ``m - 1`` rounds ``x <- W x``.
    """
    n = len(state.s)
    s = local_move(arrays, state.s, n * state.x)
    g, _ = local_bearings(s, arrays.p)
    phi = local_phi(g, arrays.c2)
    x = W @ state.x + phi - state.phi
    for _ in range(rounds_per_step - 1):
        x = W @ x
    return DacArrays(s, x, phi)


def run_distributed(law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis", tolerance=0.0,
                    every=1):
    """Return the :class:`~consensus.law.History` of :func:`consensus.dac.run_distributed`.

    Same arguments, plus ``every`` (see :func:`run_all_to_all`); ``graph`` is a
    networkx graph on nodes ``0..n-1`` (or an :class:`~consensus.vectorized.network.Edges`).
    The history also holds ``consensus_error`` of every step. Positions and ``G_hat``
    are the reference's bits.

    Raises
    ------
    consensus.local.PlacementError
        If a sensor reaches the target (or the placement stops being finite), as the reference.
    """
    s, steps = _placement(s0, law), _steps(steps)
    if isinstance(rounds_per_step, bool) or not isinstance(rounds_per_step, (int, np.integer)) \
            or rounds_per_step < 1:
        raise ValueError(f"rounds_per_step: expected an integer >= 1, got {rounds_per_step!r}")
    n = len(s)
    edges = graph if hasattr(graph, "reverse") else edges_of(graph, n)
    W = consensus_matrix(edges, weights)
    arrays, bound = LawArrays.of(law), run_bound(law)
    rec = Recorder(steps, check_every(every), s.shape, True)
    state = dac_start(arrays, s)
    row = _dac_record(rec, 0, law, state, bound)
    for k in range(1, steps + 1):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        state = dac_step(arrays, state, W, int(rounds_per_step))
        row = _dac_record(rec, k, law, state, bound)
    return rec.history()


def _dac_record(rec, k, law, state, bound):
    G_hat = len(state.s) * state.x
    row, G = measures(law, state.s, bound)
    row = row + (consensus_error(G_hat, G),)
    rec.add(k, state.s, G_hat, row)
    return row
