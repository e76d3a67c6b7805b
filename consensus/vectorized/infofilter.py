"""Every sensor's extended information filter at once: :mod:`consensus.tracking.infofilter` on stacks.

Each function does what its per-sensor twin does, for a stack of sensors, with the same
numpy operations on the same numbers: the same elementwise formulas, ``np.linalg.inv`` /
``cholesky`` on a stack of d x d matrices (LAPACK runs matrix by matrix, as for one),
matrix products as stacked ``matmul`` of (d, d) by (d, 1) (the bits of ``A @ v``) and
dot products as ``np.vecdot`` (the bits of ``a @ b``), so row ``i`` is the twin's result
for sensor ``i``, bit for bit (tested).
"""

import numpy as np

from consensus.problem.local import MIN_RANGE, PlacementError
from consensus.tracking.process import predict_covariance, predict_state
from consensus.tracking.weighted import SQUARED_KINDS, fuse, squared_contribution_i

__all__ = ["contribute_all", "contributions", "fuse_all", "fuse_kind_all", "measure_ranges", "predict_all"]


def predict_all(x: np.ndarray, P: np.ndarray, *, dt: float, q: float, model: str = "random_walk"):
    """Return every prior ``(x_i, P_i)`` of :func:`consensus.tracking.infofilter.predict_i`, shapes (n, D), (n, D, D)
    (random walk: ``x_i`` and ``P_i + (q dt) I``)."""
    return predict_state(x, dt, model), predict_covariance(P, dt, q, model)


def measure_ranges(p: np.ndarray, s: np.ndarray, sigmas: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Return every ``||p - s_i|| + sigma_i z_i`` (:func:`consensus.tracking.ranging.measure_range`), shape (n,)."""
    diff = np.asarray(p, dtype=float) - s
    return np.sqrt(np.vecdot(diff, diff)) + sigmas * z


def contributions(x: np.ndarray, s: np.ndarray, m: np.ndarray, sigmas: np.ndarray) -> np.ndarray:
    """Return every ``[U_i | y_i]`` of :func:`consensus.tracking.infofilter.contribution_i`, shape (n, d*d + d).

    ``x`` (n, d) the priors (linearisation points), ``s`` (n, d) where each measured,
    ``m`` (n,) the ranges, ``sigmas`` (n,).

    Raises
    ------
    consensus.problem.placement.PlacementError
        If an estimate sits on its sensor (the message of the first such sensor's twin).
    """
    n, D = x.shape
    d = s.shape[1]
    x = x[:, :d]
    r = s - x
    rn = np.linalg.norm(r, axis=-1)
    close = np.flatnonzero(rn < MIN_RANGE)
    if close.size:
        raise PlacementError(f"sensor 0 is at the target (range {float(rn[close[0]]):.3g}); "
                             "its bearing is undefined")
    H = -r / rn[:, None]
    inv_R = 1.0 / (sigmas * sigmas)
    U = (H[:, :, None] * H[:, None, :]) * inv_R[:, None, None]
    y = H * ((m - np.linalg.norm(x - s, axis=-1) + np.vecdot(H, x)) * inv_R)[:, None]
    if D != d:
        H, y = np.concatenate([H, np.zeros((n, D - d))], axis=1), np.concatenate([y, np.zeros((n, D - d))], axis=1)
        U = (H[:, :, None] * H[:, None, :]) * inv_R[:, None, None]
    return np.concatenate([U.reshape(n, D * D), y], axis=1)


def _apply(A, v):
    """Return every ``A_i @ v_i`` with the bits of the 2-D by 1-D product."""
    return np.matmul(A, v[:, :, None])[:, :, 0]


def fuse_all(x: np.ndarray, P: np.ndarray, info: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Return every posterior ``(x, P)`` of :func:`consensus.tracking.infofilter.fuse_i`, shapes (n, d), (n, d, d).

    Raises
    ------
    numpy.linalg.LinAlgError
        If some ``P_i^-1 + weight U_bar_i`` is not positive definite (the twin's message).
    """
    n, d = x.shape
    U, y = info[:, :d * d].reshape(n, d, d), info[:, d * d:]
    omega = np.linalg.inv(P)
    omega = 0.5 * (omega + np.swapaxes(omega, 1, 2))
    post = omega + weight * U
    try:
        L = np.linalg.cholesky(post)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(f"the fused information P^-1 + {weight:g} U_bar is not positive "
                                    "definite") from None
    L_inv = np.linalg.inv(L)
    P_new = np.swapaxes(L_inv, 1, 2) @ L_inv
    P_new = 0.5 * (P_new + np.swapaxes(P_new, 1, 2))
    return _apply(P_new, _apply(omega, x) + weight * y), P_new


def _information(x, P):
    omega = np.linalg.inv(P)
    omega = 0.5 * (omega + np.swapaxes(omega, 1, 2))
    return omega, _apply(omega, x)


def contribute_all(kind: str, x: np.ndarray, P: np.ndarray, c: np.ndarray, n: int, s=None, m=None,
                   sigmas=None) -> np.ndarray:
    """Return every vector of :func:`consensus.tracking.weighted.contribute` for ``kind``, shape (rows, block).

    "squared_ranges" and "common_point" (``s``, ``m``, ``sigmas``: where each measured from, its range,
    its sigma) run the per-sensor function row by row (its bits).
    """
    if kind == "measurements":
        return c
    if kind in SQUARED_KINDS:
        return np.array([squared_contribution_i(x[r], P[r], s[r], m[r], sigmas[r], n) for r in range(len(x))])
    rows, d = x.shape
    omega, q = _information(x, P)
    if kind == "hybrid":
        return np.concatenate([omega.reshape(rows, d * d), q, c], axis=1)
    return np.concatenate([omega.reshape(rows, d * d) / n + c[:, :d * d], q / n + c[:, d * d:]], axis=1)


def fuse_kind_all(kind: str, x: np.ndarray, P: np.ndarray, info: np.ndarray, n: int):
    """Return every posterior of :func:`consensus.tracking.weighted.fuse` for ``kind``, shapes (rows, d), (rows, d, d).

    Raises
    ------
    numpy.linalg.LinAlgError
        If a fused information is not positive definite (the twin's message).
    """
    if kind == "measurements":
        return fuse_all(x, P, info, n)
    if kind in SQUARED_KINDS:  # the per-sensor fusion row by row (its bits)
        out = [fuse(kind, x[r], P[r], info[r], n) for r in range(len(x))]
        return np.array([o[0] for o in out]).reshape(x.shape), np.array([o[1] for o in out]).reshape(P.shape)
    rows, d = x.shape
    k = d * d + d
    if kind == "hybrid":
        post = info[:, :d * d].reshape(rows, d, d) + n * info[:, k:k + d * d].reshape(rows, d, d)
        b, what = info[:, d * d:k] + n * info[:, k + d * d:], f"Omega_bar + {n:g} U_bar"
    else:
        post, b, what = n * info[:, :d * d].reshape(rows, d, d), n * info[:, d * d:k], f"{n:g} V_bar"
    post = 0.5 * (post + np.swapaxes(post, 1, 2))
    try:
        L = np.linalg.cholesky(post)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(f"the fused information {what} is not positive definite") from None
    L_inv = np.linalg.inv(L)
    P_new = np.swapaxes(L_inv, 1, 2) @ L_inv
    P_new = 0.5 * (P_new + np.swapaxes(P_new, 1, 2))
    return _apply(P_new, b), P_new
