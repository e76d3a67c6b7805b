"""Rounds/s of two installed trees of the project, interleaved: the processes and vectorized engines.

Each tree is a Python interpreter of a virtual environment with the project installed
(``--before`` and ``--after``); for every (engine, estimator, n) the two run one after the
other, ``--repeat`` times, so each pair compares runs made under the same load. The
processes engine's figure is ``rounds_per_s`` from the run's summary (benchmarks/engine.py);
the vectorized engine's the rounds per second of ``run_distributed`` / ``run_flow`` on a
cycle (benchmarks/vectorized.py's problem). Prints a table of medians and their ratio.

Usage::

    python benchmarks/trees.py --before OLD/venv/bin/python --after NEW/venv/bin/python --repeat 3
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

VECTORIZED = """
import json, sys, time
import numpy as np
from consensus import Law, NoPotential, build_graph, vectorized
n, steps, estimator = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(0)
s0 = rng.normal(size=(n, 3)) * 5
law = Law(p=np.zeros(3), c=np.ones(n), potential=NoPotential(), h=0.02 / n)
graph = build_graph("cycle", n, seed=0)
run = vectorized.run_flow if estimator == "flow" else vectorized.run_distributed
run(law, s0, graph, 5)
t0 = time.perf_counter()
run(law, s0, graph, steps)
print(json.dumps({"rounds_per_s": steps / (time.perf_counter() - t0)}))
"""


def processes_rate(python, n, steps, estimator):
    """Return the processes engine's rounds/s of one run of ``python``'s tree."""
    env = {**os.environ, "PATH": os.pathsep.join([str(Path(python).parent), os.environ.get("PATH", "")])}
    out = subprocess.run([python, str(HERE / "engine.py"), "--n", str(n), "--steps", str(steps),
                          "--estimator", estimator, "--json"], capture_output=True, text=True, timeout=900, env=env,
                         cwd="/")
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout)["rounds_per_s"]


def vectorized_rate(python, n, steps, estimator):
    """Return the vectorized engine's rounds/s of one run of ``python``'s tree."""
    out = subprocess.run([python, "-c", VECTORIZED, str(n), str(steps), estimator], capture_output=True,
                         text=True, timeout=900, cwd="/")
    if out.returncode != 0:
        raise RuntimeError(out.stderr[-2000:])
    return json.loads(out.stdout)["rounds_per_s"]


CASES = [("processes", "dac", 10, 3000), ("processes", "flow", 10, 3000),
         ("processes", "dac", 50, 600), ("processes", "flow", 50, 600),
         ("vectorized", "dac", 1000, 2000), ("vectorized", "flow", 1000, 1000),
         ("vectorized", "dac", 100_000, 100), ("vectorized", "flow", 100_000, 40)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="python of the tree before")
    parser.add_argument("--after", required=True, help="python of the tree after")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--engines", default="processes,vectorized", help="which engines (comma-separated)")
    parser.add_argument("--scale", type=float, default=1.0, help="multiply every case's steps")
    parser.add_argument("--json", help="write every figure here")
    args = parser.parse_args(argv)
    rows, figures = [], {}
    for engine, estimator, n, steps in CASES:
        if engine not in args.engines.split(","):
            continue
        steps = max(1, int(steps * args.scale))
        rate = processes_rate if engine == "processes" else vectorized_rate
        got = {"before": [], "after": []}
        for _ in range(args.repeat):
            for side in ("before", "after"):
                got[side].append(rate(getattr(args, side), n, steps, estimator))
        b, a = statistics.median(got["before"]), statistics.median(got["after"])
        figures[f"{engine}-{estimator}-{n}"] = got
        rows.append(f"| {engine} | {estimator} | {n:,} | {b:,.1f} | {a:,.1f} | {a / b:.3f} |")
        print(rows[-1], file=sys.stderr, flush=True)
    print("| engine | estimator | n | before (rounds/s) | after (rounds/s) | after / before |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    print("\n".join(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
