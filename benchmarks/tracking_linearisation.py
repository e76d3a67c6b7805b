"""Where the central EKF's overconfidence on a bad start comes from: the point it linearises about.

For each seed this runs a bad start (``consensus_tracking_study.bad_start``, the velocity state with
its lag-matched noise) on the reference engine and takes its central EKF (the summary's
``central`` run: one EKF fed by every range, the sensors moving by the dac law about its estimate), then replays its filter over the same sensor positions and the same ranges twice:

- linearised about its own prior, as the EKF is (the replay reproduces the run's estimates bit
  for bit, which checks the replay);
- linearised about the true target position: a check that no real filter can run, which keeps
  every other part of the filter (the process model, the noise, the data).

It prints the Monte-Carlo NEES test of ``tracking_consistency.py`` (the share of the steps after
the first 10 whose N-run average NEES lies in the band of chi2(N d) / N, and above and below it)
and the mean RMSE of each. Run from the repository root::

    python benchmarks/tracking_linearisation.py [--seeds 18] [--start 0,12,0.15]
"""

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from agents.engines.reference_tracking import run_tracking_reference  # noqa: E402
from consensus.tracking.central import measure_range, noise_draws  # noqa: E402
from consensus.tracking.cubature import cubature_moments, cubature_update  # noqa: E402
from consensus.tracking.ekf import ekf_predict, ekf_update, range_jacobian, ranges  # noqa: E402
from consensus.tracking.process import state_dim  # noqa: E402
from consensus_tracking_study import SKIP, bad_start, nees_series  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from scenarios.tracking_schema import tracking_spec  # noqa: E402

__all__ = ["UPDATES", "inflated_update", "update_at", "replay", "run_start", "main"]

MODEL = ["tracking.process_model=constant_velocity", "tracking.process_noise=lag_matched"]


def update_at(x, P, s, m, sigmas, point):
    """Return the Kalman update of ``(x, P)`` by the ranges ``m`` linearised about ``point`` (d,).

    Signature ``(x, P, s, m, sigmas, point)``, as every entry of :data:`UPDATES`.

    ``h(x) ~ h(point) + H (x - point)`` with ``H = dh/dp`` at ``point``; the Joseph-form covariance.
    """
    n, d = np.shape(s)
    D = len(x)
    H = np.hstack([range_jacobian(point, s), np.zeros((n, D - d))])
    innovation = np.asarray(m) - ranges(point, s) - H[:, :d] @ (x[:d] - point)
    return _kalman(x, P, H, np.diag(np.square(sigmas)), innovation)


def _kalman(x, P, H, R, innovation):
    """Return the Kalman update of ``(x, P)`` by gain ``P H^T (H P H^T + R)^-1``, Joseph-form covariance."""
    K = np.linalg.solve(H @ P @ H.T + R, H @ P).T
    A = np.eye(len(x)) - K @ H
    return x + K @ innovation, A @ P @ A.T + K @ R @ K.T


def inflated_update(x, P, s, m, sigmas, pairs=True):
    """Return the EKF's update with ``R`` plus the covariance of its linearisation's error over the prior.

    The error ``h(p) - h(x) - H (p - x)`` has covariance ``P_zz - H P_xz - P_xz^T H^T + H P H^T``
    by the cubature rule (:func:`cubature_moments`); ``pairs=False`` keeps only its diagonal (what
    each sensor could add to its own range's variance).
    """
    n, d = np.shape(s)
    H = np.hstack([range_jacobian(x[:d], s), np.zeros((n, len(x) - d))])
    _, Pxz, Pzz = cubature_moments(x, P, s)
    error = Pzz - H @ Pxz - Pxz.T @ H.T + H @ P @ H.T
    R = np.diag(np.square(sigmas)) + (0.5 * (error + error.T) if pairs else np.diag(np.diag(error)))
    return _kalman(x, P, H, R, np.asarray(m) - ranges(x[:d], s))


#: label -> update(x, P, s, m, sigmas, p): the replays :func:`run_start` makes (p the true position).
UPDATES = {
    "EKF (about its prior)": lambda x, P, s, m, sigmas, p: ekf_update(x, P, s, m, sigmas),
    "about the true position": update_at,
    "cubature Kalman filter": lambda x, P, s, m, sigmas, p: cubature_update(x, P, s, m, sigmas),
    "EKF, R + linearisation error (pairs)": lambda x, P, s, m, sigmas, p: inflated_update(x, P, s, m, sigmas),
    "EKF, R + linearisation error (own)": lambda x, P, s, m, sigmas, p: inflated_update(x, P, s, m, sigmas, False),
}


def replay(spec, record, z, sigmas, update):
    """Return the estimates and position covariances of the run's filter replayed over its data.

    ``record``: the run's :class:`~consensus.tracking.central.TrackingRecord`; ``update``: one of
    :data:`UPDATES`.
    """
    x, P = spec.filter_start()
    d = record.truth.shape[1]
    estimates, covariances = [], []
    for k in range(len(record.t)):
        s, p = record.measured_from[k], record.truth[k]
        m = [measure_range(p, s[i], sigmas[i], z[k, i]) for i in range(len(s))]
        x, P = ekf_predict(x, P, dt=spec.dt if k else 0.0, q=spec.process_noise, model=spec.process_model)
        x, P = update(x, P, s, m, sigmas, p)
        estimates.append(x[:d].copy())
        covariances.append(P[:d, :d].copy())
    return np.array(estimates), np.array(covariances)


def run_start(start, seed):
    """Return ``{label: (NEES series after SKIP, RMSE)}`` of one seed of a bad start."""
    sc = load_scenario("consensus-tracking-cycle8", [*bad_start(*start, seed), *MODEL])
    spec = tracking_spec(sc)
    assert state_dim(sc.dim, spec.process_model) == 2 * sc.dim
    record = run_tracking_reference(sc).records["central"]
    if record.failure:
        raise RuntimeError(f"{start} seed {seed}: {record.failure}")
    z, sigmas = noise_draws(sc.seed, sc.n, spec.steps), np.array(sc["sensors"]["sigmas"], dtype=float)
    out = {}
    for label, update in UPDATES.items():
        x, P = replay(spec, record, z, sigmas, update)
        if label.startswith("EKF (") and not np.array_equal(x, record.estimate):
            raise RuntimeError("the replay does not reproduce the run's estimates")
        rmse = float(np.sqrt(np.mean(np.sum((x - record.truth) ** 2, axis=1))))
        out[label] = (nees_series(x, P, record.truth)[SKIP:], rmse)
    return out


def main(argv=None):
    """Print the table."""
    from tracking_consistency import share_in_band

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=18, help="seeds 0 .. N-1")
    parser.add_argument("--start", default="0,12,0.15", help="theta (degrees), radius (m), omega (rad/s)")
    args = parser.parse_args(argv)
    start = tuple(float(v) for v in args.start.split(","))
    runs = [run_start(start, seed) for seed in range(args.seeds)]
    print(f"bad start {args.start}, N = {args.seeds} runs\n")
    print("| update | mean NEES | steps in the band | above | below | mean RMSE (m) | band |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- |")
    for label in runs[0]:
        nees = np.array([r[label][0] for r in runs])
        mean, inside, above, (lo, hi) = share_in_band(nees, 3)
        below = 1.0 - inside - above
        rmse = np.mean([r[label][1] for r in runs])
        print(f"| {label} | {mean:.2f} | {inside:.0%} | {above:.0%} | {below:.0%} | {rmse:.2f} | {lo:.2f}-{hi:.2f} |")


if __name__ == "__main__":
    main()
