"""Bearings, the Fisher information G, the inter-sensor potential V_I and its gradient.

Notation of the paper: target estimate ``p``, sensor positions ``s_i``,
``r_i = s_i - p``, bearings ``g_i = r_i / ||r_i||``, weights ``c_i = 1 / sigma_i``,
``G = sum_i c_i^2 g_i g_i^T`` and ``V_I = ||G||_F^2``.
"""

import numpy as np

from consensus.problem import local
from consensus.problem.checks import finite_array, points, vector, weights
from consensus.problem.local import MIN_RANGE, PlacementError

__all__ = [
    "MIN_RANGE",
    "PlacementError",
    "V_I",
    "bearings",
    "fisher_G",
    "grad_V_I",
    "grad_V_I_one",
    "local_term",
    "pairwise_angles",
    "relative_positions",
]

def relative_positions(s, p) -> tuple[np.ndarray, np.ndarray]:
    """Return ``r = s - p`` and the ranges ``||r_i||``, refusing a sensor on the target.

    Parameters
    ----------
    s : ndarray, shape (n, d)
        Sensor positions.
    p : ndarray, shape (d,)
        Target position (estimate).

    Returns
    -------
    r : ndarray, shape (n, d)
    ranges : ndarray, shape (n,)

    Raises
    ------
    PlacementError
        If some sensor is within ``MIN_RANGE`` of the target.
    ValueError
        If ``s`` is not (n, d) or ``p`` not (d,), or either is not finite.
    """
    s = points(s, "s", finite=False)
    r = s - vector(p, "p", s.shape[1])
    ranges = np.linalg.norm(r, axis=-1)
    close = np.flatnonzero(np.atleast_1d(ranges) < MIN_RANGE)
    if close.size:
        raise PlacementError(
            f"sensor {int(close[0])} is at the target (range {float(np.atleast_1d(ranges)[close[0]]):.3g}); "
            "its bearing is undefined"
        )
    return r, ranges


def bearings(s, p) -> np.ndarray:
    """Return the unit bearings ``g_i = r_i / ||r_i||``, shape (n, d)."""
    r, ranges = relative_positions(s, p)
    return r / ranges[..., None]


def fisher_G(g, c) -> np.ndarray:
    """Return ``G = sum_i c_i^2 g_i g_i^T``, shape (d, d).

    Parameters
    ----------
    g : ndarray, shape (n, d)
        Unit bearings.
    c : ndarray, shape (n,)
        Weights ``c_i = 1 / sigma_i``.

    Examples
    --------
    >>> import numpy as np
    >>> fisher_G(np.eye(2), np.ones(2))
    array([[1., 0.],
           [0., 1.]])
    """
    g = points(g, "g", finite=False)
    c2 = weights(c, "c", len(g)) ** 2
    return (g * c2[:, None]).T @ g


def local_term(s_i, p, c_i: float) -> np.ndarray:
    """Return one sensor's term ``phi_i = c_i^2 g_i g_i^T`` of G, shape (d, d).

    The arithmetic is :func:`consensus.problem.local.phi`'s (the agent loop's), bit for bit.
    """
    s_i = _floats(s_i)
    d = len(s_i)
    return np.array(local.phi(s_i, _floats(p), float(c_i))).reshape(d, d)


def _floats(v):
    return np.asarray(v, dtype=float).ravel().tolist()


def V_I(G) -> float:
    """Return the inter-sensor potential ``||G||_F^2``."""
    G = finite_array(G, "G", ndim=2, finite=False)
    return float(np.sum(G * G))


def grad_V_I_one(s_i, p, c_i: float, G) -> np.ndarray:
    """Return one sensor's inter-sensor force (eq. 11) for a given (estimate of) G.

    The arithmetic is :func:`consensus.problem.local.grad_V_I_floats`'s (the agent loop's), bit for bit:
    ``grad_{s_i} V_I = (4 c_i^2 / ||r_i||) (I - g_i g_i^T) G g_i``.

    Parameters
    ----------
    s_i : ndarray, shape (d,)
    p : ndarray, shape (d,)
    c_i : float
    G : ndarray, shape (d, d)
        The true G (all-to-all) or the sensor's own estimate ``G_hat_i``.

    Returns
    -------
    ndarray, shape (d,)
    """
    return np.array(local.grad_V_I_floats(_floats(s_i), _floats(p), float(c_i), _floats(G)))


def grad_V_I(s, p, c, G=None) -> np.ndarray:
    """Return the inter-sensor forces of all sensors (eq. 11), shape (n, d).

    Parameters
    ----------
    s : ndarray, shape (n, d)
    p : ndarray, shape (d,)
    c : ndarray, shape (n,)
    G : ndarray, shape (d, d), optional
        Defaults to the true G of the placement (all-to-all communication).
    """
    r, ranges = relative_positions(s, p)
    g = r / ranges[:, None]
    c = weights(c, "c", len(g))
    if G is None:
        G = fisher_G(g, c)
    Gg = g @ finite_array(G, "G", ndim=2, finite=False).T
    radial = np.sum(g * Gg, axis=1)
    return (4.0 * c * c / ranges)[:, None] * (Gg - g * radial[:, None])


def pairwise_angles(s, p) -> np.ndarray:
    """Return the angles at the target between every pair of sensors, in degrees.

    Pairs ``(i, j)`` with ``i < j`` in row-major order: (0,1), (0,2), ..., (1,2), ...

    Returns
    -------
    ndarray, shape (n (n - 1) / 2,)
    """
    g = bearings(s, p)
    n = len(g)
    i, j = np.triu_indices(n, k=1)
    cos = np.clip(np.sum(g[i] * g[j], axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))
