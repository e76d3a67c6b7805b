"""``tracking.process_model``: how a tracking filter predicts the target between two updates.

Two models of the target's motion, both continuous-time white noise on the highest
derivative of the position with one spectral density ``q`` (per axis, the same on every axis),
discretised exactly over ``dt`` (Bar-Shalom, Li & Kirubarajan, "Estimation with Applications
to Tracking and Navigation", Wiley 2001, Sec. 6.2):

``"random_walk"`` (the paper's ``p' = v``, ``v`` white): the state is the position ``p`` (d),
``F = I``, ``Q = q dt I``; ``q`` in m^2/s.

``"constant_velocity"`` (the continuous white-noise acceleration model, ``p'' = a``, ``a``
white with spectral density ``q`` in m^2/s^3, Sec. 6.2.2; ``q`` one number or one per axis,
``q I`` then read ``diag(q)``): the state is ``[p (d) | v (d)]`` (2d), with ``I`` the d x d identity

    F = [[I, dt I], [0, I]],   Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]].

The range measurement sees the position only (``H = [J | 0]``). The filters keep the whole
state; what they report (estimates, covariances, NEES) is its position part.

:func:`predict_covariance` is ``F P F^T + Q`` written out block by block in elementwise
operations, so a stack of covariances and one covariance get the same bits (the per-sensor
filters, the vectorized engine and the agents call it); the central EKF predicts with
filterpy (:func:`consensus.tracking.ekf.ekf_predict`) from :func:`transition` and :func:`noise`.
"""

import numpy as np

__all__ = ["PROCESS_MODELS", "noise", "position_dim", "predict_covariance", "predict_state", "start_state",
           "state_dim", "transition"]

#: Values of ``tracking.process_model``; the first is the default.
PROCESS_MODELS = ("random_walk", "constant_velocity")


def _check(model):
    if model not in PROCESS_MODELS:
        raise ValueError(f"process model: expected one of {PROCESS_MODELS}, got {model!r}")
    return model == "constant_velocity"


def state_dim(d: int, model: str = "random_walk") -> int:
    """Return the length of the filter state for a ``d``-dimensional position: ``d`` or ``2 d``."""
    return 2 * d if _check(model) else d


def position_dim(D: int, model: str = "random_walk") -> int:
    """Return the position's dimension in a state of length ``D``."""
    return D // 2 if _check(model) else D


def transition(d: int, dt: float, model: str = "random_walk") -> np.ndarray:
    """Return ``F``, shape (D, D), of ``model`` over ``dt`` seconds."""
    if not _check(model):
        return np.eye(d)
    F = np.eye(2 * d)
    F[:d, d:] = dt * np.eye(d)
    return F


def noise(d: int, dt: float, q: float, model: str = "random_walk") -> np.ndarray:
    """Return ``Q``, shape (D, D), of ``model`` over ``dt`` seconds with spectral density ``q``.

    ``q``: a number, or (constant velocity) one number per axis: ``diag(q)`` in place of ``q I``.
    """
    if not _check(model):
        return (q * dt) * np.eye(d)
    Iq = np.diag(np.broadcast_to(np.asarray(q, dtype=float), (d,)))
    return np.block([[(dt ** 3 / 3.0) * Iq, (dt ** 2 / 2.0) * Iq], [(dt ** 2 / 2.0) * Iq, dt * Iq]])


def predict_state(x: np.ndarray, dt: float, model: str = "random_walk") -> np.ndarray:
    """Return ``F x`` for one state (D,) or a stack (n, D): ``[p + dt v | v]`` (a copy)."""
    x = np.asarray(x, dtype=float)
    if not _check(model):
        return x.copy()
    d = x.shape[-1] // 2
    return np.concatenate([x[..., :d] + dt * x[..., d:], x[..., d:]], axis=-1)


def predict_covariance(P: np.ndarray, dt: float, q: float, model: str = "random_walk") -> np.ndarray:
    """Return ``F P F^T + Q`` for one covariance (D, D) or a stack (n, D, D).

    Random walk: ``P + (q dt) I`` (the bits of filterpy's ``F P F^T + Q`` with ``F = I``).
    Constant velocity, with ``P = [[A, B], [C, E]]`` in d x d blocks:
    ``[[A + dt (B + C) + dt^2 E, B + dt E], [C + dt E, E]] + Q``.
    """
    P = np.asarray(P, dtype=float)
    if not _check(model):
        return P + (q * dt) * np.eye(P.shape[-1])
    d = P.shape[-1] // 2
    A, B, C, E = P[..., :d, :d], P[..., :d, d:], P[..., d:, :d], P[..., d:, d:]
    top = np.concatenate([A + dt * (B + C) + (dt * dt) * E, B + dt * E], axis=-1)
    bottom = np.concatenate([C + dt * E, E], axis=-1)
    return np.concatenate([top, bottom], axis=-2) + noise(d, dt, q, model)


def start_state(x0, P0, velocity_covariance=None, model: str = "random_walk"):
    """Return the filter's initial ``(x, P)`` from the position's ``(x0, P0)``.

    Random walk: ``(x0, P0)`` themselves. Constant velocity: velocity 0 with covariance
    ``velocity_covariance`` (d x d), uncorrelated with the position.
    """
    x0, P0 = np.asarray(x0, dtype=float), np.asarray(P0, dtype=float)
    if not _check(model):
        return x0, P0
    d = len(x0)
    Pv = np.asarray(velocity_covariance, dtype=float)
    P = np.zeros((2 * d, 2 * d))
    P[:d, :d], P[d:, d:] = P0, Pv
    return np.concatenate([x0, np.zeros(d)]), P
