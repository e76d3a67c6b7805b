"""The study of ``tracking.consensus``: each choice against the central EKF, on easy and bad starts.

For every case and every choice of ``tracking.consensus`` this runs the consensus-fusion
swarm and its central-EKF comparison (the summary's ``central`` run: one EKF fed by every
range, the sensors moving by the dac law about its estimate) on the vectorized engine (the
reference's bits) and prints one markdown table:

- RMSE of the sensors' mean estimate / the central EKF's RMSE (``rmse_ratio_to_central``);
- the worst sensor's own RMSE / the central EKF's RMSE;
- every sensor's mean NEES over the time steps after the first 10, as a range over the
  sensors, and the central EKF's; the two-sided 95 % band of a time-averaged NEES of a
  consistent filter is ``chi2.ppf([0.025, 0.975], K d) / K`` (K the steps averaged).

Cases: ``paper-tracking`` (on a cycle of its 3 sensors, one round a step),
``consensus-tracking-cycle8`` (4 rounds a step, and 3), and bad starts like it: the
8-sensor cycle, 3 rounds a step, the altitude constraint, the sensors clustered (a 6 m
square) about 25 m from a target that circles the origin, sigma = 3, from three directions
(0, 120, 240 degrees) and two target paths (radius 12 m at 0.15 rad/s, radius 8 m at
-0.2 rad/s), seeds 0-5 (36 runs per choice). Steps and errors do not depend on the machine.
Run from the repository root: ``python benchmarks/consensus_tracking_study.py [--seeds N] [--kinds K,..]
[--only shipped|bad] [--model random_walk|constant_velocity]`` (``--kinds``: the choices to run, default every one;
``--only``: the shipped cases or the bad starts alone; ``--model``: the filters' process model of every case).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.engines.reference_tracking import run_tracking_reference  # noqa: E402
from consensus.tracking.metrics import per_sensor_rmse  # noqa: E402
from consensus.tracking.process import PROCESS_MODELS  # noqa: E402
from consensus.tracking.weighted import CONSENSUS_KINDS  # noqa: E402
from consensus.vectorized import run_consensus_tracking, run_tracking  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402

#: NEES is averaged over the time steps after these.
SKIP = 10
#: ``--set``s of every run (``--model``).
EXTRA = []


def bad_start(theta_deg, radius, omega, seed):
    """Return the ``--set`` list of one bad start of ``consensus-tracking-cycle8``."""
    rng = np.random.default_rng(100 + seed)
    th = np.radians(theta_deg)
    centre = np.array([radius + 22.9 * np.cos(th), 22.9 * np.sin(th)])   # 25 m from p(0) at 10 m altitude
    positions = [[float(centre[0] + u), float(centre[1] + v), 10.0] for u, v in rng.uniform(-3.0, 3.0, (8, 2))]
    return [f"sensors.positions={positions}", f"target.position=[{radius}, 0.0, 0.0]", f"tracking.omega={omega}",
            f"seed={seed}", "network.rounds_per_step=3", "tracking.compare_stationary=false"]


BAD = [(th, r, w) for th in (0, 120, 240) for r, w in ((12.0, 0.15), (8.0, -0.2))]


def nees_series(x, P, truth):
    """Return the NEES of every step of one estimate series: ``e_k' P_k^-1 e_k``, shape (K,)."""
    e = np.asarray(x) - np.asarray(truth)
    return np.einsum("ka,ka->k", e, np.linalg.solve(P, e[..., None])[..., 0])


def nees(x, P, truth):
    """Return the mean NEES of one estimate series after :data:`SKIP` steps."""
    return float(np.mean(nees_series(x, P, truth)[SKIP:]))


