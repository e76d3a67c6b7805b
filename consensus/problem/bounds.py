"""The frame-theory lower bounds of ||G||^2 (Theorems 1 and 2) and the optimality error."""

import numpy as np

from consensus.problem.checks import finite_array, weights

__all__ = ["irregularity", "lower_bound", "optimality_error"]


def irregularity(c, d: int) -> int:
    """Return the irregularity ``k0`` of the weights ``c`` with respect to ``d`` (Definition 1).

    With ``c`` sorted non-increasing, ``k0`` is the smallest ``k >= 0`` such that
    ``c_{k+1}^2 <= (1 / (d - k)) sum_{i > k} c_i^2``. ``k0 = 0`` means regular.

    Parameters
    ----------
    c : array_like, shape (n,)
        Positive weights ``c_i = 1 / sigma_i``, in any order.
    d : int
        Dimension, ``1 <= d <= n``.

    Examples
    --------
    >>> irregularity([2.0, 1.0, 1.0], 2)   # c^2 = (4, 1, 1)
    1
    >>> irregularity([1.0, 1.0, 1.0], 2)
    0
    """
    c2 = _sorted_squares(c, d)
    for k in range(d):
        # Relative slack absorbs round-off when equality holds (tight frames).
        if c2[k] * (d - k) <= c2[k:].sum() * (1.0 + 1e-12):
            return k
    return d - 1


def lower_bound(c, d: int) -> float:
    """Return the lower bound of ``||G||^2`` (eq. 4 if regular, eq. 6 if irregular).

    ``sum_{i <= k0} c_i^4 + (1 / (d - k0)) (sum_{i > k0} c_i^2)^2`` with ``c`` sorted
    non-increasing.

    Examples
    --------
    >>> float(lower_bound([2.0, 1.0, 1.0], 2))   # c^2 = (4, 1, 1): 16 + 2^2 / 1
    20.0
    """
    k0 = irregularity(c, d)
    c2 = _sorted_squares(c, d)
    return float(np.sum(c2[:k0] ** 2) + c2[k0:].sum() ** 2 / (d - k0))


def optimality_error(G, c) -> float:
    """Return ``||G||^2`` minus its lower bound (zero, up to round-off, at an optimum)."""
    G = finite_array(G, "G", ndim=2, finite=False)
    return float(np.sum(G * G)) - lower_bound(c, G.shape[0])


def _sorted_squares(c, d):
    """Return ``c_i^2`` sorted non-increasing, checking ``c`` (positive) and ``1 <= d <= n``."""
    c = weights(c, "c")
    if not 1 <= int(d) <= len(c):
        raise ValueError(f"d: expected 1 <= d <= n = {len(c)}, got {d}")
    return np.sort(c ** 2)[::-1]
