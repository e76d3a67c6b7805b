"""Why the worst bad starts of consensus tracking miss: errors by phase, geometry against filter, linearisation.

For every bad start of ``benchmarks/consensus_tracking_study.py`` (the cycle of 8, 3 rounds a
step, the altitude constraint, the sensors clustered about 25 m from a circling target, sigma = 3)
this runs one ``tracking.consensus`` (``--kind``, default the scenario's) on the vectorized engine
(the reference's bits) and its central-EKF comparison, and prints, for the starts whose worst sensor is furthest from the
central EKF, and over all of them:

- ``mean`` / ``worst``: the RMSE of the sensors' mean estimate / of the worst sensor over the
  central EKF's RMSE (the study's ratios);
- ``same path``: the consensus mean estimate's RMSE over that of one central EKF fed by every
  range of the *consensus run's own* sensor positions (the same noise draws): the filtering
  alone, with the sensors' path taken as it was; ``path``: that EKF's RMSE over the central
  run's (what the path the consensus estimates steered costs the central EKF);
- ``MSE 0-20 | 20-60 | 60-130 | 130-`` : the mean estimate's mean square error over the central
  EKF's in those time steps (where the excess builds up);
- ``tr P @40``: trace of the sensors' mean covariance over the central EKF's at step 40 (below
  1: the consensus filter claims more than the central EKF knows);
- ``common lin.``: the mean-estimate and worst-sensor ratios when every sensor linearises its
  range about the same point, the mean of all sensors' priors (not a distributed filter: a sensor
  does not know that mean; it isolates what the scattered linearisation points cost).

Run from the repository root: ``python benchmarks/consensus_tracking_badstart.py [--seeds N] [--top K]
[--kind K]``.
Errors do not depend on the machine.
"""

import argparse
import contextlib
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[0]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from consensus_tracking_study import BAD, bad_start  # noqa: E402
from agents.engines.reference_tracking import run_tracking_reference  # noqa: E402
from consensus.tracking.central import noise_draws  # noqa: E402
from consensus.tracking.ekf import ekf_predict, ekf_update  # noqa: E402
from consensus.tracking.metrics import per_sensor_rmse  # noqa: E402
from consensus.vectorized import consensus_tracking as vectorized_consensus  # noqa: E402
from consensus.vectorized import run_consensus_tracking, run_tracking  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from scenarios.tracking_schema import tracking_spec  # noqa: E402

WINDOWS = ((0, 20), (20, 60), (60, 130), (130, None))
#: ``--set``s of every run: the choice of ``tracking.consensus`` (``--kind``; none: the scenario's default).
KIND = []


def rmse(estimate, truth):
    """Return the RMSE of an estimate series."""
    return float(np.sqrt(np.mean(np.sum((estimate - truth) ** 2, axis=1))))


@contextlib.contextmanager
def common_linearisation():
    """Make the vectorized consensus run linearise every sensor's range about the mean of the priors."""
    own = vectorized_consensus.contributions
    vectorized_consensus.contributions = lambda x, s, m, sigmas: own(np.tile(x.mean(axis=0), (len(x), 1)), s, m,
                                                                     sigmas)
    try:
        yield
    finally:
        vectorized_consensus.contributions = own


def run(sets):
    """Return the scenario and its (consensus, central) records."""
    sc = load_scenario("consensus-tracking-cycle8", [*sets, "tracking.fusion=consensus", *KIND])
    records = run_tracking_reference(sc, run=run_tracking, consensus_run=run_consensus_tracking).records
    if records["moving"].failure:
        raise RuntimeError(f"{sets}: {records['moving'].failure}")
    return sc, records["moving"], records["central"]


def same_path_ekf(sc, own):
    """Return one central EKF's estimates from every range measured along ``own``'s sensor positions."""
    spec = tracking_spec(sc)
    z = noise_draws(sc.seed, sc.n, len(own.t))
    sigmas = np.array(sc["sensors"]["sigmas"], dtype=float)
    x, P = spec.filter_start()
    out = []
    for k in range(len(own.t)):
        if k:
            x, P = ekf_predict(x, P, dt=spec.dt, q=spec.process_noise, model=spec.process_model)
        s = own.measured_from[k]
        x, P = ekf_update(x, P, s, np.linalg.norm(own.truth[k] - s, axis=1) + sigmas * z[k], sigmas)
        out.append(x[:sc.dim])
    return np.array(out)


def row(sets):
    """Return the columns of one start."""
    sc, own, central = run(sets)
    c = rmse(central.estimate, central.truth)
    ekf = rmse(same_path_ekf(sc, own), own.truth)
    e_own = np.sum((own.estimate - own.truth) ** 2, axis=1)
    e_c = np.sum((central.estimate - central.truth) ** 2, axis=1)
    phases = [float(np.mean(e_own[a:b]) / np.mean(e_c[a:b])) for a, b in WINDOWS]
    trace = float(np.trace(own.P[40]) / np.trace(central.P[40]))
    with common_linearisation():
        _, lin, _ = run(sets)
    return [rmse(own.estimate, own.truth) / c, max(per_sensor_rmse(own)) / c, rmse(own.estimate, own.truth) / ekf,
            ekf / c, *phases, trace, rmse(lin.estimate, lin.truth) / c, max(per_sensor_rmse(lin)) / c]


def main():
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6, help="seeds of the bad starts (0 .. N-1)")
    parser.add_argument("--top", type=int, default=8, help="starts shown, worst sensor first")
    parser.add_argument("--kind", help="tracking.consensus (default: the scenario's)")
    args = parser.parse_args()
    KIND[:] = [f"tracking.consensus={args.kind}"] if args.kind else []
    starts = [(th, r, w, seed) for th, r, w in BAD for seed in range(args.seeds)]
    rows = np.array([row(bad_start(*start)) for start in starts])
    print("| start (deg, radius, rad/s, seed) | mean | worst | same path | path | MSE 0-20 | 20-60 | 60-130 | 130- "
          "| tr P @40 | common lin. mean | common lin. worst |")
    print("| --- |" + " ---: |" * 11)
    for i in np.argsort(-rows[:, 1])[:args.top]:
        th, r, w, seed = starts[i]
        print(f"| {th}, {r:g}, {w:g}, {seed} | " + " | ".join(f"{v:.3f}" for v in rows[i]) + " |")
    print(f"| all {len(rows)}: max | " + " | ".join(f"{v:.3f}" for v in rows.max(axis=0)) + " |")
    print(f"| all {len(rows)}: mean | " + " | ".join(f"{v:.3f}" for v in rows.mean(axis=0)) + " |", flush=True)


if __name__ == "__main__":
    main()
