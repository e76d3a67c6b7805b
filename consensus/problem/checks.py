"""Input checks of the public functions: arrays of the right shape and finite, or a clear ValueError.

Inside the library the math trusts its inputs; these checks sit at the public entry
points so that a caller outside the project gets ``ValueError: s: expected shape (n, 2),
got (3,)`` instead of a broadcasting error or a NaN ten calls later.
"""

import numpy as np

__all__ = ["finite_array", "points", "vector", "weights"]


def finite_array(value, name: str, *, ndim: int | None = None, finite: bool = True) -> np.ndarray:
    """Return ``value`` as a float array; raise ValueError if it has another ndim or (``finite``) is not finite.

    ``finite=False`` is for positions and matrices that a diverging run may legitimately
    carry: NaN then propagates to the measures, and the engines detect the divergence.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers, got {type(value).__name__}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-dimensional array, got shape {arr.shape}")
    if finite and not np.isfinite(arr).all():
        raise ValueError(f"{name}: expected finite numbers, got {arr.ravel()[~np.isfinite(arr.ravel())][0]}")
    return arr


def vector(value, name: str, length: int | None = None) -> np.ndarray:
    """Return a finite 1-D float array (of ``length`` entries when given)."""
    arr = finite_array(value, name, ndim=1)
    if length is not None and len(arr) != length:
        raise ValueError(f"{name}: expected {length} numbers, got {len(arr)}")
    return arr


def points(value, name: str, dim: int | None = None, *, finite: bool = True) -> np.ndarray:
    """Return an (n, d) float array, d = ``dim`` when given, d in (2, 3) otherwise."""
    arr = finite_array(value, name, ndim=2, finite=finite)
    d = arr.shape[1]
    if (dim is not None and d != dim) or (dim is None and d not in (2, 3)):
        want = dim if dim is not None else "2 or 3"
        raise ValueError(f"{name}: expected shape (n, {want}), got {arr.shape}")
    return arr


def weights(value, name: str, n: int | None = None) -> np.ndarray:
    """Return positive finite weights (``c_i = 1 / sigma_i``), ``n`` of them when given."""
    arr = vector(value, name, n)
    if (arr <= 0).any():
        raise ValueError(f"{name}: expected positive numbers, got {arr[arr <= 0][0]}")
    return arr
