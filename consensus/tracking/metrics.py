"""Summary numbers of a consensus-tracking run: per-sensor errors and their disagreement.

The functions take a :class:`consensus.tracking.fusion.ConsensusTrackingRecord` (or
anything with ``truth`` (K, d), ``sensor_estimate`` (K, n, d), ``sensor_P`` (K, n, d, d)
and ``alive`` (K, n)) and return plain floats and lists. Averages over time use the
time steps a sensor took part in; a sensor that never did has ``None``.
"""

import numpy as np

from consensus.tracking.central import tracking_metrics

__all__ = ["consensus_metrics", "disagreement", "disagreement_series", "per_sensor_mean_nees",
           "per_sensor_rmse"]


def _arrays(record):
    x = np.asarray(record.sensor_estimate, dtype=float)
    truth = np.asarray(record.truth, dtype=float)
    alive = np.asarray(record.alive, dtype=bool)
    if x.ndim != 3 or truth.shape != (x.shape[0], x.shape[2]) or alive.shape != x.shape[:2]:
        raise ValueError(f"record: expected sensor_estimate (K, n, d), truth (K, d) and alive (K, n), "
                         f"got {x.shape}, {truth.shape} and {alive.shape}")
    return x, truth, alive


def per_sensor_rmse(record) -> list:
    """Return each sensor's ``sqrt(mean_k ||x_i,k - p_k||^2)`` over its time steps (a list)."""
    x, truth, alive = _arrays(record)
    sq = np.sum((x - truth[:, None, :]) ** 2, axis=2)
    return [float(np.sqrt(np.mean(sq[alive[:, i], i]))) if alive[:, i].any() else None
            for i in range(x.shape[1])]


def disagreement_series(record) -> np.ndarray:
    """Return ``max_i ||x_i,k - mean_j x_j,k||`` over the sensors taking part, shape (K,)."""
    x, _, alive = _arrays(record)
    out = np.empty(len(x))
    for k in range(len(x)):
        xs = x[k, alive[k]]
        out[k] = np.max(np.linalg.norm(xs - xs.mean(axis=0), axis=1))
    return out


def disagreement(record) -> float | None:
    """Return the time mean of :func:`disagreement_series` (m), or None for no time step."""
    series = disagreement_series(record)
    return float(series.mean()) if len(series) else None


def per_sensor_mean_nees(record) -> list:
    """Return each sensor's mean NEES ``e^T P_i^-1 e`` over its time steps (a list)."""
    x, truth, alive = _arrays(record)
    P = np.asarray(record.sensor_P, dtype=float)
    e = x - truth[:, None, :]
    stats = np.einsum("kna,kna->kn", e, np.linalg.solve(P, e[..., None])[..., 0])
    return [float(np.mean(stats[alive[:, i], i])) if alive[:, i].any() else None
            for i in range(x.shape[1])]


def consensus_metrics(record) -> dict:
    """Return :func:`consensus.tracking.central.tracking_metrics` of the mean estimate, plus the
    per-sensor numbers: ``per_sensor_rmse``, ``per_sensor_mean_nees`` (lists) and
    ``disagreement`` (float).
    """
    out = dict(tracking_metrics(record))
    if len(record.t) == 0:
        return {**out, "per_sensor_rmse": None, "per_sensor_mean_nees": None, "disagreement": None}
    out.update(per_sensor_rmse=per_sensor_rmse(record), per_sensor_mean_nees=per_sensor_mean_nees(record),
               disagreement=disagreement(record))
    return out
