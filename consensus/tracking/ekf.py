"""The centralised EKF of Algorithm 1 as pure functions over plain arrays.

Models (the paper's Section IV-B, in discrete time with step ``dt``):

- process: ``dp/dt = v`` with white ``v``, i.e. a random walk
  ``p_k = p_{k-1} + u_k``, ``u_k ~ N(0, q dt I)``, so ``F = I`` and ``Q = q dt I``; or, with
  ``model="constant_velocity"``, the state ``[p | v]`` of :mod:`consensus.tracking.process`;
- measurement: ``m_i = ||p - s_i|| + w_i``, ``w_i ~ N(0, sigma_i^2)``, ``R = diag(sigma_i^2)``.

The filter arithmetic is filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter`
(Joseph-form covariance update); its conventions (column state, attributes set on an
object) stay inside :func:`ekf_predict` and :func:`ekf_update`, which map
``(x, P, ...)`` to a new ``(x, P)`` and keep no state, so any engine can call them.
"""

import numpy as np

from consensus.problem.placement import relative_positions
from consensus.tracking.cubature import cubature_update
from consensus.tracking.process import noise, position_dim, transition

__all__ = ["ekf_predict", "ekf_step", "ekf_update", "nees", "range_jacobian", "ranges"]


def ranges(p, s):
    """Return the noise-free ranges ``h_i(p) = ||p - s_i||`` (eq. 1), shape (n,).

    Parameters
    ----------
    p : ndarray, shape (d,)
        Target position (or its estimate).
    s : ndarray, shape (n, d)
        Sensor positions.
    """
    return np.linalg.norm(np.asarray(p, dtype=float) - np.asarray(s, dtype=float), axis=-1)


def range_jacobian(p, s):
    """Return ``dh/dp``, row i ``(p - s_i)^T / ||p - s_i||`` (that is ``-g_i^T``), shape (n, d).

    Raises
    ------
    consensus.problem.placement.PlacementError
        If the estimate ``p`` sits on a sensor (the range has no derivative there).
    """
    r, rng = relative_positions(s, p)
    return -r / rng[:, None]


def _filter(x, P, n):
    # Here, not at the top: filterpy pulls in scipy.linalg (2.4 s of CPU), which only a
    # tracking run needs; agent processes use ranges / range_jacobian without it.
    from filterpy.kalman import ExtendedKalmanFilter

    d = len(x)
    kf = ExtendedKalmanFilter(dim_x=d, dim_z=n)
    kf.x = np.array(x, dtype=float).reshape(d, 1)
    kf.P = np.array(P, dtype=float)
    return kf


def ekf_predict(x, P, *, dt, q, model="random_walk"):
    """Return the predicted ``(x, P)`` of the process model after ``dt`` seconds.

    Parameters
    ----------
    x : ndarray, shape (D,)
        Posterior state at the previous time (``D = d``, or ``2 d`` with a velocity).
    P : ndarray, shape (D, D)
        Its covariance.
    dt : float
        Time since the previous estimate (0 at the first update: nothing changes).
    q : float
        Process-noise spectral density: m^2/s for the random walk (``Q = q dt I``), m^2/s^3
        for the constant-velocity model (:func:`consensus.tracking.process.noise`).
    model : {"random_walk", "constant_velocity"}

    Returns
    -------
    x : ndarray, shape (d,)
    P : ndarray, shape (d, d)
    """
    D = len(x)
    kf = _filter(x, P, 1)
    if model == "random_walk":
        kf.F = np.eye(D)
        kf.Q = (q * dt) * np.eye(D)
    else:
        d = position_dim(D, model)
        kf.F, kf.Q = transition(d, dt, model), noise(d, dt, q, model)
    kf.predict()
    return kf.x.reshape(D).copy(), kf.P.copy()


def ekf_update(x, P, s, m, sigmas):
    """Return the posterior ``(x, P)`` after the range measurements ``m`` from ``s``.

    Parameters
    ----------
    x : ndarray, shape (D,)
        Prior state: the position first (``D = d``, or ``2 d`` with a velocity, which the
        ranges do not see: ``H = [J | 0]``).
    P : ndarray, shape (D, D)
        Prior covariance.
    s : ndarray, shape (n, d)
        Sensor positions at the time of the measurements.
    m : ndarray, shape (n,)
        Measured ranges, ``m[i]`` from sensor ``i``.
    sigmas : ndarray, shape (n,)
        Range noise standard deviations: ``R = diag(sigmas^2)``.

    Returns
    -------
    x : ndarray, shape (D,)
    P : ndarray, shape (D, D)
    """
    s = np.asarray(s, dtype=float)
    n, d = s.shape
    D = len(x)
    kf = _filter(x, P, n)
    kf.R = np.diag(np.asarray(sigmas, dtype=float) ** 2)
    z = np.asarray(m, dtype=float).reshape(n, 1)
    if D == d:
        jacobian = lambda xc: range_jacobian(xc.reshape(d), s)  # noqa: E731
    else:
        jacobian = lambda xc: np.hstack([range_jacobian(xc.reshape(D)[:d], s), np.zeros((n, D - d))])  # noqa: E731
    kf.update(z, HJacobian=jacobian, Hx=lambda xc: ranges(xc.reshape(D)[:d], s).reshape(n, 1))
    return kf.x.reshape(D).copy(), kf.P.copy()


def ekf_step(x, P, s, m, sigmas, *, dt, q, model="random_walk", update="ekf"):
    """Return ``(x, P)`` after one predict (``dt`` seconds) and one update with ``m``.

    The one call a fusion node makes per time step; see :func:`ekf_predict` and
    :func:`ekf_update` for the shapes. ``update="cubature"``: the cubature Kalman filter's
    update instead (:func:`consensus.tracking.cubature.cubature_update`).
    """
    x, P = ekf_predict(x, P, dt=dt, q=q, model=model)
    if update == "cubature":
        return cubature_update(x, P, s, m, sigmas)
    return ekf_update(x, P, s, m, sigmas)


def nees(error, P):
    """Return the normalised estimation error squared ``e^T P^{-1} e``.

    For a consistent filter it is chi-square distributed with ``d`` degrees of freedom.
    """
    e = np.asarray(error, dtype=float)
    return float(e @ np.linalg.solve(np.asarray(P, dtype=float), e))
