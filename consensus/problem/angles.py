"""The angles at the target between pairs of sensors, as statistics for any number of sensors.

:func:`consensus.problem.placement.pairwise_angles` returns all ``n (n - 1) / 2`` angles; at
10,000 sensors that is 5e7 numbers. :func:`angle_stats` gives their count, minimum,
maximum and mean in blocks of rows of the bearings' Gram matrix, in memory linear in n
(above :data:`MEAN_MAX_N` sensors, the minimum and maximum only).
"""

import numpy as np

from consensus.problem.placement import bearings

__all__ = ["angle_stats"]

#: About this many pairs per block.
BLOCK_PAIRS = 1 << 21
#: Above this many sensors the mean is left out (None) and min and max come from nearest
#: neighbours among the bearings: one arccos per pair took 2.5 s at 10,000 sensors here.
MEAN_MAX_N = 2000


def angle_stats(s, p) -> dict:
    """Return ``{"pairs", "min", "max", "mean"}`` of the angles at the target, in degrees.

    Parameters
    ----------
    s : ndarray, shape (n, d)
    p : ndarray, shape (d,)

    Raises
    ------
    PlacementError
        If a sensor is at the target.
    ValueError
        If ``s`` is not finite.

    Examples
    --------
    >>> import numpy as np
    >>> angle_stats(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]), np.zeros(2))
    {'pairs': 3, 'min': 90.0, 'max': 180.0, 'mean': 120.0}
    """
    s = np.asarray(s, dtype=float)
    if not np.isfinite(s).all():
        raise ValueError("angle_stats: the positions are not finite")
    g = bearings(s, p)
    n = len(g)
    pairs = n * (n - 1) // 2
    if pairs == 0:
        return {"pairs": 0, "min": None, "max": None, "mean": None}
    if n > MEAN_MAX_N:
        return {"pairs": pairs, **_extremes(g), "mean": None}
    rows = max(1, BLOCK_PAIRS // n)
    lo, hi, total = 180.0, 0.0, 0.0
    for i0 in range(0, n - 1, rows):
        i1 = min(i0 + rows, n - 1)
        cos = np.clip(g[i0:i1] @ g[i0 + 1:].T, -1.0, 1.0)
        # Row i of the block pairs sensor i0 + i with sensors i0 + i + 1 .. n - 1 only.
        upper = np.triu(np.ones(cos.shape, dtype=bool))
        angles = np.degrees(np.arccos(cos[upper]))
        lo, hi, total = min(lo, float(angles.min())), max(hi, float(angles.max())), total + float(angles.sum())
    return {"pairs": pairs, "min": lo, "max": hi, "mean": total / pairs}


def _extremes(g):
    """Return ``{"min", "max"}`` of the angles by nearest neighbours among the bearings.

    The smallest angle is between the two closest unit bearings, the largest between a
    bearing and the one closest to its opposite; a chord ``c`` spans ``2 arcsin(c / 2)``.
    A k-d tree finds both in O(n log n) (:class:`scipy.spatial.cKDTree`).
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(g)
    closest, _ = tree.query(g, k=2)         # the first neighbour is the bearing itself
    opposite, _ = tree.query(-g, k=1)
    chord_min, chord_anti = float(closest[:, 1].min()), float(opposite.min())
    return {"min": float(np.degrees(2.0 * np.arcsin(min(chord_min / 2.0, 1.0)))),
            "max": 180.0 - float(np.degrees(2.0 * np.arcsin(min(chord_anti / 2.0, 1.0))))}
