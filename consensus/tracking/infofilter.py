"""One sensor's extended information filter for consensus fusion: predict, contribute, fuse.

Every sensor ``i`` keeps its own estimate ``(x_i, P_i)`` of the target. The filter is the
Kalman filter with embedded (dynamic average) consensus filters of Olfati-Saber,
"Distributed Kalman filter with embedded consensus filters", Proc. 44th IEEE CDC-ECC
(2005), pp. 8179-8184 (also "Distributed Kalman filtering for sensor networks", Proc.
46th IEEE CDC (2007), pp. 5492-5498), in the information form of the EKF (extended
information filter, "consensus on measurements" in the terms of Battistelli, Chisci et
al., "Consensus-based linear and nonlinear filtering", IEEE TAC 60(5), 2015):

1. predict (:func:`predict_i`): the random walk of :mod:`consensus.tracking.ekf`, ``F = I``,
   ``Q = q dt I``;
2. contribute (:func:`contribution_i`): with ``H_i`` the range Jacobian row about the
   sensor's own prior ``x_i`` and ``R_i = sigma_i^2``, the information pair
   ``U_i = H_i^T R_i^-1 H_i`` and ``y_i = H_i^T R_i^-1 (m_i - h_i(x_i) + H_i x_i)``,
   one flat vector ``[U_i (d*d, row-major) | y_i (d)]`` (:data:`info_size`);
3. the network averages ``(U_bar, y_bar)`` of the contributions are tracked by dynamic
   average consensus (the ``[network]`` estimator, in the round messages beside G_hat_i);
4. fuse (:func:`fuse_i`): ``Omega^+ = P_i^-1 + n U_bar_i``,
   ``Omega^+ x^+ = P_i^-1 x_i + n y_bar_i``: ``n`` times the average is the information
   of all ``n`` measurements (the central EKF's update, in information form, when the
   averages are exact).

Only measurement information is averaged and multiplied by ``n``; the prior
``P_i^-1`` is the sensor's own and is added once. Multiplying a consensus on the
posteriors (prior included) by ``n`` would count the prior ``n`` times: the classic
double counting of naive consensus filters (see the tests).

The functions take and return small numpy arrays; they accept plain sequences (what an
agent process receives), so the reference loop and an agent call the same arithmetic.
"""

import numpy as np

from consensus.tracking.ekf import range_jacobian, ranges
from consensus.tracking.process import predict_covariance, predict_state

__all__ = ["contribution_i", "fuse_i", "info_size", "inject", "pad", "predict_i", "split_info"]


def info_size(d: int) -> int:
    """Return the length ``d*d + d`` of one information vector ``[U | y]``."""
    return d * d + d


def split_info(info, d: int):
    """Return ``(U, y)`` of a flat information vector, shapes (d, d) and (d,)."""
    info = _vector(info, "info", info_size(d))
    return info[: d * d].reshape(d, d), info[d * d:]


