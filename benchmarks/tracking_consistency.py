"""Monte-Carlo consistency of the tracking filters: the NEES averaged over seeds, step by step.

A single run's time-averaged NEES (``consensus_tracking_study.py``) is judged against the band
of K independent steps, but a filter's errors are correlated over many steps, so one run
scatters far beyond that band even when the filter is consistent. The test of Bar-Shalom, Li &
Kirubarajan (*Estimation with Applications to Tracking and Navigation*, 2001, sec. 5.4.2)
averages over N independent runs instead. At each time step k after the first
:data:`consensus_tracking_study.SKIP`, the average NEES of N runs of a consistent filter is
χ²(N d) / N distributed, and its two-sided 95 % band is ``chi2.ppf([0.025, 0.975], N d) / N``.
A consistent filter has about 95 % of its steps inside that band.

For each case and process model this runs seeds 0 .. N-1 (the range noise draws change with
the seed; the start and the target path do not) on the vectorized engine, with the default
``tracking.consensus``. It prints the mean over the steps of the N-run average NEES, and the
share of steps inside the band and above it. The central EKF gets one row; the consensus
filter's sensors get the range over the sensors.

Run from the repository root::

    python benchmarks/tracking_consistency.py [--seeds 6] [--models random_walk,constant_velocity] [--bad]
"""

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from agents.engines.reference_tracking import run_tracking_reference  # noqa: E402
from consensus.vectorized import run_consensus_tracking, run_tracking  # noqa: E402
from consensus_tracking_study import BAD, SKIP, bad_start, nees_series  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402

__all__ = ["CASES", "nees_series", "share_in_band", "run_case", "main"]

#: (shipped scenario, its ``--set`` list, label): the study's shipped cases.
CASES = [("paper-tracking", ["network.graph=cycle"], "paper-tracking (cycle of 3, m = 1)"),
         ("consensus-tracking-cycle8", [], "consensus-tracking-cycle8 (m = 4)")]


def share_in_band(nees, dim):
    """Return (mean, share inside, share above, band) of the N-run average NEES, ``nees`` shape (N, K)."""
    from scipy.stats import chi2

    runs = len(nees)
    average = np.mean(nees, axis=0)
    lo, hi = chi2.ppf(0.025, runs * dim) / runs, chi2.ppf(0.975, runs * dim) / runs
    return (float(np.mean(average)), float(np.mean((average >= lo) & (average <= hi))),
            float(np.mean(average > hi)), (float(lo), float(hi)))


def run_case(name, sets, model, seeds):
    """Return the central EKF's and every sensor's NEES series over ``seeds`` runs: (N, K) and (n, N, K).

    ``sets``: the ``--set`` list of every run, or a function of the seed that returns it.
    """
    extra = [] if model is None else [f"tracking.process_model={model}"]
    if model == "constant_velocity":  # its own noise, not a random walk's q the scenario may set
        extra.append("tracking.process_noise=lag_matched")
    central, sensors = [], []
    for seed in range(seeds):
        given = sets(seed) if callable(sets) else [*sets, f"seed={seed}"]
        sc = load_scenario(name, [*given, "tracking.fusion=consensus", *extra])
        result = run_tracking_reference(sc, run=run_tracking, consensus_run=run_consensus_tracking)
        own, cen = result.records["moving"], result.records["central"]
        if own.failure or cen.failure:
            raise RuntimeError(f"{name} seed {seed}: {own.failure or cen.failure}")
        central.append(nees_series(cen.estimate, cen.P, cen.truth)[SKIP:])
        sensors.append([nees_series(own.sensor_estimate[:, i], own.sensor_P[:, i], own.truth)[SKIP:]
                        for i in range(sc.n)])
    return np.array(central), np.swapaxes(np.array(sensors), 0, 1), sc.dim


def main(argv=None):
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6, help="runs per case (seeds 0 .. N-1)")
    parser.add_argument("--models", default="random_walk,constant_velocity",
                        help="tracking.process_model values, comma-separated")
    parser.add_argument("--bad", action="store_true",
                        help="also the study's six bad starts (each over the seeds: start and noise change)")
    args = parser.parse_args(argv)
    cases = CASES + [("consensus-tracking-cycle8", lambda seed, b=b: bad_start(*b, seed),
                      f"bad start {th}°, r = {r:g} m, ω = {w:g}") for b in BAD if args.bad for th, r, w in [b]]
    print(f"N = {args.seeds} runs a case; the N-run average NEES at each step after the first {SKIP}\n")
    print("| case | process model | filter | mean | steps in the band | steps above it | 95 % band |")
    print("| --- | --- | --- | ---: | ---: | ---: | --- |")
    for name, sets, label in cases:
        for model in args.models.split(","):
            central, sensors, dim = run_case(name, sets, model, args.seeds)
            m, inside, above, band = share_in_band(central, dim)
            cells = f"{m:.2f} | {100 * inside:.0f} % | {100 * above:.0f} % | {band[0]:.2f}-{band[1]:.2f}"
            print(f"| {label} | {model} | central EKF | {cells} |", flush=True)
            per = np.array([share_in_band(s, dim)[:3] for s in sensors])
            print(f"| {label} | {model} | consensus, each sensor | {per[:, 0].min():.2f}-{per[:, 0].max():.2f} | "
                  f"{100 * per[:, 1].min():.0f}-{100 * per[:, 1].max():.0f} % | "
                  f"{100 * per[:, 2].min():.0f}-{100 * per[:, 2].max():.0f} % | {band[0]:.2f}-{band[1]:.2f} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
