"""The spacing filter: one sensor's step limited so that the range graph stays connected and apart.

Applied by every engine right after the law's step ``Δ_i`` of sensor ``i`` in step k, from
``s_i = s_i^k``, ``Δ_i`` and the positions ``s_j = s_j^k`` of its neighbours ``j`` in ``E_k``
(increasing ``j``): nothing else, so a sensor process computes it from what it holds, and
every engine computes it on the same Python floats in the same order (the same bits).
With ``d_ij = ||s_j - s_i||``, ``u_ij = (s_j - s_i) / d_ij``, ``R = radius + hysteresis``:

**keep_connected.** The link ``(i, j)`` is *protected* unless ``i`` sees a witness ``l`` in
``N_i`` with ``d_jl <= radius`` and ``max(d_il, d_jl) < d_ij``: then ``(j, l)`` is in ``E_k``
(within the radius, whatever its past) and ``(i, j)`` is the strictly longest edge of the
triangle ``i, j, l``, so it is in no minimum spanning tree of ``E_k``. Every minimum spanning
tree edge is thus protected by both of its ends; each end keeps ``|Δ| <= (R - d_ij) / 2``, so
``d_ij^{k+1} <= d_ij + |Δ_i| + |Δ_j| <= R``: the edge stays up, the tree stays, ``E_{k+1}`` is
connected.

**safety_distance d_s.** For every neighbour, ``u_ij · Δ_i <= (d_ij - d_s) / 2`` (0 when a pair
already is closer than ``d_s``: it then never gets closer); both ends keep it, so the
component of ``s_j^{k+1} - s_i^{k+1}`` along ``u_ij`` is at least ``d_s``. A pair that is not
linked is farther than ``radius`` (else it would be in ``E_k``), and ``|Δ| <= (radius - d_s) / 2``
keeps it farther than ``d_s``.

**The filter.** First every safety half-space the step leaves, in increasing ``j``, has the
step's excess towards ``j`` taken out (``Δ <- Δ - (u_ij · Δ - b_ij) u_ij``: the motion
across ``u_ij``, sliding past the neighbour, is kept, and ``|Δ|`` never grows); then the
step is scaled by the largest ``t`` in ``[0, 1]`` that meets **every** constraint at once
(``t = min(1, C / |Δ|, b_ij / (u_ij · Δ) for u_ij · Δ > 0)``). The scaling alone proves the
guarantees above (the set of steps that meet them is convex and holds 0); the projection
only keeps more of the motion. Every bound is lowered by ``MARGIN * R`` so the round-off of
the new positions cannot cross a threshold. A step that meets every constraint is not
changed at all (the law's own position, the same bits as without the filter).
"""

import math

from consensus.network.range_links import pair_d2, thresholds

__all__ = ["MARGIN", "Spacing", "filter_step", "protected", "step_scale"]

#: Every bound is lowered by this much, relative to ``radius + hysteresis``.
MARGIN = 1e-9


def protected(s_i, nbrs, radius):
    """Return, per neighbour (in the given order), whether sensor ``i`` protects its link.

    Parameters
    ----------
    s_i : sequence of float
    nbrs : sequence of sequence of float
        The positions of ``i``'s neighbours in ``E_k``, increasing id.
    radius : float

    The comparisons are on the squared distances of :func:`pair_d2` (the link rule's own):
    the witness rule of the module docstring, on the weights every end computes alike.

    Examples
    --------
    >>> protected((0.0, 0.0), [(1.0, 0.0), (0.5, 0.4)], 1.0)
    [False, True]
    """
    r2, _ = thresholds(radius)
    d2 = [pair_d2(s_i, s_j) for s_j in nbrs]
    out = []
    for j, s_j in enumerate(nbrs):
        witness = False
        for l, s_l in enumerate(nbrs):
            if l == j or not d2[l] < d2[j]:
                continue
            d2_jl = pair_d2(s_j, s_l)
            if d2_jl <= r2 and d2_jl < d2[j]:
                witness = True
                break
        out.append(not witness)
    return out


