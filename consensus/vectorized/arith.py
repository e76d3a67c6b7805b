"""Every sensor's local terms at once: the arithmetic of :mod:`consensus.problem.local` on arrays.

Each function does, component by component, the floating-point operations of its
plain-float twin in :mod:`consensus.problem.local` (or of the potentials' ``grad_one_floats``)
in the same order, so that sensor ``i``'s row is the twin's result for sensor ``i`` to
the last bit (up to the sign of a zero, which no later operation can turn into a
different value). Every operation runs over one component of all the sensors given (a
long inner loop; numpy is slow on rows of 2 or 3 numbers broadcast against columns).

Shapes: positions ``s`` and bearings ``g`` are component-major, (d, n) (pass ``s.T`` for
an (n, d) array: any strides will do), ranges ``rn`` (n,). Matrices are rows of entries,
(n, k): ``index[a][b]`` is the column of entry (a, b) (row-major d * d by default, or the
upper triangle of a symmetric matrix).
"""

from dataclasses import dataclass

import numpy as np

from consensus.problem.local import MIN_RANGE, at_target
from consensus.problem.potentials import Altitude, Ellipse, NoPotential

__all__ = ["BLOCK", "LawArrays", "Scratch", "blocks", "full_index", "local_bearings", "local_grad_E", "local_move",
           "local_phi", "ordered_sum"]

#: Rows per block of the blocked passes: the temporaries of a block stay in the cache.
BLOCK = 16384


def blocks(n, size=None):
    """Return the slices ``[0, size), [size, 2 size), ...`` (default :data:`BLOCK`) that cover ``range(n)``."""
    size = BLOCK if size is None else size
    return [slice(a, min(a + size, n)) for a in range(0, n, size)] or [slice(0, 0)]


def full_index(d):
    """Return the columns of row-major d x d matrices: ``index[a][b] = a d + b``."""
    return [[a * d + b for b in range(d)] for a in range(d)]


class Scratch:
    """Preallocated rows of scratch space, handed out in turn (fresh big arrays cost page faults).

    ``Scratch(count, size)(n)`` returns the next free row's first n entries; :meth:`reset`
    makes every row free again. ``None`` in its place means: allocate.
    """

    def __init__(self, count, size):
        self.rows, self.next = np.empty((count, size)), 0

    def __call__(self, n):
        row = self.rows[self.next, :n]
        self.next += 1
        return row

    def reset(self):
        """Make every row free again."""
        self.next = 0
        return self


def _take(scratch, n):
    return np.empty(n) if scratch is None else scratch(n)


def ordered_sum(terms):
    """Return ``terms[0] + terms[1] + ...`` added left to right."""
    out = terms[0]
    for term in terms[1:]:
        out = out + term
    return out


def local_bearings(s, p, g=None, rn=None, scratch=None):
    """Return the bearings ``g`` (d, n) and ranges ``rn`` (n,) of :func:`consensus.problem.local.bearing`.

    ``s`` is (d, n); ``g`` and ``rn`` may pass in arrays to write the results to, and
    ``scratch`` a :class:`Scratch` for the temporaries.

    Raises
    ------
    consensus.problem.local.PlacementError
        If some sensor is within ``MIN_RANGE`` of ``p`` (or not finite), with the message
        the first such sensor gets from :func:`consensus.problem.local.bearing`.
    """
    d, n = s.shape
    r = [np.subtract(s[a], p[a], out=_take(scratch, n)) for a in range(d)]
    total, term = np.multiply(r[0], r[0], out=_take(scratch, n)), _take(scratch, n)
    for a in range(1, d):
        np.add(total, np.multiply(r[a], r[a], out=term), out=total)
    rn = np.sqrt(total, out=rn)
    if not rn.min(initial=np.inf) >= MIN_RANGE:          # one pass; a NaN fails too
        first = float(rn[np.flatnonzero(~(rn >= MIN_RANGE))[0]])
        raise at_target(first)
    g = np.empty((d, n)) if g is None else g
    for a in range(d):
        np.divide(r[a], rn, out=g[a])
    return g, rn


def local_phi(g, c2, pairs=None, out=None, unit_c=False):
    """Return every ``phi_i = c_i^2 g_i g_i^T`` (n, k) as :func:`consensus.problem.local.phi`: ``c2 (g_a g_b)``.

    ``g`` is (d, n); ``pairs`` lists the entries (a, b) to compute, one column each
    (default: all d * d, row-major; ``g_a g_b`` and ``g_b g_a`` are the same bits). With
    ``unit_c`` (every ``c2`` exactly 1.0) the product with ``c2`` is skipped: it would
    change no bit.
    """
    d, n = g.shape
    pairs = [(a, b) for a in range(d) for b in range(d)] if pairs is None else pairs
    out = np.empty((n, len(pairs))) if out is None else out
    for j, (a, b) in enumerate(pairs):
        column = np.multiply(g[a], g[b], out=out[:, j])
        if not unit_c:
            np.multiply(c2, column, out=column)
    return out


