"""The smallest distance between two live sensors, of one placement and step after step.

:func:`min_separation` is the exact minimum over every pair of one placement (a k-d tree
above :data:`~consensus.network.proximity.BRUTE_FORCE_MAX` sensors). :class:`Separations`
follows it through a run at little cost per step: at a *base* step ``b`` it keeps the
pairs closer than ``m_b + 4 δ`` (``m_b`` the minimum there, ``δ = max(m_b, tiny)``);
while no sensor has moved more than ``δ`` from its base position, every other pair is at
least ``m_b + 4 δ - 2 δ`` apart, more than the kept pair that was closest at ``b`` can be
(``m_b + 2 δ``), so the minimum over the kept pairs is the exact minimum. A sensor that
moves farther, or a change of who is alive, makes the step a new base.
"""

import numpy as np

from consensus.network.proximity import BRUTE_FORCE_MAX

__all__ = ["Separations", "close_pairs", "min_separation", "run_separations"]

_BLOCK = 256


def _live(s, alive):
    s = np.asarray(s, dtype=float)
    return s if alive is None else s[np.asarray(alive, dtype=bool)]


def min_separation(s, alive=None) -> float:
    """Return the smallest distance between two of the sensors ``alive`` (all when None); inf below two.

    Examples
    --------
    >>> min_separation([[0.0, 0.0], [3.0, 4.0], [0.0, 1.5]])
    1.5
    >>> min_separation([[0.0, 0.0], [3.0, 4.0], [0.0, 1.5]], alive=[True, True, False])
    5.0
    """
    s = _live(s, alive)
    n = len(s)
    if n < 2:
        return float("inf")
    if n > BRUTE_FORCE_MAX:
        from scipy.spatial import cKDTree

        dist, _ = cKDTree(s).query(s, k=2)
        return float(np.min(dist[:, 1]))
    best = np.inf
    for start in range(0, n, _BLOCK):
        rows = s[start:start + _BLOCK]
        d2 = np.sum((rows[:, None, :] - s[None, :, :]) ** 2, axis=2)
        k = np.arange(len(rows))
        d2[k, start + k] = np.inf
        best = min(best, float(d2.min()))
    return float(np.sqrt(best))


def close_pairs(s, reach) -> np.ndarray:
    """Return every pair ``i < j`` of ``s`` within ``reach`` (an (m, 2) int array)."""
    s = np.asarray(s, dtype=float)
    if len(s) > BRUTE_FORCE_MAX:
        from scipy.spatial import cKDTree

        return cKDTree(s).query_pairs(reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)
    blocks = [np.zeros((0, 2), dtype=np.int64)]
    for start in range(0, len(s), _BLOCK):
        rows = s[start:start + _BLOCK]
        d2 = np.sum((rows[:, None, :] - s[None, :, :]) ** 2, axis=2)
        k, j = np.nonzero(d2 <= reach * reach)
        keep = start + k < j
        blocks.append(np.column_stack([start + k[keep], j[keep]]).astype(np.int64))
    return np.concatenate(blocks)


class Separations:
    """The minimum separation of every step of a run, fed one placement at a time (see the module).

    Attributes
    ----------
    values : list of float
        One per :meth:`add`, in order.
    bases : int
        How many steps were bases (a full search).
    """

    def __init__(self):
        self.values, self.bases = [], 0
        self._base = self._alive = self._pairs = None
        self._slack = 0.0

    def add(self, s, alive=None) -> float:
        """Return the minimum separation of ``s`` among the sensors ``alive`` and keep it in :attr:`values`."""
        s = np.asarray(s, dtype=float)
        mask = None if alive is None else np.asarray(alive, dtype=bool).copy()
        same = (self._alive is None and mask is None) or (
            self._alive is not None and mask is not None and np.array_equal(self._alive, mask))
        if self._base is None or not same or not self._within(s):
            value = self._rebase(s, mask)
        elif len(self._pairs):
            diff = s[self._pairs[:, 0]] - s[self._pairs[:, 1]]
            value = float(np.sqrt(np.min(np.sum(diff * diff, axis=1))))
        else:
            value = float("inf")
        self.values.append(value)
        return value

    def _within(self, s):
        moved = s - self._base
        return bool(np.max(np.sum(moved * moved, axis=1)) <= self._slack * self._slack)

    def _rebase(self, s, mask):
        self.bases += 1
        self._base, self._alive = s.copy(), mask
        ids = np.arange(len(s)) if mask is None else np.flatnonzero(mask)
        live = s[ids]
        m = min_separation(live)
        if not np.isfinite(m):
            self._pairs, self._slack = np.zeros((0, 2), dtype=np.int64), np.inf
            return m
        self._slack = max(m, 1e-12 * (1.0 + float(np.max(np.abs(live)))))
        self._pairs = ids[close_pairs(live, m + 4.0 * self._slack)]
        return m


def run_separations(history) -> np.ndarray:
    """Return the minimum separation of each step of a history (live sensors only), shape (K + 1,).

    The engine's own per-step values when it measured them (``history.min_separation``),
    else computed from its positions (with ``stored_steps``: of the stored steps only).
    """
    if getattr(history, "min_separation", None) is not None:
        return np.asarray(history.min_separation, dtype=float)
    alive = getattr(history, "alive", None)
    stored = history.stored()
    seps = Separations()
    for row, s in enumerate(history.positions):
        seps.add(s, None if alive is None else alive[stored[row]])
    return np.array(seps.values, dtype=float)
