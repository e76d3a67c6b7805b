"""One sensor's terms of the law on plain Python floats: the agent loop's arithmetic.

A sensor process works on d = 2 or 3 numbers at a time, where numpy's per-call
overhead is most of the cost. Here positions are sequences of d floats and matrices
row-major sequences of d * d floats; every function returns a tuple. The array
functions :func:`consensus.problem.placement.local_term`, :func:`~consensus.problem.placement.grad_V_I_one`
and :meth:`consensus.problem.law.Law.force_one` are thin wrappers of these, so the reference
engine, the agents and every other caller compute the same bits.

Notation of the paper: ``r_i = s_i - p``, ``g_i = r_i / ||r_i||``,
``phi_i = c_i^2 g_i g_i^T`` and ``grad_{s_i} V_I = (4 c_i^2 / ||r_i||) (I - g_i g_i^T) G g_i``.
"""

import math

__all__ = ["MIN_RANGE", "LocalLaw", "PlacementError", "at_target", "bearing", "first_round_floats",
           "first_round_stacked_floats", "grad_V_I_bearing", "grad_V_I_floats", "mix_floats", "phi"]

#: A sensor closer than this to the target has no defined bearing.
MIN_RANGE = 1e-9


class PlacementError(ValueError):
    """A placement for which the bearings are undefined (a sensor on the target)."""


def at_target(rn):
    """Return the :class:`PlacementError` of a sensor at range ``rn`` from the target (to raise)."""
    return PlacementError(f"a sensor is at the target (range {rn:.3g}); its bearing is undefined")


def bearing(s_i, p):
    """Return sensor ``i``'s bearing ``g_i`` (tuple of d floats) and range ``||r_i||``.

    Raises
    ------
    PlacementError
        If the sensor is within :data:`MIN_RANGE` of the target (or not finite).
    """
    if len(s_i) == 3:
        r0, r1, r2 = s_i[0] - p[0], s_i[1] - p[1], s_i[2] - p[2]
        rn = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        g = None if not rn >= MIN_RANGE else (r0 / rn, r1 / rn, r2 / rn)
    else:
        r = [a - b for a, b in zip(s_i, p)]
        rn = math.sqrt(sum(v * v for v in r))
        g = None if not rn >= MIN_RANGE else tuple(v / rn for v in r)
    if g is None:
        raise at_target(rn)
    return g, rn


def phi(s_i, p, c_i):
    """Return the local term ``c_i^2 g_i g_i^T``, row-major, d * d floats."""
    g, _ = bearing(s_i, p)
    c2 = c_i * c_i
    return tuple([c2 * (a * b) for a in g for b in g])


def grad_V_I_floats(s_i, p, c_i, G):
    """Return sensor ``i``'s inter-sensor force (eq. 11) for ``G`` (row-major), d floats.

    ``G`` is the true G (all-to-all) or the sensor's own estimate ``G_hat_i``.
    """
    return grad_V_I_bearing(*bearing(s_i, p), c_i, G)


def grad_V_I_bearing(g, rn, c_i, G):
    """Return :func:`grad_V_I_floats` from the sensor's bearing ``g`` and range ``rn`` (d floats)."""
    k = 4.0 * c_i * c_i / rn
    if len(g) == 3:
        g0, g1, g2 = g
        a0 = G[0] * g0 + G[1] * g1 + G[2] * g2
        a1 = G[3] * g0 + G[4] * g1 + G[5] * g2
        a2 = G[6] * g0 + G[7] * g1 + G[8] * g2
        q = g0 * a0 + g1 * a1 + g2 * a2
        return (k * (a0 - g0 * q), k * (a1 - g1 * q), k * (a2 - g2 * q))
    d = len(g)
    Gg = [sum(G[a * d + b] * g[b] for b in range(d)) for a in range(d)]
    q = sum(u * v for u, v in zip(g, Gg))
    return tuple(k * (u - v * q) for u, v in zip(Gg, g))


def mix_floats(x_i, w_ii, weighted):
    """Return ``w_ii x_i + sum_j w_ij x_j`` elementwise, the terms added in the given order.

    Parameters
    ----------
    x_i : sequence of float
    w_ii : float
    weighted : iterable of (float, sequence of float)
        ``(w_ij, x_j)`` for each neighbour, in increasing id order.

    Each element is computed by the same floating-point operations, in the same order,
    as :func:`consensus.estimators.dac.mix` on arrays, so both give the same bits.
    """
    out = [w_ii * v for v in x_i]
    for w_ij, x_j in weighted:
        out = [o + w_ij * v for o, v in zip(out, x_j)]
    return out