def local_grad_E(potential, s):
    """Return every sensor's ``grad_one_floats`` of the potential as {axis: (n,) array}; {} for none.

    ``s`` is (d, n). Axes missing from the result have the force 0.0 (adding
    ``k_E * 0.0`` changes no bit).
    """
    if isinstance(potential, NoPotential):
        return {}
    if isinstance(potential, Ellipse):
        (c0, c1), (a, b) = potential.center, potential.semi_axes
        e0, e1 = s[0] - c0, s[1] - c1
        eq0, eq1 = e0 * (1.0 / (a * a)), e1 * (1.0 / (b * b))
        res4 = 4.0 * ((e0 * eq0 + e1 * eq1) - 1.0)
        return {0: res4 * eq0, 1: res4 * eq1}
    if isinstance(potential, Altitude):
        return {2: 2.0 * (s[2] - np.asarray(potential.altitudes, dtype=float))}
    raise ValueError(f"no vectorized force for the potential {type(potential).__name__}")


@dataclass(frozen=True)
class LawArrays:
    """The constants of a :class:`~consensus.problem.law.Law` as the per-sensor arithmetic uses them.

    Build it with :meth:`of`; ``p`` is the target the bearings are taken about;
    :meth:`rows` gives the same constants for a block of sensors.
    """

    p: np.ndarray
    c2: np.ndarray
    kc: np.ndarray
    h: float
    k_I: float
    k_E: float
    potential: object

    @classmethod
    def of(cls, law, p=None):
        """Return the arrays of ``law`` (about ``p`` if given, else ``law.p``)."""
        c = np.asarray(law.c, dtype=float)
        target = np.asarray(law.p if p is None else p, dtype=float)
        potential = law.potential
        if isinstance(potential, Altitude):   # the altitudes as an array, converted once
            potential = Altitude(np.asarray(potential.altitudes, dtype=float))
        return cls(target, c * c, (4.0 * c) * c, float(law.h), float(law.k_I), float(law.k_E),
                   potential)

    def rows(self, index):
        """Return the constants of the sensors ``index`` (a slice or an index array)."""
        potential = self.potential
        if isinstance(potential, Altitude):
            potential = Altitude(np.asarray(potential.altitudes, dtype=float)[index])
        return LawArrays(self.p, self.c2[index], self.kc[index], self.h, self.k_I, self.k_E, potential)

    def about(self, p):
        """Return the same constants with the bearings taken about ``p``."""
        return LawArrays(np.asarray(p, dtype=float), self.c2, self.kc, self.h, self.k_I, self.k_E,
                         self.potential)


def local_move(arrays, s, G, bearings=None, index=None, out=None, scratch=None):
    """Return every sensor's position after one Euler step with its own ``G_i``, shape (d, n).

    The arithmetic of :meth:`consensus.problem.local.LocalLaw.move` (force of
    :func:`consensus.problem.local.grad_V_I_floats`, then ``k_I f_I + k_E f_E`` and ``s - h f``):
    ``Gg_a = sum_b G_ab g_b``, ``q = sum_a g_a Gg_a``, ``f_a = (4 c^2 / ||r||) (Gg_a - g_a q)``.
    ``s`` is (d, n); ``G`` (n, k) holds each sensor's (estimate of) G as columns ``index``
    (default row-major d * d); ``bearings`` may pass in ``local_bearings(s, arrays.p)``,
    ``scratch`` a :class:`Scratch` for the temporaries. A gain of exactly 1.0 is not
    multiplied (no bit would change).
    """
    d, n = s.shape
    g, rn = local_bearings(s, arrays.p) if bearings is None else bearings
    index = full_index(d) if index is None else index
    Gg, term = [], _take(scratch, n)
    for a in range(d):
        acc = np.multiply(G[:, index[a][0]], g[0], out=_take(scratch, n))
        for b in range(1, d):
            np.add(acc, np.multiply(G[:, index[a][b]], g[b], out=term), out=acc)
        Gg.append(acc)
    q = np.multiply(g[0], Gg[0], out=_take(scratch, n))
    for a in range(1, d):
        np.add(q, np.multiply(g[a], Gg[a], out=term), out=q)
    k = np.divide(arrays.kc, rn, out=term)
    f_E = local_grad_E(arrays.potential, s)
    out, q_a = (np.empty((d, n)) if out is None else out), _take(scratch, n)
    for a in range(d):
        f = np.multiply(k, np.subtract(Gg[a], np.multiply(g[a], q, out=q_a), out=Gg[a]), out=Gg[a])
        if arrays.k_I != 1.0:
            np.multiply(arrays.k_I, f, out=f)
        if a in f_E:
            np.add(f, arrays.k_E * f_E[a], out=f)
        np.subtract(s[a], np.multiply(arrays.h, f, out=f), out=out[a])
    return out
