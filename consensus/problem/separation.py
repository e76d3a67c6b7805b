"""The smallest distance between two live sensors, of one placement and step after step.

:func:`min_separation` is the exact minimum over every pair of one placement (a k-d tree
above :data:`TREE_MIN` sensors). :class:`Separations`
follows it through a run at little cost per step: at a *base* step ``b`` it keeps the
pairs within ``r = m_b + 4 δ`` (``m_b`` the minimum there, ``δ >= m_b``: one k-d tree search of
the pairs within a reach ``r``, widened until it holds a pair and is at least ``5 m_b``);
while no sensor has moved more than ``δ`` from its base position, every other pair is at
least ``m_b + 4 δ - 2 δ`` apart, more than the kept pair that was closest at ``b`` can be
(``m_b + 2 δ``), so the minimum over the kept pairs is the exact minimum. A sensor that
moves farther, or a change of who is alive, makes the step a new base.
"""

import numpy as np

from consensus.network.proximity import pairs_within

#: Above this many sensors the searches use a k-d tree (scipy), below it numpy blocks.
TREE_MIN = 256
__all__ = ["Separations", "close_pairs", "min_separation", "nearest", "run_separations"]

_BLOCK = 256


def _live(s, alive):
    s = np.asarray(s, dtype=float)
    return s if alive is None else s[np.asarray(alive, dtype=bool)]


def nearest(s) -> np.ndarray:
    """Return every sensor's distance to its nearest other sensor, shape (n,) (n >= 2)."""
    s = np.asarray(s, dtype=float)
    if len(s) > TREE_MIN:
        from scipy.spatial import cKDTree

        dist, _ = cKDTree(s).query(s, k=2)
        return dist[:, 1]
    out = np.empty(len(s))
    for start in range(0, len(s), _BLOCK):
        rows = s[start:start + _BLOCK]
        d2 = np.sum((rows[:, None, :] - s[None, :, :]) ** 2, axis=2)
        k = np.arange(len(rows))
        d2[k, start + k] = np.inf
        out[start:start + len(rows)] = np.sqrt(d2.min(axis=1))
    return out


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
    return float("inf") if len(s) < 2 else float(np.min(nearest(s)))


def close_pairs(s, reach) -> np.ndarray:
    """Return every pair ``i < j`` of ``s`` within ``reach`` (an (m, 2) int array, in no set order)."""
    return pairs_within(s, reach, tree_above=TREE_MIN, ordered=False)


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
        self._slack, self._reach = 0.0, 0.0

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
        """A full search at ``s``: the pairs within a reach ``r >= 5 m``, and ``δ = (r - m) / 4``."""
        self.bases += 1
        self._base, self._alive = s.copy(), mask
        ids = np.arange(len(s)) if mask is None else np.flatnonzero(mask)
        live = s[ids]
        if len(live) < 2:
            self._pairs, self._slack = np.zeros((0, 2), dtype=np.int64), np.inf
            return float("inf")
        r = self._reach if self._reach else _spacing(live) / 4.0
        while True:
            pairs = close_pairs(live, r)
            if len(pairs):
                diff = live[pairs[:, 0]] - live[pairs[:, 1]]
                m = float(np.sqrt(np.min(np.sum(diff * diff, axis=1))))
                if r >= 5.0 * m:
                    break
                r = 5.0 * m
            else:
                r = 2.0 * r
        floor = 1e-12 * (1.0 + float(np.max(np.abs(live))))
        self._slack = max((r - m) / 4.0, floor)
        self._pairs = ids[pairs]
        # the next base searches as far: nearer when this one kept more pairs than sensors
        self._reach = r if len(pairs) <= 2 * len(live) else r / 2.0
        return m


def _spacing(s):
    """Return the side of the box of ``s`` per sensor, (volume / n)^(1/d) over its non-flat axes."""
    extent = np.ptp(s, axis=0)
    extent = extent[extent > 0]
    if not len(extent):
        return 1.0
    return float(np.prod(extent) / len(s)) ** (1.0 / len(extent))


def run_separations(history) -> np.ndarray:
    """Return the minimum separation of each row of a history's positions (live sensors only).

    Every step for a history that keeps every step; with ``stored_steps`` (the vectorized
    engine's ``[output] every`` > 1) the steps it keeps, each among the sensors alive then.
    """
    alive = getattr(history, "alive", None)
    stored = history.stored()
    seps = Separations()
    for row, s in enumerate(history.positions):
        seps.add(s, None if alive is None else alive[stored[row]])
    return np.array(seps.values, dtype=float)
