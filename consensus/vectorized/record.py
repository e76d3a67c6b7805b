"""What a vectorized run keeps: every per-step measure, and the placements of every k-th step.

A run of K steps measures every step (objective, optimality error, V_E, consensus error)
but stores positions and ``G_hat`` only at the steps ``0, k, 2k, ...`` and at the last
step, so that its memory is bounded by ``n (K / k + 2)`` rows whatever K is. The
``stored_steps`` of the returned history say which steps the rows are.
"""

import numpy as np

from consensus.problem.bounds import lower_bound
from consensus.problem.divergence import LEFT_BOX, left_box, start_box
from consensus.problem.law import History
from consensus.problem.placement import V_I

__all__ = ["Recorder", "check_every", "measures", "run_bound"]


def check_every(every):
    """Return ``every`` as an int >= 1, or raise ValueError."""
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every: expected an integer >= 1, got {every!r}")
    return int(every)


def measures(law, s, bound):
    """Return (objective, optimality error, V_E) and G of ``s``, as :meth:`Law.measures` does.

    ``bound`` is ``lower_bound(law.c, d)``, computed once per run.
    """
    G = law.G(s)
    return (V_I(G), float(np.sum(G * G)) - bound, law.potential.value(s)), G


class Recorder:
    """Collects one run: measures of every step, rows of every ``every``-th step and the last.

    Parameters
    ----------
    steps : int
        The most steps the run may take (to size the buffers).
    every : int
    shape : tuple
        Shape of one placement, (n, d).
    with_G_hat : bool
        Whether the run has estimates ``G_hat`` (n, d, d).
    box : bool
        Watch every step's placement against the start's box
        (:func:`consensus.problem.divergence.start_box`): :attr:`left` is then the first
        step out of it (the runner stops there; the history's ``diverged_at``), so a run
        stops on the step the reference's history is cut at, before its numbers overflow.
    """

    def __init__(self, steps, every, shape, with_G_hat, box=False):
        self.every = check_every(every)
        rows = steps // self.every + 2
        n, d = shape
        self.positions = np.empty((rows, n, d))
        self.G_hat = np.empty((rows, n, d, d)) if with_G_hat else None
        self.stored, self.rows = [], []
        self.last = None
        self.box, self.watch, self.left = None, box, None

    def add(self, k, s, G_hat, row):
        """Record step ``k``: its measures ``row`` (a tuple), and its arrays if ``k`` is due.

        The arrays are copied when stored; otherwise only a reference to them is kept, so
        the caller must not change them in place afterwards. ``G_hat`` may be a function
        that writes the (n, d, d) array to the one it is given, called only when the step
        is stored.
        """
        self.rows.append(row)
        self.last = (k, s, G_hat)
        if self.watch:
            self._watch(k, s)
        if k % self.every == 0:
            self._store(k, s, G_hat)

    def _watch(self, k, s):
        if self.box is None:
            self.box = start_box(s)
        elif self.left is None and left_box(s, self.box):
            finite = bool(np.isfinite(s).all())
            self.left = (k, LEFT_BOX if finite else "the positions stopped being finite")

    def _store(self, k, s, G_hat):
        j = len(self.stored)
        self.positions[j] = s
        if self.G_hat is not None and callable(G_hat):
            G_hat(self.G_hat[j])
        elif self.G_hat is not None:
            self.G_hat[j] = G_hat.reshape(self.G_hat.shape[1:])
        self.stored.append(k)

    def columns(self):
        """Return the per-step measures as arrays, one per measure."""
        table = np.array(self.rows, dtype=float).reshape(len(self.rows), -1)
        return [table[:, j] for j in range(table.shape[1])]

    def arrays(self):
        """Store the last step if it is not yet; return (positions, G_hat, stored_steps)."""
        k, s, G_hat = self.last
        if not self.stored or self.stored[-1] != k:
            self._store(k, s, G_hat)
        count = len(self.stored)
        G_hat = None if self.G_hat is None else self.G_hat[:count]
        return self.positions[:count], G_hat, np.array(self.stored, dtype=np.int64)

    def history(self, consensus=None):
        """Return the :class:`~consensus.problem.law.History` of rows (objective, optimality error, V_E)."""
        positions, G_hat, stored = self.arrays()
        cols = self.columns()
        out = History(positions, cols[0], cols[1], cols[2], G_hat, stored_steps=stored,
                      consensus_error=consensus)
        if self.left is not None:
            out.diverged_at, out.diverged_what = self.left
        return out


def run_bound(law):
    """Return the lower bound of ``||G||^2`` of the law's weights (once per run)."""
    return lower_bound(law.c, len(law.p))