def first_round_floats(x_i, w_ii, weighted, phi_new, phi_old):
    """Return ``mix_floats(...) + phi_new - phi_old`` (a list): the round that follows a move.

    Two neighbours (a cycle) take one fused comprehension with the same operations in
    the same order, ``(((w_ii x_i + w_1 x_1) + w_2 x_2) + phi_new) - phi_old``: the same bits.
    """
    weighted = list(weighted)
    if len(weighted) == 2:
        (w1, x1), (w2, x2) = weighted
        return [w_ii * v + w1 * a + w2 * b + p - q for v, a, b, p, q in zip(x_i, x1, x2, phi_new, phi_old)]
    return [m + a - b for m, a, b in zip(mix_floats(x_i, w_ii, weighted), phi_new, phi_old)]


def first_round_stacked_floats(x_i, w_ii, weighted, phi_new, phi_old):
    """Return the round after a move on a stacked state ``[x_G | x_info]`` (a list).

    Every element is mixed; only the first ``len(phi_new)`` (the G block) also get
    ``phi_new - phi_old``: the rest (the information block of consensus tracking, injected
    when the sensor measured) is a plain :func:`mix_floats` round. The twin of
    :func:`consensus.tracking.info_rounds.first_round_stacked`.
    """
    m = mix_floats(x_i, w_ii, weighted)
    g = len(phi_new)
    return [v + a - b for v, a, b in zip(m[:g], phi_new, phi_old)] + m[g:]


class LocalLaw:
    """Sensor ``i``'s view of a :class:`~consensus.problem.law.Law`: its force, its move and its phi.

    Parameters
    ----------
    law : consensus.problem.law.Law
    i : int
    """

    __slots__ = ("i", "p", "c_i", "h", "k_I", "k_E", "_grad_E", "_seen")

    def __init__(self, law, i):
        self.i = i
        self.p = tuple(float(v) for v in law.p)
        self.c_i = float(law.c[i])
        self.h, self.k_I, self.k_E = float(law.h), float(law.k_I), float(law.k_E)
        self._grad_E = law.potential.grad_one_floats
        #: The last position (a tuple) whose bearing was taken, with its bearing and range:
        #: the agent loop asks for phi_i at its new position, then moves from there.
        self._seen = None

    def bearing(self, s_i):
        """Return :func:`bearing` of ``s_i``: ``(g_i, ||r_i||)`` (kept for the last tuple asked for)."""
        seen = self._seen
        if seen is not None and seen[0] is s_i:
            return seen[1]
        found = bearing(s_i, self.p)
        if type(s_i) is tuple:
            self._seen = (s_i, found)
        return found

    def force(self, s_i, G):
        """Return ``k_I grad V_I + k_E grad V_E`` of this sensor at ``s_i`` with ``G``, d floats."""
        f_I = grad_V_I_bearing(*self.bearing(s_i), self.c_i, G)
        f_E = self._grad_E(self.i, s_i)
        k_I, k_E = self.k_I, self.k_E
        if len(f_I) == 3:
            (a0, a1, a2), (b0, b1, b2) = f_I, f_E
            return (k_I * a0 + k_E * b0, k_I * a1 + k_E * b1, k_I * a2 + k_E * b2)
        return tuple([k_I * a + k_E * b for a, b in zip(f_I, f_E)])

    def move(self, s_i, G_hat_i):
        """Return the position after one Euler step with the estimate ``G_hat_i``, d floats."""
        h = self.h
        if len(s_i) == 3:
            f0, f1, f2 = self.force(s_i, G_hat_i)
            return (s_i[0] - h * f0, s_i[1] - h * f1, s_i[2] - h * f2)
        return tuple([a - h * b for a, b in zip(s_i, self.force(s_i, G_hat_i))])

    def phi(self, s_i):
        """Return the local term at ``s_i``, d * d floats (:func:`phi`'s operations)."""
        g, _ = self.bearing(s_i)
        c2 = self.c_i * self.c_i
        return tuple([c2 * (a * b) for a in g for b in g])