def measure(name, sets, kind):
    """Return (mean ratio, worst-sensor ratio, min NEES, max NEES, central NEES, K d) of one run."""
    sc = load_scenario(name, [*sets, "tracking.fusion=consensus", f"tracking.consensus={kind}", *EXTRA])
    result = run_tracking_reference(sc, run=run_tracking, consensus_run=run_consensus_tracking)
    own, central = result.records["moving"], result.records["central"]
    if own.failure:
        raise RuntimeError(f"{name} {sets}: {own.failure}")
    rmse_c = float(np.sqrt(np.mean(np.sum((central.estimate - central.truth) ** 2, axis=1))))
    rmse = float(np.sqrt(np.mean(np.sum((own.estimate - own.truth) ** 2, axis=1))))
    per = [nees(own.sensor_estimate[:, i], own.sensor_P[:, i], own.truth) for i in range(sc.n)]
    return (rmse / rmse_c, max(per_sensor_rmse(own)) / rmse_c, min(per), max(per),
            nees(central.estimate, central.P, central.truth), (len(own.t) - SKIP) * sc.dim)


def band(kd, K):
    """Return the 95 % band of a time-averaged NEES of ``K`` steps with ``kd = K d`` degrees of freedom."""
    from scipy.stats import chi2

    return chi2.ppf(0.025, kd) / K, chi2.ppf(0.975, kd) / K


def main():
    """Print the study table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6, help="seeds of the bad starts (0 .. N-1)")
    parser.add_argument("--kinds", default=",".join(CONSENSUS_KINDS),
                        help="tracking.consensus choices, comma-separated")
    parser.add_argument("--only", choices=("shipped", "bad"), help="only the shipped cases or only the bad starts")
    parser.add_argument("--model", choices=PROCESS_MODELS,
                        help="tracking.process_model of every case (default: each scenario's own)")
    args = parser.parse_args()
    kinds = args.kinds.split(",")
    if args.model:
        EXTRA.append(f"tracking.process_model={args.model}")
    if args.model == "constant_velocity":      # its own noise, not a random walk's q the scenario may set
        EXTRA.append("tracking.process_noise=lag_matched")
    cases = [("paper-tracking", ["network.graph=cycle"], "paper-tracking (cycle of 3, m = 1)"),
             ("consensus-tracking-cycle8", [], "consensus-tracking-cycle8 (m = 4)"),
             ("consensus-tracking-cycle8", ["network.rounds_per_step=3"], "consensus-tracking-cycle8, m = 3")]
    print("| case | tracking.consensus | RMSE / central | worst sensor / central | sensors' NEES | central NEES | 95 % band |")
    print("| --- | --- | ---: | ---: | --- | ---: | --- |")
    for name, sets, label in cases if args.only != "bad" else ():
        for kind in kinds:
            r, w, lo, hi, c, kd = measure(name, sets, kind)
            K = kd // 3
            b = band(kd, K)
            print(f"| {label} | {kind} | {r:.3f} | {w:.3f} | {lo:.2f}-{hi:.2f} | {c:.2f} | {b[0]:.2f}-{b[1]:.2f} |",
                  flush=True)
    for kind in kinds if args.only != "shipped" else ():
        rows = np.array([measure("consensus-tracking-cycle8", bad_start(th, r, w, seed), kind)
                         for th, r, w in BAD for seed in range(args.seeds)])
        K = int(rows[0, 5]) // 3
        b = band(rows[0, 5], K)
        mean, worst = rows[:, 0], rows[:, 1]
        print(f"| bad starts ({len(rows)} runs) | {kind} | mean {mean.mean():.3f}, median {np.median(mean):.3f}, "
              f"max {mean.max():.3f} ({np.sum(mean > 1.10)} over 1.10) | median {np.median(worst):.3f}, "
              f"max {worst.max():.3f} ({np.sum(worst > 1.25)} over 1.25) | "
              f"{rows[:, 2].min():.2f}-{rows[:, 3].max():.2f} | "
              f"{rows[:, 4].min():.2f}-{rows[:, 4].max():.2f} | {b[0]:.2f}-{b[1]:.2f} |", flush=True)


if __name__ == "__main__":
    main()