def _constraints(s_i, nbrs, radius, hysteresis, keep_connected, safety_distance):
    """Return ``(cap, halfspaces)``: the bound on ``|Δ|`` (inf if none) and ``(u_ij, b_ij)`` per neighbour."""
    outer = float(radius) + float(hysteresis)
    margin = MARGIN * outer
    cap = math.inf
    if safety_distance is not None:
        cap = max((float(radius) - safety_distance) / 2.0 - margin, 0.0)
    halfspaces = []
    guarded = protected(s_i, nbrs, radius) if keep_connected else [False] * len(nbrs)
    for s_j, guard in zip(nbrs, guarded):
        d = math.sqrt(pair_d2(s_i, s_j))
        if guard:
            cap = min(cap, max((outer - d) / 2.0 - margin, 0.0))
        if safety_distance is not None and d > 0.0:
            u = tuple([(float(b) - float(a)) / d for a, b in zip(s_i, s_j)])
            halfspaces.append((u, max((d - safety_distance) / 2.0 - margin, 0.0)))
    return cap, halfspaces


def _dot(u, v):
    total = 0.0
    for a, b in zip(u, v):
        total = total + a * b
    return total


def step_scale(delta, cap, halfspaces):
    """Return the largest ``t`` in ``[0, 1]`` with ``t |Δ| <= cap`` and ``t u · Δ <= b`` for each ``(u, b)``."""
    t = 1.0
    norm = math.sqrt(_dot(delta, delta))
    if norm > cap:
        t = cap / norm
    for u, b in halfspaces:
        a = _dot(u, delta)
        if a > b:
            t = min(t, b / a)
    return t


def filter_step(s_i, delta, nbrs, radius, hysteresis=0.0, keep_connected=True, safety_distance=None):
    """Return the filtered step of sensor ``i`` (a tuple of d floats; ``delta`` itself if it is kept).

    Parameters
    ----------
    s_i : sequence of float
        The sensor's position at the start of the step.
    delta : sequence of float
        The law's step ``Δ_i``.
    nbrs : sequence of sequence of float
        The positions of its neighbours in ``E_k`` at the start of the step, increasing id.
    radius, hysteresis : float
        ``network.radius`` and ``network.hysteresis``.
    keep_connected : bool
    safety_distance : float or None

    Examples
    --------
    Two sensors 1 apart, ``d_s = 0.5``: each may close at most 0.25 of the gap (less the margin).

    >>> step = filter_step((0.0, 0.0), (0.4, 0.0), [(1.0, 0.0)], 2.0, safety_distance=0.5)
    >>> round(step[0], 6), step[1]
    (0.25, 0.0)
    """
    delta = tuple(float(v) for v in delta)
    cap, halfspaces = _constraints(s_i, nbrs, radius, hysteresis, keep_connected, safety_distance)
    projected = delta
    for u, b in halfspaces:
        a = _dot(u, projected)
        if a > b:
            excess = a - b
            projected = tuple([v - excess * w for v, w in zip(projected, u)])
    t = step_scale(projected, cap, halfspaces)
    if projected is delta and t == 1.0:
        return delta
    return tuple([t * v for v in projected])


class Spacing:
    """The spacing filter of one run: :func:`filter_step` with the run's radius and options.

    Parameters
    ----------
    radius, hysteresis : float
    keep_connected : bool
    safety_distance : float or None
    """

    __slots__ = ("radius", "hysteresis", "keep_connected", "safety_distance")

    def __init__(self, radius, hysteresis=0.0, keep_connected=True, safety_distance=None):
        self.radius, self.hysteresis = float(radius), float(hysteresis)
        self.keep_connected = bool(keep_connected)
        self.safety_distance = None if safety_distance is None else float(safety_distance)

    @property
    def active(self):
        """Return True when the filter can change a step (keep_connected or a safety distance)."""
        return self.keep_connected or self.safety_distance is not None

    def apply(self, i, s_i, moved, nbrs):
        """Return sensor ``i``'s position after its filtered move (``moved`` itself when kept).

        Parameters
        ----------
        i : int
            The sensor (the filter does not depend on it; kept for the engines' hook).
        s_i : sequence of float
            Its position at the start of the step.
        moved : sequence of float
            Its position after the law's move, ``s_i + Δ_i``.
        nbrs : sequence of sequence of float
            Its neighbours' positions at the start of the step, increasing id.
        """
        delta = tuple([b - a for a, b in zip(s_i, moved)])
        step = filter_step(s_i, delta, nbrs, self.radius, self.hysteresis, self.keep_connected,
                           self.safety_distance)
        if step is delta:
            return tuple(moved)
        return tuple([a + v for a, v in zip(s_i, step)])
