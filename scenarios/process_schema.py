"""The process model's keys of ``[tracking]``: ``process_noise`` and ``initial_velocity_covariance``
with ``process_model = "constant_velocity"`` (:mod:`consensus.tracking.process`), and the covariance
reader they share with ``initial_covariance``."""

import numpy as np

from consensus.tracking.motion import MOTIONS, make_motion
from scenarios.fields import Errors, ScenarioError, read_float, read_matrix, read_vector

__all__ = ["STILL_AXIS_VARIANCE", "lag_matched_noise", "read_covariance", "velocity_model"]

P = "tracking"

#: The default initial velocity variance (m^2/s^2) on an axis the target does not move along: its
#: velocity there is 0, known to 1 cm/s (positive, so that P stays invertible for the information
#: filters). With that axis' lag-matched noise 0, a larger variance lets an early error of the
#: position along it turn into a velocity that the filter then keeps: over the altitude
#: constraint's plane, a drift through the sensors' plane to the ranges' mirror solution.
STILL_AXIS_VARIANCE = 1e-4


def velocity_model(t, sc, out):
    """Return ``process_noise`` and ``initial_velocity_covariance`` of the constant-velocity model.

    ``process_noise``: the acceleration's spectral density per axis (m^2/s^3), a number (every axis)
    or ``dim`` numbers, >= 0, or ``"lag_matched"`` (the default, as when absent). Defaults from the target's motion over the run
    (:mod:`consensus.tracking.motion`): on each axis :func:`lag_matched_noise` of that axis' RMS
    acceleration and of ``r = dim / sum_i sigma_i^-2``, the variance per axis of the ranges of an
    optimal placement (whose information is ``sum_i sigma_i^-2 / dim`` on every axis); the velocity's covariance ``diag(v_a^2)`` with ``v_a`` the largest speed along
    axis ``a``, and :data:`STILL_AXIS_VARIANCE` on an axis the target does not move along.
    """
    params = {k: out[k] for k in MOTIONS[out["motion"]][1]}
    motion = make_motion(out["motion"], sc["target"]["position"], **params)
    dim, dt, steps = sc["dim"], out["dt"], out["steps"]
    r = dim / float(np.sum(1.0 / np.square(sc["sensors"]["sigmas"])))
    acc = np.array([motion.acceleration_at(k * dt) for k in range(steps)])
    vel = np.array([motion.velocity_at(k * dt) for k in range(steps)])
    default = tuple(lag_matched_noise(float(np.sqrt(np.mean(acc[:, a] ** 2))), r, dt) for a in range(dim))
    errors = Errors()
    q = errors.read(_per_axis, t, "process_noise", dim, default)
    v_M = np.max(np.abs(vel), axis=0)
    var = [float(v_M[a] ** 2) if v_M[a] > 0 else STILL_AXIS_VARIANCE for a in range(dim)]
    cov = errors.read(read_covariance, t, dim, "initial_velocity_covariance",
                      [[var[a] if a == b else 0.0 for b in range(dim)] for a in range(dim)])
    errors.check()
    return {"process_noise": q, "initial_velocity_covariance": cov}


def _per_axis(t, key, dim, default):
    value = t.get(key)
    if value is None or value == "lag_matched":
        return default
    if not isinstance(value, list):
        return read_float(t, P, key, low=0.0)
    out = read_vector(t, P, key, dim)
    for a, v in enumerate(out):
        if v < 0:
            raise ScenarioError(f"{P}.{key}[{a}]: expected a number >= 0, got {v:g}")
    return out


def lag_matched_noise(a_rms, r, dt):
    """Return the constant-velocity model's ``q = 2^(6/5) a_rms^(8/5) (r dt)^(1/5)`` on one axis (m^2/s^3).

    On one axis, the steady-state Kalman-Bucy filter of the continuous white-noise acceleration
    model (spectral density ``q``) fed a position measurement of noise spectral density
    ``N = r dt`` has the gains ``k1 = sqrt(2) w``, ``k2 = w^2`` (``w = (q / N)^(1/4)``) and the
    position variance ``P = sqrt(2) q^(1/4) N^(3/4)``. Of it, the measurement noise makes
    ``N (k1^2 + k2) / (2 k1) = 3 P / 4``; an acceleration ``a`` the model does not have makes it
    lag by ``a / k2 = a sqrt(N / q)``. The filter is consistent (mean square error = ``P``) when
    the time-mean square lag is the remaining ``P / 4``: ``a_rms^2 N / q = sqrt(2) q^(1/4) N^(3/4) / 4``,
    this ``q``, with ``a_rms`` the target's RMS acceleration along the axis over the run and ``r``
    the variance of one position measurement along the axis.

    Examples
    --------
    >>> round(lag_matched_noise(2.0 ** -0.75, 1.0, 1.0), 12)   # a^(8/5) = 2^(-6/5)
    1.0
    """
    return 2.0 ** 1.2 * a_rms ** 1.6 * (r * dt) ** 0.2


def read_covariance(t, dim, key="initial_covariance", default=1.0):
    value = t.get(key, default)
    if not isinstance(value, list):
        return read_float({key: value}, P, key, low=0.0, low_open=True)
    rows = read_matrix({key: value}, P, key, dim)
    if len(rows) != dim:
        raise ScenarioError(
            f"{P}.{key}: expected a number or {dim} rows of {dim} numbers, got {len(rows)} rows")
    m = np.array(rows)
    if np.max(np.abs(m - m.T)) > 1e-12 * max(1.0, np.max(np.abs(m))):
        raise ScenarioError(f"{P}.{key}: expected a symmetric matrix")
    try:
        np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        smallest = float(np.linalg.eigvalsh(m)[0])
        raise ScenarioError(
            f"{P}.{key}: not positive definite (smallest eigenvalue {smallest:.3g})"
        ) from None
    return rows
