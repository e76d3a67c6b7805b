"""Every sensor's local terms at once: the arithmetic of :mod:`consensus.local` on arrays.

Each function does, column by column, the floating-point operations of its plain-float
twin in :mod:`consensus.local` (or of the potentials' ``grad_one_floats``) in the same
order, so that sensor ``i``'s row is the twin's result for sensor ``i`` to the last bit
(up to the sign of a zero, which no later operation can turn into a different value).

Shapes: positions ``s`` (n, d), bearings ``g`` (n, d), ranges ``rn`` (n,), matrices
row-major ``(n, d * d)``.
"""

from dataclasses import dataclass

import numpy as np

from consensus.local import MIN_RANGE, PlacementError
from consensus.potentials import Altitude, Ellipse, NoPotential

__all__ = ["BLOCK", "LawArrays", "blocks", "local_bearings", "local_force", "local_grad_E", "local_grad_V_I", "local_move",
           "local_phi", "ordered_sum"]


def ordered_sum(columns):
    """Return ``columns[0] + columns[1] + ...`` added left to right (one array per term)."""
    out = columns[0]
    for column in columns[1:]:
        out = out + column
    return out


def local_bearings(s, p, g=None, rn=None):
    """Return the bearings ``g`` (n, d) and ranges ``rn`` (n,) of :func:`consensus.local.bearing`.

    ``g`` and ``rn`` may pass in arrays to write the results to.

    Raises
    ------
    PlacementError
        If some sensor is within ``MIN_RANGE`` of ``p`` (or not finite), with the message
        the first such sensor gets from :func:`consensus.local.bearing`.
    """
    r = s - p
    rr = r * r
    rn = np.sqrt(ordered_sum([rr[:, a] for a in range(s.shape[1])]), out=rn)
    if not (rn >= MIN_RANGE).all():
        first = float(rn[np.flatnonzero(~(rn >= MIN_RANGE))[0]])
        raise PlacementError(f"a sensor is at the target (range {first:.3g}); its bearing is undefined")
    return np.divide(r, rn[:, None], out=g), rn


def local_phi(g, c2, out=None):
    """Return every ``phi_i = c_i^2 g_i g_i^T`` (n, d * d) as :func:`consensus.local.phi`.

    ``c2`` is ``c * c`` (n,); ``out`` may pass in an (n, d * d) array to write to.
    """
    n, d = g.shape
    outer = g[:, :, None] * g[:, None, :]
    target = None if out is None else out.reshape(n, d, d)
    return np.multiply(c2[:, None, None], outer, out=target).reshape(n, d * d)


def local_grad_V_I(g, rn, kc, G):
    """Return every sensor's force (eq. 11) with its own ``G_i`` as :func:`consensus.local.grad_V_I`.

    Parameters
    ----------
    g, rn : ndarray, shapes (n, d), (n,)
    kc : ndarray, shape (n,)
        ``(4.0 * c) * c``.
    G : ndarray, shape (n, d * d)
        Each sensor's (estimate of) G, row-major.
    """
    n, d = g.shape
    products = G.reshape(n, d, d) * g[:, None, :]
    Gg = ordered_sum([products[:, :, b] for b in range(d)])
    radial = g * Gg
    q = ordered_sum([radial[:, a] for a in range(d)])
    k = kc / rn
    return k[:, None] * (Gg - g * q[:, None])


def local_grad_E(potential, s):
    """Return every sensor's ``grad_one_floats`` of the potential, shape (n, d), or None for no force."""
    if isinstance(potential, NoPotential):
        return None
    if isinstance(potential, Ellipse):
        (c0, c1), (a, b) = potential.center, potential.semi_axes
        e0, e1 = s[:, 0] - c0, s[:, 1] - c1
        eq0, eq1 = e0 * (1.0 / (a * a)), e1 * (1.0 / (b * b))
        res4 = 4.0 * ((e0 * eq0 + e1 * eq1) - 1.0)
        return np.stack([res4 * eq0, res4 * eq1], axis=1)
    if isinstance(potential, Altitude):
        out = np.zeros_like(s)
        out[:, 2] = 2.0 * (s[:, 2] - np.asarray(potential.altitudes, dtype=float))
        return out
    raise ValueError(f"no vectorized force for the potential {type(potential).__name__}")


#: Rows per block of the blocked passes: the temporaries of a block stay in the L2 cache.
BLOCK = 4096


def blocks(n, size=BLOCK):
    """Return the slices ``[0, size), [size, 2 size), ...`` that cover ``range(n)``."""
    return [slice(a, min(a + size, n)) for a in range(0, n, size)] or [slice(0, 0)]


@dataclass(frozen=True)
class LawArrays:
    """The constants of a :class:`~consensus.law.Law` as the per-sensor arithmetic uses them.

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


def local_force(arrays, s, g, rn, G):
    """Return ``k_I grad V_I + k_E grad V_E`` of every sensor, as :meth:`LocalLaw.force`."""
    f = arrays.k_I * local_grad_V_I(g, rn, arrays.kc, G)
    f_E = local_grad_E(arrays.potential, s)
    if f_E is None:
        return f
    if isinstance(arrays.potential, Altitude):
        f[:, 2] = f[:, 2] + arrays.k_E * f_E[:, 2]     # the other terms add k_E * 0.0
        return f
    return f + arrays.k_E * f_E


def local_move(arrays, s, G, bearings=None):
    """Return every sensor's position after one Euler step with its own ``G_i``, shape (n, d).

    The arithmetic is :meth:`consensus.local.LocalLaw.move`'s, row by row. ``bearings``
    may pass in ``local_bearings(s, arrays.p)`` when it is already known.
    """
    g, rn = local_bearings(s, arrays.p) if bearings is None else bearings
    return s - arrays.h * local_force(arrays, s, g, rn, G)
