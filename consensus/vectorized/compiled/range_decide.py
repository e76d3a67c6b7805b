"""The range rule on the Verlet list's candidates in one compiled loop (optional: Numba).

:class:`consensus.network.verlet.VerletLinks` decides the links of a step on its candidate
pairs; :func:`decide` does it in one pass, each distance computed as
:func:`consensus.network.range_links.pairs_d2` does (``((0 + dx dx) + dy dy) + dz dz``,
no ``fastmath``), so the links are ``range_pairs``' to the bit.
"""

import numpy as np

from consensus.vectorized.compiled import fused

__all__ = ["decide", "decide_for"]


def decide_pass(s, cand, was, r2, R2, alive, anchor_d, inside, beyond, moved, up, changed):
    """Decide the rule on every candidate (``pairs_d2``'s arithmetic); return (changed count, links up).

    ``moved[i]`` is how far sensor i is from where it was at the rebuild: a pair whose
    distance then, ``anchor_d``, is below ``inside - moved[i] - moved[j]`` is within the
    radius now, one above ``beyond + moved[i] + moved[j]`` beyond radius + hysteresis:
    neither needs its distance.
    """
    d = s.shape[1]
    m = 0
    count = 0
    for c in range(len(cand)):
        i, j = cand[c, 0], cand[c, 1]
        both = moved[i] + moved[j]
        if anchor_d[c] + both < inside:
            u = alive[i] and alive[j]
        elif anchor_d[c] - both > beyond:
            u = False
        else:
            total = 0.0
            for a in range(d):
                dx = s[i, a] - s[j, a]
                total = total + dx * dx
            u = (total <= r2 or (was[c] and total <= R2)) and alive[i] and alive[j]
        up[c] = u
        if u:
            count += 1
        if u != was[c]:
            changed[m] = c
            m += 1
    return m, count


def decide(s, cand, was, r2, R2, alive, anchor_d, moved):
    """Return ``(up, changed, links up)`` of the range rule on the candidates (see :class:`~consensus.network.verlet.VerletLinks`).

    The shortcuts of :func:`decide_pass` are taken with a relative ``1e-6`` to spare (far
    above the round-off of a distance), so every decision is that of the distance itself.
    """
    up = np.empty(len(cand), dtype=bool)
    changed = np.empty(len(cand), dtype=np.int64)
    inside, beyond = np.sqrt(r2) * (1.0 - 1e-6), np.sqrt(R2) * (1.0 + 1e-6)
    m, count = fused.jitted(decide_pass)(np.ascontiguousarray(s), cand, was, float(r2), float(R2), alive, anchor_d,
                                         float(inside), float(beyond), np.asarray(moved, dtype=float) * (1.0 + 1e-6),
                                         up, changed)
    return up, changed[:m], int(count)


def decide_for(n):
    """Return :func:`decide`, or None where the numpy decision runs (the conditions of :func:`~consensus.vectorized.compiled.fused.kernel_for`)."""
    if n < fused.MIN_SENSORS or not fused.enabled():
        return None
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    return decide
