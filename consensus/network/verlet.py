"""Range links from a Verlet list: the pairs of :func:`~consensus.network.range_links.range_pairs`, fewer searches.

:class:`VerletLinks` follows :class:`~consensus.network.range_links.RangeLinks` (the same
``pairs``, ``changes``, ``edges_min``, ``edges_max`` and ``advance``) but searches the
candidate pairs only now and then. At a rebuild it keeps every pair within
``radius + hysteresis + margin`` of the positions then, ``a``; afterwards, with
``delta_i = ||s_i - a_i||``, a pair left out is farther than

    radius + hysteresis + margin - delta_i - delta_j

so while the two largest displacements sum to less than the margin (less a relative
``1e-6`` of it, far above round-off) no pair left out can be within ``radius +
hysteresis``: the candidates hold every pair the rule can bring or keep up. Beyond that,
only a pair of two sensors that each moved at least the margin less the largest
displacement can be missed; while the largest displacement is below the margin and those
sensors are few, their pairs within ``radius + hysteresis`` now are searched directly, and
the list stands as long as each of them is a candidate. The rule is
then decided on the candidates by :func:`~consensus.network.range_links.pairs_d2` and the
same comparisons as :func:`~consensus.network.range_links.range_pairs`, pair by pair, so
the links are ``range_pairs``' to the bit. A rebuild happens at the first step whose
displacements break that bound.

The candidates are indexed once per rebuild; the link state is a boolean over them
(:attr:`VerletLinks.up`), which is what the vectorized engine keeps its per-edge state on.
"""

import numpy as np

from consensus.network.range_links import _SLACK, _candidates, pairs_d2, thresholds

__all__ = ["VerletLinks"]

#: A rebuild happens once the two largest displacements reach this fraction of the margin.
_SAFE = 1.0 - 1e-6
#: Beyond that, the pairs of the sensors that moved most are checked directly, up to this share of
#: the sensors: a direct look costs about a microsecond a sensor it takes in, a rebuild about six
#: a sensor of the swarm (n = 10,000), so past a tenth a few steps of looks cost a rebuild.
_FAST_SHARE = 0.1


