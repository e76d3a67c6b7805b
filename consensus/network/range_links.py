"""Range links: the links of each step decided by the sensors' positions (``network.links = "range"``).

With ``graph = "proximity"`` and ``links = "range"`` the communication graph follows the
motion. The link ``(i, j)`` is **up at step k** when

    d_ij <= radius,   or   it was up at step k - 1 and d_ij <= radius + hysteresis,

where ``d_ij = ||s_i - s_j||`` is taken at the positions of the **start of step k**
(``s^k``: after the move of step k - 1; the initial positions for step 0, so ``E_0`` is
today's proximity graph). A step moves every sensor first and then runs its consensus
rounds over ``E_k``; each round message of step k - 1 carries its sender's position after
that step's move, which is ``s^k``, so both ends of every link of step k - 1 hold both
positions of the start of step k before step k begins. The rule reads only the two ends'
positions and the link's own past, so both ends decide it alike, and so does every engine.

Every engine compares **squared** distances computed in one order,
``d2 = (dx*dx + dy*dy) + dz*dz`` with ``dx = s_i[0] - s_j[0]``, against
``radius * radius`` and ``(radius + hysteresis) * (radius + hysteresis)``:
:func:`pair_d2` for one pair (Python floats, a sensor process) and :func:`pairs_d2` for
arrays give the same bits, so every engine brings up the same links at the same step.
"""

import numpy as np

from consensus.network.proximity import BRUTE_FORCE_MAX, pairs_within

__all__ = ["RangeLinks", "format_components", "link_up", "pair_d2", "pairs_d2", "range_pairs",
           "split_components", "split_reason", "thresholds"]

#: Candidate pairs from the k-d tree are searched this much (relative) beyond the outer
#: threshold, then decided by :func:`pairs_d2` (the tree's own distances are not ours).
_SLACK = 1e-9


def thresholds(radius, hysteresis=0.0):
    """Return ``(r2, R2)``: the squared radius and the squared radius + hysteresis.

    Examples
    --------
    >>> thresholds(2.0, 0.5)
    (4.0, 6.25)
    """
    outer = float(radius) + float(hysteresis)
    return float(radius) * float(radius), outer * outer


def pair_d2(a, b) -> float:
    """Return ``||a - b||^2`` summed coordinate by coordinate, left to right (Python floats).

    Examples
    --------
    >>> pair_d2((0.0, 0.0, 0.0), (1.0, 2.0, 2.0))
    9.0
    """
    total = 0.0
    for u, v in zip(a, b):
        dx = float(u) - float(v)
        total = total + dx * dx
    return total


def pairs_d2(s, pairs) -> np.ndarray:
    """Return :func:`pair_d2` of each row ``(i, j)`` of ``pairs`` in ``s``, as arrays (same bits)."""
    s = np.asarray(s, dtype=float)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    diff = s[pairs[:, 0]] - s[pairs[:, 1]]
    total = np.zeros(len(pairs))
    for axis in range(s.shape[1]):
        total = total + diff[:, axis] * diff[:, axis]
    return total


def link_up(d2, was_up, r2, R2) -> bool:
    """Return the rule for one link: ``d2 <= r2``, or ``was_up`` and ``d2 <= R2``."""
    return d2 <= r2 or (bool(was_up) and d2 <= R2)


def _candidates(s, outer):
    """Return every pair ``i < j`` that may lie within ``outer`` (sorted; a superset near the edge)."""
    return pairs_within(s, outer * (1.0 + _SLACK) + _SLACK, tree_above=BRUTE_FORCE_MAX)


