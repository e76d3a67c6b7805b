"""Benchmark: a vectorized step with range links against a step on the fixed proximity graph.

The problem of ``benchmarks/vectorized.py`` (3D, no constraint, n sensors 5-10 units from
a target at the origin in seeded random directions; here spread uniformly over the shell's
volume), the proximity graph of a radius that gives about ``--degree`` neighbours on
average, one round a step. The step size is
``--move`` / n (larger than that benchmark's 0.02 / n, so that links come and go: the
table says how many change a step). For each n and estimator (dac, flow):

- fixed: :func:`consensus.vectorized.run_distributed` (dac) / :func:`consensus.vectorized.run_flow`
  (flow) on the proximity graph of the initial positions (``network.links = "fixed"``);
- range: :func:`consensus.vectorized.range_runs.run_range`, the same radius, hysteresis
  ``--hysteresis`` x radius (``network.links = "range"``).

Microseconds per step of a run with its one-off set-up taken off (the best 1-step run
subtracted from the best long run, ``--repeat`` rounds, fixed and range interleaved); the ratio range / fixed;
link changes per step. The machine's load (``uptime``) is printed next to the table.
``--cpu`` times the process's CPU time (``time.process_time``) instead of the wall clock:
steadier on a loaded machine (it leaves out the time other processes hold the cores).

Usage::

    python benchmarks/range_links.py [--sizes 1000,10000,100000] [--steps 40] [--repeat 2] [--cpu]
"""

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from consensus import vectorized  # noqa: E402
from consensus.network.proximity import proximity_pairs  # noqa: E402
from consensus.problem.law import Law  # noqa: E402
from consensus.problem.potentials import NoPotential  # noqa: E402
from consensus.vectorized.network import edges_of  # noqa: E402
from consensus.vectorized.range_runs import run_range  # noqa: E402

#: Volume of the shell 5 <= |s| <= 10 the sensors start in.
SHELL = 4.0 / 3.0 * np.pi * (10.0 ** 3 - 5.0 ** 3)


def problem(n, move, degree):
    """Return (law, s0, radius): the benchmark problem with n sensors."""
    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    s0 = directions * np.cbrt(rng.uniform(5.0 ** 3, 10.0 ** 3, size=(n, 1)))   # uniform in the shell
    radius = float((degree * SHELL / n / (4.0 / 3.0 * np.pi)) ** (1.0 / 3.0))
    return Law(p=np.zeros(3), c=np.ones(n), potential=NoPotential(), h=move / n), s0, radius


#: The clock of :func:`_timed` (``--cpu``: the process's CPU time).
CLOCK = [time.perf_counter]


def _timed(run, steps):
    start = CLOCK[0]()
    out = run(steps)
    return CLOCK[0]() - start, out


def per_step(runs, steps, repeat):
    """Return the seconds per step of each of ``runs`` and their last histories.

    ``repeat`` rounds, the runs interleaved in each: a 1-step run and a ``steps + 1``-step
    run of each; per run, (best long run - best 1-step run) / steps.
    """
    one, many, out = [np.inf] * len(runs), [np.inf] * len(runs), [None] * len(runs)
    for _ in range(repeat):
        for k, run in enumerate(runs):
            one[k] = min(one[k], _timed(run, 1)[0])
            took, out[k] = _timed(run, steps + 1)
            many[k] = min(many[k], took)
    return [(b - a) / steps for a, b in zip(one, many)], out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--estimators", default="dac,flow")
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--degree", type=float, default=20.0)
    parser.add_argument("--move", type=float, default=0.5)
    parser.add_argument("--margin", type=float, default=None, help="Verlet margin as a fraction of radius + hysteresis")
    parser.add_argument("--hysteresis", type=float, default=0.05, help="hysteresis as a fraction of the radius")
    parser.add_argument("--cpu", action="store_true", help="time the process's CPU time, not the wall clock")
    args = parser.parse_args(argv)
    CLOCK[0] = time.process_time if args.cpu else time.perf_counter
    print(f"load before: {os.popen('uptime').read().strip()}")
    print(f"{'n':>7} {'estimator':>9} {'radius':>7} {'edges':>8} {'fixed us':>10} {'range us':>10} "
          f"{'ratio':>6} {'changes/step':>12} {'rebuilds':>8}")
    for n in (int(v) for v in args.sizes.split(",")):
        law, s0, radius = problem(n, args.move, args.degree)
        edges = edges_of(proximity_pairs(s0, radius), n)
        steps = max(10, args.steps * 10_000 // n) if n > 10_000 else args.steps
        for name in args.estimators.split(","):
            fixed_run = vectorized.run_distributed if name == "dac" else vectorized.run_flow

            def fixed(k, fixed_run=fixed_run):
                return fixed_run(law, s0, edges, k, every=k)

            def ranged(k, name=name):
                outer = radius * (1.0 + args.hysteresis)
                margin = None if args.margin is None else args.margin * outer
                return run_range(law, s0, k, radius=radius, hysteresis=args.hysteresis * radius, estimator=name,
                                 every=k, margin=margin)

            fixed(2), ranged(2)                            # compiles (or loads) the passes
            (t_fixed, t_range), (_, out) = per_step([fixed, ranged], steps, args.repeat)
            if out.links.split:
                print(f"{n:>7} {name:>9}: {out.links.split[:60]}...")
                continue
            print(f"{n:>7} {name:>9} {radius:7.3f} {len(edges.row) // 2:>8} {1e6 * t_fixed:10.0f} "
                  f"{1e6 * t_range:10.0f} {t_range / t_fixed:6.2f} {out.links.changes() / steps:12.1f} "
                  f"{out.rebuilds:>8}", flush=True)
    print(f"load after: {os.popen('uptime').read().strip()}")


if __name__ == "__main__":
    main()