class VerletLinks:
    """The links of a range run over a Verlet list of candidate pairs (see the module).

    Parameters
    ----------
    s0 : array_like, shape (n, d)
        The initial positions (they decide the links of step 0).
    radius, hysteresis : float
    margin : float, optional
        How far beyond ``radius + hysteresis`` the candidates reach (default: a fifth of
        ``radius + hysteresis``).
    decide : callable, optional
        ``decide(s, cand, was, r2, R2, alive, fresh) -> (up, changed)``: the rule on every
        candidate (``was`` may be updated in place and returned) and the candidates whose
        state changed (increasing), with :func:`~consensus.network.range_links.pairs_d2`'s
        arithmetic; ``fresh`` says the candidates are new. A compiled twin of the numpy
        decision that looks again only at the pairs near a threshold
        (:class:`consensus.vectorized.compiled.range_decide.Watch`); its ``motion(s, anchor)
        -> (each, largest, second)`` then measures the displacements and its ``search(s,
        reach, guess)`` finds the candidates.

    Attributes
    ----------
    cand : ndarray, shape (C, 2)
        The candidate pairs ``i < j``, sorted.
    up : ndarray of bool, shape (C,)
        The candidates that are links of the current step.
    m : int
        The links of the current step, counted.
    changes, edges_min, edges_max : int
        As :class:`~consensus.network.range_links.RangeLinks`'.
    each : ndarray, shape (n,)
        How far each sensor is from where it was at the last rebuild (as of the last step).
    rebuilds : int
        Candidate searches after the first.
    kept : int
        Steps at which the direct look at the sensors that moved most kept the list.
    """

    def __init__(self, s0, radius, hysteresis=0.0, margin=None, decide=None):
        s0 = np.asarray(s0, dtype=float)
        self.radius, self.hysteresis = float(radius), float(hysteresis)
        self.outer = self.radius + self.hysteresis
        self.margin = 0.2 * self.outer if margin is None else float(margin)
        if not self.margin >= 0.0:
            raise ValueError(f"margin: expected a number >= 0, got {margin!r}")
        self.r2, self.R2 = thresholds(self.radius, self.hysteresis)
        self.n, self.rebuilds, self.kept = s0.shape[0], -1, 0
        self.decide = decide
        self._rebuild(s0)
        self.up, self._pairs = pairs_d2(s0, self.cand) <= self.r2, None
        self.changes, self.m = 0, int(np.count_nonzero(self.up))
        self.edges_min = self.edges_max = self.m

    @property
    def pairs(self):
        """The links of the current step, (m, 2), sorted (``cand[up]``)."""
        if self._pairs is None:
            self._pairs = self.cand[self.up]
        return self._pairs

    def _rebuild(self, s):
        self.anchor = s.copy()
        search = getattr(self.decide, "search", None)
        if search is None:
            self.cand = _candidates(s, self.outer + self.margin)
        else:
            guess = len(self.cand) if self.rebuilds >= 0 else 0
            self.cand = search(s, (self.outer + self.margin) * (1.0 + _SLACK) + _SLACK, guess)
        self.rebuilds += 1
        self.moved, self.each, self._keys = 0.0, np.zeros(len(s)), None

    def stale(self, s):
        """Return True when the candidates may miss a pair at positions ``s`` (a rebuild is due)."""
        if self.n < 2:
            return False
        motion = getattr(self.decide, "motion", None)
        if motion is None:
            moved = self.each = np.sqrt(np.sum((s - self.anchor) ** 2, axis=1))
            two = np.partition(moved, self.n - 2)[-2:]
        else:
            moved, top, second = motion(s, self.anchor)
            self.each, two = moved, (second, top)
        self.moved = float(two[0] + two[1])
        if self.moved < self.margin * _SAFE:
            return False
        # A pair left out can be within range only if both ends moved at least margin - (the most
        # any moved): look at those pairs themselves (at most a share _FAST_SHARE of the sensors, else rebuild).
        fast = np.flatnonzero(moved >= self.margin * _SAFE - float(two[1]))
        if len(fast) > max(_FAST_SHARE * self.n, 2.0) or float(two[1]) >= self.margin * _SAFE:
            return True
        reach = self.outer * (1.0 + _SLACK) + _SLACK
        search = getattr(self.decide, "search", None)
        if search is None:
            from scipy.spatial import cKDTree

            near = fast[cKDTree(s[fast]).query_pairs(reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)]
            near = np.sort(near, axis=1)
        else:       # fast is increasing: the pairs come out i < j
            near = fast[search(s[fast], reach)].reshape(-1, 2)
        if self._keys is None:
            self._keys = self.cand[:, 0] * self.n + self.cand[:, 1]
        keys, have = near[:, 0] * self.n + near[:, 1], self._keys
        at = np.minimum(np.searchsorted(have, keys), max(len(have) - 1, 0))
        missed = len(keys) > 0 and (len(have) == 0 or bool(np.any(have[at] != keys)))
        self.kept += not missed
        return missed

    def advance(self, s, alive=None):
        """Move to the next step, whose links ``s`` decide; return ``(added, removed, old_of_new)``.

        ``added`` and ``removed`` index the candidates (after any rebuild) and the
        candidates before it; ``old_of_new`` is None, or after a rebuild the index of each
        new candidate among the old ones (-1: new). ``alive`` (n,) bool: sensors that
        departed have no links. :attr:`pairs` holds the new links.
        """
        s = np.asarray(s, dtype=float)
        old_up, old_cand, old_of_new = self.up, self.cand, None
        old_m = self.m
        if self.stale(s):
            self._rebuild(s)
            old_of_new = _index_of(old_cand, self.cand, self.n)
            was = np.zeros(len(self.cand), dtype=bool)
            was[old_of_new >= 0] = old_up[old_of_new[old_of_new >= 0]]
        else:
            was = old_up
        if self.decide is not None:
            up, changed = self.decide(s, self.cand, was, self.r2, self.R2,
                                      np.ones(self.n, dtype=bool) if alive is None else alive, old_of_new is not None)
            added = changed[up[changed]]
            removed = changed[~up[changed]]
            m = int(np.count_nonzero(up)) if old_of_new is not None else old_m + len(added) - len(removed)
        else:
            d2 = pairs_d2(s, self.cand)
            up = (d2 <= self.r2) | (was & (d2 <= self.R2))
            if alive is not None:
                up &= alive[self.cand[:, 0]] & alive[self.cand[:, 1]]
            added, removed, m = np.flatnonzero(up & ~was), np.flatnonzero(was & ~up), int(np.count_nonzero(up))
        if old_of_new is not None:
            kept = np.zeros(len(old_cand), dtype=bool)
            kept[old_of_new[up & (old_of_new >= 0)]] = True
            removed = np.flatnonzero(old_up & ~kept)
        self.up, self._pairs, self.m = up, None, m
        self.changes += len(added) + len(removed)
        self.edges_min, self.edges_max = min(self.edges_min, m), max(self.edges_max, m)
        return added, removed, old_of_new


def _index_of(old, new, n):
    """Return, for each row of ``new``, its index in ``old`` (both sorted pair arrays), or -1."""
    old_ids, new_ids = old[:, 0] * n + old[:, 1], new[:, 0] * n + new[:, 1]
    at = np.searchsorted(old_ids, new_ids)
    found = at < len(old_ids)
    found[found] = old_ids[at[found]] == new_ids[found]
    return np.where(found, at, -1)
