"""The cubature Kalman filter's measurement update of the range measurements (``tracking.update``).

Arasaratnam & Haykin, "Cubature Kalman filters", IEEE TAC 54(6), 2009: the ranges' mean, their
cross-covariance with the state and their covariance over the prior ``N(x, P)`` by the
third-degree spherical-radial rule, the ``2 D`` points ``x +- sqrt(D) L e_j`` (``L L^T = P``) of
equal weight, in place of the EKF's Jacobian at ``x``. Where the estimate is far enough off for the
Jacobian to point elsewhere than the truth's (sensors clustered far away in one plane, the height
barely observed), the EKF gains information it does not have; the cubature update counts that
spread as noise (docs/tracking.md, "What the bad starts' overconfidence is").
"""

import numpy as np

__all__ = ["UPDATES", "cubature_moments", "cubature_update"]

#: Values of ``tracking.update``: the central filter's measurement update; the first is the default.
UPDATES = ("ekf", "cubature")


def cubature_moments(x, P, s):
    """Return the ranges' mean (n,), cross-covariance with the state (D, n) and covariance (n, n).

    Parameters
    ----------
    x : ndarray, shape (D,)
        Prior state, the position first (``D = d`` or ``2 d``).
    P : ndarray, shape (D, D)
        Its covariance (positive definite).
    s : ndarray, shape (n, d)
        Sensor positions.
    """
    x = np.asarray(x, dtype=float)
    D, d = len(x), np.shape(s)[1]
    L = np.linalg.cholesky(np.asarray(P, dtype=float)) * np.sqrt(D)
    points = np.vstack([x + L.T, x - L.T])
    s = np.asarray(s, dtype=float)
    Z = np.linalg.norm(points[:, None, :d] - s[None], axis=-1)   # (2 D, n): h(p) = ||p - s_i||
    mean = Z.mean(axis=0)
    dx, dz = points - x, Z - mean
    return mean, dx.T @ dz / len(points), dz.T @ dz / len(points)


def cubature_update(x, P, s, m, sigmas):
    """Return the posterior ``(x, P)`` of the cubature update by the ranges ``m`` (shapes as
    :func:`consensus.tracking.ekf.ekf_update`); ``P`` symmetrised."""
    mean, Pxz, Pzz = cubature_moments(x, P, s)
    S = Pzz + np.diag(np.square(np.asarray(sigmas, dtype=float)))
    K = np.linalg.solve(S, Pxz.T).T
    P = np.asarray(P, dtype=float) - K @ S @ K.T
    return np.asarray(x, dtype=float) + K @ (np.asarray(m, dtype=float) - mean), 0.5 * (P + P.T)
