"""What ``min_separation`` costs the results of a large vectorized run.

The problem of ``benchmarks/vectorized.py`` (3D, n sensors 5-10 units from the target, a
cycle graph, ``h = 0.02 / n``) run by :func:`consensus.vectorized.run_distributed` for
``--steps`` steps with the ``[output] every`` of a run of that many steps (what the
vectorized engine keeps), then :func:`consensus.problem.separation.run_separations` of its
history, as the results writer calls it: the table gives both times and their ratio, the
rows the minimum was taken over, and how many of them needed a full search (a k-d tree
above 256 sensors). Each repeat runs both in turn, so a change of load hits them alike.

Usage::

    python benchmarks/separation.py [--sizes 1000,10000,100000] [--steps 1000] [--repeats 2]
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from vectorized import edges, problem  # noqa: E402


def measure(n, steps):
    """Return (run seconds, separation seconds, rows, full searches, every) of one run of ``n`` sensors."""
    from consensus.problem import separation
    from consensus.vectorized import run_distributed
    from consensus.vectorized.network import edges_of
    from scenarios.output import default_every

    law, s0 = problem(n)
    E, every = edges_of(edges("cycle", n), n), default_every(n, steps)
    start = time.perf_counter()
    history = run_distributed(law, s0, E, steps, every=every)
    run = time.perf_counter() - start
    rebase, bases = separation.Separations._rebase, []

    def counted(self, s, mask):
        bases.append(1)
        return rebase(self, s, mask)

    separation.Separations._rebase = counted
    try:
        start = time.perf_counter()
        values = separation.run_separations(history)
        seps = time.perf_counter() - start
    finally:
        separation.Separations._rebase = rebase
    return run, seps, len(values), len(bases), every


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,10000,100000")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    from consensus.problem.separation import min_separation

    min_separation(problem(300)[1])  # scipy's k-d tree imported before any timing
    print(f"{args.steps} steps, load {os.getloadavg()[0]:.1f}")
    print("| n | every | run (s) | min_separation (s) | ratio | rows | full searches |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for n in (int(v) for v in args.sizes.split(",")):
        for _ in range(args.repeats):
            run, seps, rows, bases, every = measure(n, args.steps)
            print(f"| {n} | {every} | {run:.2f} | {seps:.3f} | {seps / run:.3f} | {rows} | {bases} |", flush=True)


if __name__ == "__main__":
    main()
