"""The range rule on the Verlet list's candidates in compiled loops (optional: Numba), a watch list.

:class:`consensus.network.verlet.VerletLinks` decides the links of a step on its candidate
pairs. :class:`Watch` decides again only the pairs whose distance may have crossed the
threshold that could change them, each one from its own distance computed as
:func:`consensus.network.range_links.pairs_d2` does (``((0 + dx dx) + dy dy) + dz dz``, no
``fastmath``), so the links are ``range_pairs``' to the bit:

- a link that is up goes down only beyond ``radius + hysteresis`` (``d2 > R2``), a pair that
  is down comes up only within the radius (``d2 <= r2``): one threshold ``T`` per pair;
- every sensor's path length ``P_i`` (the sum of its moves between decisions) bounds how far
  it went: after a pair is decided at distance ``d``, its distance differs from ``d`` by at
  most the growth of ``P_i + P_j`` since, so the pair cannot change before
  ``P_i + P_j`` reaches its **due** ``P_i + P_j + |d - T|`` of then (less a relative ``1e-6``
  of ``T`` and ``1e-9`` of the coordinates' size, far above the round-off of a distance).

A step looks at every candidate's due (a comparison) and computes the distance of those
that are due; a departed sensor's pairs go down and are never due again.
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["Watch", "decide_for"]

#: Relative room left under every gap (the round-off of a distance is about 1e-16 of it).
_ROOM = 1e-6


def decide_pass(s, rows, col, up, due, P, r2, R2, r, R, room, alive, changed):
    """Decide the rule on the candidates that are due (``up`` and ``due`` updated in place); return how many changed.

    The candidates ``(i, col[c])`` of sensor ``i`` are ``rows[i]:rows[i + 1]``; ``changed`` is
    written with those whose state changed, increasing.
    """
    d = s.shape[1]
    m = 0
    for i in range(len(rows) - 1):
        mine = P[i]
        for c in range(rows[i], rows[i + 1]):
            j = col[c]
            reach = mine + P[j]
            if reach < due[c]:
                continue
            total = 0.0
            size = 0.0
            for a in range(d):
                dx = s[i, a] - s[j, a]
                total = total + dx * dx
                size = max(size, abs(s[i, a]), abs(s[j, a]))
            was = up[c]
            live = alive[i] and alive[j]
            u = (total <= r2 or (was and total <= R2)) and live
            if not live:
                due[c] = np.inf
            else:
                T = R if u else r
                due[c] = reach + (abs(np.sqrt(total) - T) - room * T - 1e-9 * size)
            if u != was:
                up[c] = u
                changed[m] = c
                m += 1
    return m


def motion_pass(s, last, anchor, P, each):
    """Add every sensor's move since ``last`` to ``P``; write its distance from ``anchor`` to ``each``; return the two largest.

    A move's length is rounded up (a relative ``1e-12`` and ``1e-15`` of the coordinates).
    """
    n, d = s.shape
    top, second = 0.0, 0.0
    for i in range(n):
        step = 0.0
        away = 0.0
        size = 0.0
        for a in range(d):
            dx = s[i, a] - last[i, a]
            step = step + dx * dx
            da = s[i, a] - anchor[i, a]
            away = away + da * da
            size = max(size, abs(s[i, a]))
        P[i] = P[i] + (np.sqrt(step) * (1.0 + 1e-12) + 1e-15 * size)
        e = np.sqrt(away)
        each[i] = e
        if e > top:
            top, second = e, top
        elif e > second:
            second = e
    return top, second


class Watch:
    """The decision of :class:`~consensus.network.verlet.VerletLinks` on a watch list (see the module).

    Parameters
    ----------
    n : int
        Sensors.
    """

    def __init__(self, n):
        self.P, self.last, self.due, self.alive, self.changed = np.zeros(n), None, None, None, None

    def motion(self, s, anchor):
        """Return ``(each, largest, second)``: every sensor's distance from ``anchor`` and the two largest of them.

        Also adds the moves since the last call to every sensor's path length.
        """
        s = np.ascontiguousarray(s, dtype=float)
        each = np.empty(len(s))
        last = s if self.last is None else self.last
        top, second = fused.jitted(motion_pass)(s, last, np.ascontiguousarray(anchor), self.P, each)
        self.last = s.copy()
        return each, float(top), float(second)

    def search(self, s, reach, guess=0):
        """Return the candidate pairs within ``reach`` (:func:`consensus.vectorized.compiled.range_cells.pairs_within`
        up to 3 dimensions, else :func:`consensus.network.proximity.pairs_within`)."""
        if np.shape(s)[1] > 3:
            from consensus.network.proximity import pairs_within
        else:
            from consensus.vectorized.compiled.range_cells import pairs_within
        return pairs_within(s, reach, guess) if np.shape(s)[1] <= 3 else pairs_within(s, reach)

    def __call__(self, s, cand, was, r2, R2, alive, fresh):
        """Return ``(up, changed)``: the rule on the candidates (``was`` updated in place) and those that changed.

        ``fresh``: the candidates are new (a rebuild): every one is decided.
        """
        if fresh or self.due is None or len(self.due) != len(cand):
            self.due = np.full(len(cand), -np.inf)
            self.rows = np.searchsorted(cand[:, 0], np.arange(len(self.P) + 1)).astype(np.int64)
            self.col = cand[:, 1].astype(np.int32)
        if self.alive is not None and not np.array_equal(alive, self.alive):
            self.due[~(alive[cand[:, 0]] & alive[cand[:, 1]])] = -np.inf   # departures: their pairs go down
        self.alive = alive.copy()
        if self.last is None:
            self.motion(s, s)
        if self.changed is None or len(self.changed) < len(cand):
            self.changed = np.empty(len(cand), dtype=np.int64)
        m = fused.jitted(decide_pass)(np.ascontiguousarray(s, dtype=float), self.rows, self.col, was, self.due, self.P,
                                      float(r2), float(R2), float(np.sqrt(r2)), float(np.sqrt(R2)), _ROOM, alive,
                                      self.changed)
        return was, self.changed[:m].copy()


def decide_for(n):
    """Return a :class:`Watch`, or None where the numpy decision runs (the conditions of :func:`~consensus.vectorized.compiled.fused.kernel_for`)."""
    if n < fused.MIN_SENSORS or not fused.enabled():
        return None
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    return Watch(n)