def _vector(v, name, size):
    v = np.asarray(v, dtype=float)
    if v.shape != (size,):
        raise ValueError(f"{name}: expected shape ({size},), got {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError(f"{name}: not finite")
    return v


def _estimate(x, P):
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    if x.ndim != 1 or P.shape != (len(x), len(x)):
        raise ValueError(f"x, P: expected shapes (d,) and (d, d), got {x.shape} and {P.shape}")
    if not (np.isfinite(x).all() and np.isfinite(P).all()):
        raise ValueError("x, P: not finite")
    return x, P


def predict_i(x_i, P_i, *, dt: float, q: float, model: str = "random_walk"):
    """Return sensor ``i``'s prior ``(x, P)`` after ``dt`` seconds of the process model.

    Random walk: the result of :func:`consensus.tracking.ekf.ekf_predict` bit for bit
    (filterpy's ``F P F^T + Q`` with ``F = I`` is ``P + Q``, ``Q = (q dt) I``), without filterpy,
    so an agent process need not import it (nor scipy); ``dt = 0`` (the first time step)
    changes nothing. Constant velocity: :func:`consensus.tracking.process.predict_covariance`
    (``F P F^T + Q`` block by block) and ``F x``.
    """
    x_i, P_i = _estimate(x_i, P_i)
    return predict_state(x_i, dt, model), predict_covariance(P_i, dt, q, model)


def contribution_i(x_i, s_i, m_i: float, sigma_i: float) -> np.ndarray:
    """Return sensor ``i``'s information contribution ``[U_i | y_i]``, shape (d*d + d,).

    Parameters
    ----------
    x_i : array_like, shape (D,)
        The sensor's own prior state, its position (the first d) the linearisation point;
        with a velocity (``D = 2 d``) ``U_i`` and ``y_i`` are zero in the velocity's rows and
        columns (the range does not see it).
    s_i : array_like, shape (d,)
        Where it measured from.
    m_i : float
        Its range measurement.
    sigma_i : float
        Its range noise standard deviation, ``R_i = sigma_i^2``.

    Raises
    ------
    consensus.problem.placement.PlacementError
        If the estimate sits on the sensor (no range derivative there).
    """
    x_i = np.asarray(x_i, dtype=float)
    D, d = len(x_i), np.size(s_i)
    s = _vector(s_i, "s_i", D if D != 2 * d else d)[None, :]
    if not (np.isfinite(x_i).all() and np.isfinite(m_i) and sigma_i > 0):
        raise ValueError("contribution_i: x_i and m_i must be finite and sigma_i > 0")
    p = x_i[:d]
    H = range_jacobian(p, s)[0]
    inv_R = 1.0 / (float(sigma_i) * float(sigma_i))
    y = H * ((float(m_i) - ranges(p, s)[0] + H @ p) * inv_R)
    if D != d:
        H, y = pad(H, D), pad(y, D)
    U = np.outer(H, H) * inv_R
    return np.concatenate([U.ravel(), y])


def pad(v, D):
    """Return ``v`` (d,) or (d, d) in the position rows (and columns) of a state of length ``D``, zeros
    elsewhere; ``v`` itself when ``D = d``."""
    v = np.asarray(v, dtype=float)
    d = v.shape[0]
    if D == d:
        return v
    out = np.zeros((D,) * v.ndim)
    out[(slice(0, d),) * v.ndim] = v
    return out


def inject(info_i, new, old) -> np.ndarray:
    """Return ``info_i + new - old``: the dynamic-average injection of a new contribution.

    Elementwise ``(a + b) - c``, so :func:`consensus.problem.local` style plain floats give the
    same bits (``[a + b - c for a, b, c in zip(...)]``).
    """
    return np.asarray(info_i, dtype=float) + np.asarray(new, dtype=float) - np.asarray(old, dtype=float)


def fuse_i(x_i, P_i, info_i, weight: float):
    """Return the posterior ``(x, P)`` of sensor ``i`` after fusing ``weight x info_i``.

    Parameters
    ----------
    x_i : array_like, shape (d,)
        Prior estimate (the linearisation point of this step's contributions).
    P_i : array_like, shape (d, d)
        Prior covariance.
    info_i : array_like, shape (d*d + d,)
        The sensor's consensus estimate of the network average ``[U_bar | y_bar]``.
    weight : float
        The number of sensors whose contributions are averaged (``n``, or the survivors).

    Returns
    -------
    x : ndarray, shape (d,)
    P : ndarray, shape (d, d)
        ``P = (P_i^-1 + weight U_bar)^-1``, ``x = P (P_i^-1 x_i + weight y_bar)``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``P_i^-1 + weight U_bar`` is not positive definite (a consensus estimate far
        from any average of contributions).
    """
    x_i, P_i = _estimate(x_i, P_i)
    d = len(x_i)
    U, y = split_info(info_i, d)
    omega = np.linalg.inv(P_i)
    omega = 0.5 * (omega + omega.T)
    post = omega + weight * U
    try:
        L = np.linalg.cholesky(post)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(f"the fused information P^-1 + {weight:g} U_bar is not positive "
                                    "definite") from None
    L_inv = np.linalg.inv(L)
    P = L_inv.T @ L_inv
    P = 0.5 * (P + P.T)
    return P @ (omega @ x_i + weight * y), P
