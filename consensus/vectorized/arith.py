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

__all__ = ["LawArrays", "local_bearings", "local_force", "local_grad_E", "local_grad_V_I", "local_move",
           "local_phi", "ordered_sum"]


def ordered_sum(columns):
    """Return ``columns[0] + columns[1] + ...`` added left to right (one array per term)."""
    out = columns[0]
    for column in columns[1:]:
        out = out + column
    return out


def local_bearings(s, p):
    """Return the bearings ``g`` (n, d) and ranges ``rn`` (n,) of :func:`consensus.local.bearing`.

    Raises
    ------
    PlacementError
        If some sensor is within ``MIN_RANGE`` of ``p`` (or not finite), with the message
        the first such sensor gets from :func:`consensus.local.bearing`.
    """
    r = [s[:, a] - p[a] for a in range(s.shape[1])]
    rn = np.sqrt(ordered_sum([v * v for v in r]))
    bad = ~(rn >= MIN_RANGE)
    if bad.any():
        first = float(rn[np.flatnonzero(bad)[0]])
        raise PlacementError(f"a sensor is at the target (range {first:.3g}); its bearing is undefined")
    g = np.empty_like(s)
    for a, v in enumerate(r):
        g[:, a] = v / rn
    return g, rn


def local_phi(g, c2):
    """Return every ``phi_i = c_i^2 g_i g_i^T`` (n, d * d) as :func:`consensus.local.phi`.

    ``c2`` is ``c * c`` (n,). The products ``g_a g_b`` and ``g_b g_a`` are the same bits.
    """
    n, d = g.shape
    out = np.empty((n, d * d))
    for a in range(d):
        for b in range(a, d):
            out[:, a * d + b] = c2 * (g[:, a] * g[:, b])
            if b != a:
                out[:, b * d + a] = out[:, a * d + b]
    return out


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


@dataclass(frozen=True)
class LawArrays:
    """The constants of a :class:`~consensus.law.Law` as the per-sensor arithmetic uses them.

    Build it with :meth:`of`; ``p`` is the target the bearings are taken about.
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
        return cls(target, c * c, (4.0 * c) * c, float(law.h), float(law.k_I), float(law.k_E),
                   law.potential)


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


def local_move(arrays, s, G):
    """Return every sensor's position after one Euler step with its own ``G_i``, shape (n, d).

    The arithmetic is :meth:`consensus.local.LocalLaw.move`'s, row by row.
    """
    g, rn = local_bearings(s, arrays.p)
    return s - arrays.h * local_force(arrays, s, g, rn, G)