def range_pairs(s, radius, hysteresis=0.0, up=None) -> np.ndarray:
    """Return the links of the rule at positions ``s``: an (m, 2) int array, ``i < j``, sorted.

    Parameters
    ----------
    s : array_like, shape (n, d)
        The positions the rule looks at (the start of the step).
    radius, hysteresis : float
        ``network.radius`` (> 0) and ``network.hysteresis`` (>= 0).
    up : array_like of shape (m0, 2), optional
        The links of the previous step (``i < j``); None for the first step.

    Examples
    --------
    >>> range_pairs([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0]], 1.2).tolist()
    [[0, 1]]
    >>> range_pairs([[0.0, 0.0], [1.0, 0.0], [2.5, 0.0]], 1.2, 0.5, up=[[1, 2]]).tolist()
    [[0, 1], [1, 2]]
    """
    s = np.asarray(s, dtype=float)
    r2, R2 = thresholds(radius, hysteresis)
    cand = _candidates(s, float(radius) + float(hysteresis))
    d2 = pairs_d2(s, cand)
    keep = d2 <= r2
    if up is not None and len(cand):
        n = s.shape[0]
        up = np.asarray(up, dtype=np.int64).reshape(-1, 2)
        was = np.isin(cand[:, 0] * n + cand[:, 1], up[:, 0] * n + up[:, 1])
        keep |= was & (d2 <= R2)
    return cand[keep]


class RangeLinks:
    """The links of a range run, step by step, with the counts the summary reports.

    Parameters
    ----------
    s0 : array_like, shape (n, d)
        The initial positions (they decide the links of step 0).
    radius, hysteresis : float

    Attributes
    ----------
    pairs : ndarray, shape (m, 2)
        The links of the current step.
    changes : int
        Links that came up or went down, summed over the steps so far (``edge_changes``).
    edges_min, edges_max : int
        The fewest and the most links of any step so far.
    """

    def __init__(self, s0, radius, hysteresis=0.0):
        self.radius, self.hysteresis = float(radius), float(hysteresis)
        self.n = np.asarray(s0).shape[0]
        self.pairs = range_pairs(s0, self.radius, self.hysteresis)
        self.changes = 0
        self.edges_min = self.edges_max = len(self.pairs)

    def advance(self, s):
        """Move to the next step, whose links ``s`` (its starting positions) decide; return ``(added, removed)``.

        ``added`` and ``removed`` are (·, 2) int arrays of the links that came up and went down.
        """
        new = range_pairs(s, self.radius, self.hysteresis, up=self.pairs)
        n = self.n
        old_ids, new_ids = self.pairs[:, 0] * n + self.pairs[:, 1], new[:, 0] * n + new[:, 1]
        added = new[~np.isin(new_ids, old_ids)]
        removed = self.pairs[~np.isin(old_ids, new_ids)]
        self.pairs = new
        self.changes += len(added) + len(removed)
        self.edges_min, self.edges_max = min(self.edges_min, len(new)), max(self.edges_max, len(new))
        return added, removed


def split_components(pairs, n, alive=None):
    """Return the connected components of the graph of ``pairs`` (lists of ids, sorted), or None if connected.

    Only the sensors in ``alive`` (all ``n`` when None) count: a departed sensor is no component.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nodes = np.arange(n) if alive is None else np.asarray(sorted(alive), dtype=np.int64)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    adjacency = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(adjacency, directed=False)
    groups = {}
    for i in nodes.tolist():
        groups.setdefault(int(labels[i]), []).append(int(i))
    if len(groups) <= 1:
        return None
    return sorted(groups.values())


def format_components(components) -> str:
    """Return components as ``[[0..11], [12..29]]``: runs of consecutive ids written ``a..b``.

    Examples
    --------
    >>> format_components([[0, 1, 2, 5], [3, 4]])
    '[[0..2, 5], [3..4]]'
    """
    out = []
    for comp in components:
        runs, start = [], None
        for k, v in enumerate(comp):
            if start is None:
                start = v
            if k + 1 == len(comp) or comp[k + 1] != v + 1:
                runs.append(f"{start}..{v}" if v > start else f"{v}")
                start = None
        out.append("[" + ", ".join(runs) + "]")
    return "[" + ", ".join(out) + "]"


def split_reason(step, components) -> str:
    """Return the failed run's reason for a range graph that split at ``step``.

    Examples
    --------
    >>> split_reason(412, [list(range(12)), list(range(12, 30))])
    'the range graph split at step 412 into components [[0..11], [12..29]]: raise network.radius or set network.keep_connected = true'
    """
    return (f"the range graph split at step {step} into components {format_components(components)}: "
            "raise network.radius or set network.keep_connected = true")
