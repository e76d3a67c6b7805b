"""What range links cost a processes run: rounds/s with ``network.links = "range"`` against ``"fixed"``.

The scenario: 30 sensors in 2-d around a target (the placement of ``tests/range_links/test_range_processes.py``),
``graph = "proximity"``, radius 3, hysteresis 0.2, m = 2 rounds a step. For each estimator the
same run is made alternately with fixed links (the proximity graph of the start, for the whole
run) and with range links, ``--repeat`` pairs; rounds/s is the monitor's ``timing.rounds_per_s``.
Printed: the medians, the median of the per-pair ratios (range / fixed, runs made under the
same load), the range runs' link changes, and the load average before and after.

Usage::

    python benchmarks/range_processes.py                   # dac and flow, 100 steps, 2 pairs
    python benchmarks/range_processes.py --steps 200 --repeat 3 --estimators flow
"""

import argparse
import os
import statistics
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))


def scenario(estimator, steps, links):
    """Return the benchmark's scenario with ``links`` ("fixed" or "range")."""
    from scenarios import validate

    rng = np.random.default_rng(np.random.SeedSequence(1))
    s = rng.normal(size=(30, 2))
    s = 5.0 * (s / np.linalg.norm(s, axis=1, keepdims=True)) * rng.uniform(0.6, 1.0, size=(30, 1))
    network = {"graph": "proximity", "radius": 3.0, "estimator": estimator, "rounds_per_step": 2, "timeout_s": 20.0}
    if links == "range":
        network.update(links="range", hysteresis=0.2)
    return validate({"name": f"range-bench-{links}", "dim": 2, "target": {"position": [0.5, -0.3]},
                     "sensors": {"positions": s.tolist()},
                     "control": {"k_I": 2.0, "step": 0.05, "steps": steps}, "network": network})


def main(argv=None):
    """Run the pairs and print the table; return 0."""
    from agents.engines.launcher import run_processes

    parser = argparse.ArgumentParser(prog="benchmarks/range_processes.py")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--estimators", nargs="+", default=["dac", "flow"])
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    rows = []
    for estimator in args.estimators:
        rates, changes = {"fixed": [], "range": []}, []
        for _ in range(args.repeat):
            for links in ("fixed", "range"):
                result = run_processes(scenario(estimator, args.steps, links), quiet=True)
                if result.status != "completed":
                    raise SystemExit(f"{estimator}/{links}: {result.status}: {result.reason}")
                rates[links].append(result.timing["rounds_per_s"])
                if links == "range":
                    changes.append(result.swarm.links.changes())
        ratios = [r / f for f, r in zip(rates["fixed"], rates["range"])]
        rows.append((estimator, statistics.median(rates["fixed"]), statistics.median(rates["range"]),
                     statistics.median(ratios), changes[0]))
    load_after = os.getloadavg()
    print(f"30 sensors, 2-d, m = 2, {args.steps} steps, {args.repeat} pairs; load average before "
          f"{load_before[0]:.2f}, after {load_after[0]:.2f} ({os.cpu_count()} cores)")
    print(f"{'estimator':<10} {'fixed rounds/s':>15} {'range rounds/s':>15} {'range/fixed':>12} {'link changes':>13}")
    for estimator, fixed, ranged, ratio, change in rows:
        print(f"{estimator:<10} {fixed:>15.1f} {ranged:>15.1f} {ratio:>12.2f} {change:>13d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
