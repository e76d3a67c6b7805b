"""Benchmark of the vectorized engine against the reference runner and a bare scipy.sparse loop.

Per (graph, n) the same problem as ``benchmarks/engine.py`` (3D, no constraint, n sensors at
seeded random directions 5-10 units from a target at the origin, ``h = 0.02 / n``, m = 1),
on a cycle or a random geometric graph (radius ``sqrt(2 ln n / (pi n))``, grown by 10 % until
connected). Each figure is measured in its own child process (so its peak RSS is its own):

- ``reference``: :func:`consensus.estimators.dac.run_distributed` (Python loops over sensors);
- ``vectorized``: :func:`consensus.vectorized.run_distributed` with the default ``every``;
- ``bare``: ``X <- W X`` with the same CSR ``W`` on an (n, 9) array: what numpy/scipy can do.

rounds/s is consensus rounds (= steps, m = 1) per second of a run, its one-off set-up left
out (a run of 0 steps is timed too and taken off); "cpu" is the same over the process's CPU
time, steadier on a loaded machine. The vectorized engine keeps placements with the
``[output] every`` default of a 1,000-step run of its size. Each figure is the median of
``--repeats`` measurements (default 5), the engines of one (graph, n) taking turns so that a
change of load hits them alike; the rows keep every repeat's rates.

Usage::

    python benchmarks/vectorized.py [--quick] [--sizes 10,100] [--graphs cycle] [--repeats 5] [--estimator flow]
                                    [--json out.json]
    python benchmarks/vectorized.py --tables-from out.json
"""

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from procs import machine_info  # noqa: E402

#: Largest n the reference runs at, per graph (beyond it one step takes many seconds).
REFERENCE_MAX = {"cycle": 10_000, "random_geometric": 1_000}


def problem(n, seed=0):
    """Return (law, s0) of the benchmark problem with n sensors."""
    from consensus.problem.law import Law
    from consensus.problem.potentials import NoPotential

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    s0 = directions * rng.uniform(5.0, 10.0, size=(n, 1))
    return Law(p=np.zeros(3), c=np.ones(n), potential=NoPotential(), h=0.02 / n), s0


def edges(graph, n, seed=0):
    """Return the (m, 2) edges of the benchmark graph (connected)."""
    if graph == "cycle":
        i = np.arange(n)
        return np.stack([i, (i + 1) % n], axis=1)
    import networkx as nx
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    radius = math.sqrt(2.0 * math.log(n) / (math.pi * n))
    while True:
        pairs = np.array(list(nx.random_geometric_graph(n, radius, seed=seed).edges), dtype=np.int64)
        A = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        if connected_components(A, directed=False)[0] == 1:
            return pairs
        radius *= 1.1


def steps_for(engine, n, quick):
    """Return how many steps (rounds) to time: about a second of work each."""
    scale = 0.25 if quick else 1.0
    if engine == "reference":
        return max(3, min(300, int(scale * 20_000 / n)))
    if engine == "vectorized":
        return max(100, min(3000, int(scale * 3_000_000 / n)))
    return max(50, min(20_000, int(scale * 30_000_000 / n)))


def worker(engine, graph, n, steps, estimator="dac"):
    """Run one measurement in this process; return its figures (a dict).

    The engines' rates are per step of a run: (time of a run of ``steps`` steps - time of
    a run of 0 steps) / steps, so the one-off set-up (weights, blocks, buffers) is left
    out as the bare loop's building of W is; ``run_wall_s`` is the whole run. ``estimator``
    "flow" runs :func:`consensus.vectorized.run_flow` and its reference twin instead of dac.
    """
    from consensus.vectorized.network import consensus_matrix, edges_of
    from scenarios.output import default_every

    law, s0 = problem(n)
    pairs = edges(graph, n)
    E = edges_of(pairs, n)
    extra = {}
    if engine == "bare":
        W = consensus_matrix(E)
        X0 = np.repeat(np.eye(3).reshape(1, 9), n, axis=0) * np.arange(1.0, n + 1.0)[:, None]

        def loop(count):
            X = X0
            for _ in range(count):
                X = W @ X
            return X
    elif engine == "vectorized":
        from consensus.vectorized import run_distributed, run_flow

        every = default_every(n, 1000)          # what a 1,000-step run of this size keeps
        extra["every"] = every
        runner = run_flow if estimator == "flow" else run_distributed
        loop = lambda count: runner(law, s0, E, count, every=every)  # noqa: E731
    else:
        import networkx as nx
        from consensus.estimators.dac import run_distributed
        from consensus.faults.runs import run_with_faults

        g = nx.Graph()
        g.add_nodes_from(range(n))
        g.add_edges_from(pairs.tolist())
        if estimator == "flow":
            loop = lambda count: run_with_faults(law, s0, g, count, estimator="flow")  # noqa: E731
        else:
            loop = lambda count: run_distributed(law, s0, g, count)  # noqa: E731
    setup = _timed(loop, 0) if engine != "bare" else (0.0, 0.0)
    wall, cpu = _timed(loop, steps)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"engine": engine, "graph": graph, "n": n, "steps": steps, "run_wall_s": wall, "run_cpu_s": cpu,
            "setup_wall_s": setup[0], "rounds_per_s": steps / max(wall - setup[0], 1e-9),
            "cpu_rounds_per_s": steps / max(cpu - setup[1], 1e-9), "peak_rss_mb": peak,
            "edges": int(len(pairs)), "estimator": estimator, **extra}


def _timed(loop, count):
    cpu0, wall0 = time.process_time(), time.perf_counter()
    loop(count)
    return time.perf_counter() - wall0, time.process_time() - cpu0


def measure(engine, graph, n, quick, estimator="dac"):
    """Run :func:`worker` in a child process and return its figures."""
    steps = steps_for(engine, n, quick)
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", engine, graph, str(n), str(steps), estimator]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=1800)
    return json.loads(out.stdout.strip().splitlines()[-1])


def median_row(runs):
    """Return one row of several measurements of the same figure: the median rates, the largest RSS."""
    row = dict(runs[len(runs) // 2])
    for key in ("rounds_per_s", "cpu_rounds_per_s", "run_wall_s", "run_cpu_s", "setup_wall_s"):
        row[key] = float(np.median([r[key] for r in runs]))
    row["peak_rss_mb"] = max(r["peak_rss_mb"] for r in runs)
    row["repeats"] = [{"rounds_per_s": r["rounds_per_s"], "cpu_rounds_per_s": r["cpu_rounds_per_s"]} for r in runs]
    return row


def _table(rows):
    lines = ["| graph | n | engine | steps | rounds/s | rounds/s (cpu) | peak RSS MB |",
             "| --- | ---: | --- | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['graph']} | {r['n']:,} | {r['engine']} | {r['steps']} | {r['rounds_per_s']:,.1f} "
                     f"| {r['cpu_rounds_per_s']:,.1f} | {r['peak_rss_mb']:,.0f} |")
    return "\n".join(lines)


def _ratios(rows):
    by = {(r["graph"], r["n"], r["engine"]): r for r in rows}
    lines = ["| graph | n | vectorized / reference | (cpu) | vectorized / bare | (cpu) |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]

    def ratio(a, b, key, fmt):
        return "n/a" if a is None or b is None else format(a[key] / b[key], fmt)

    for graph, n in sorted({(r["graph"], r["n"]) for r in rows}):
        vec, ref, bare = (by.get((graph, n, e)) for e in ("vectorized", "reference", "bare"))
        if vec is None:
            continue
        cells = [ratio(vec, ref, "rounds_per_s", ",.0f"), ratio(vec, ref, "cpu_rounds_per_s", ",.0f"),
                 ratio(vec, bare, "rounds_per_s", ".0%"), ratio(vec, bare, "cpu_rounds_per_s", ".0%")]
        cells = [c + " x" if i < 2 and c != "n/a" else c for i, c in enumerate(cells)]
        lines.append(f"| {graph} | {n:,} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="n up to 10,000 and shorter loops")
    parser.add_argument("--sizes", help="comma-separated n (default 10,100,1000,10000,100000)")
    parser.add_argument("--graphs", default="cycle,random_geometric")
    parser.add_argument("--repeats", type=int, default=5, help="measurements per figure; the median is kept")
    parser.add_argument("--estimator", choices=("dac", "flow"), default="dac",
                        help="the estimator of the vectorized and reference runs (default dac)")
    parser.add_argument("--json", help="write every figure to this file")
    parser.add_argument("--tables-from", metavar="JSON", help="print the tables of a --json file and exit")
    parser.add_argument("--worker", nargs=5, metavar=("ENGINE", "GRAPH", "N", "STEPS", "ESTIMATOR"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        engine, graph, n, steps, estimator = args.worker
        print(json.dumps(worker(engine, graph, int(n), int(steps), estimator)))
        return 0
    if args.tables_from:
        with open(args.tables_from) as fh:
            saved = json.load(fh)
        print(_table(saved["rows"]) + "\n\n" + _ratios(saved["rows"]) + "\n\nmachine: " + json.dumps(saved["machine"]))
        return 0
    sizes = [int(v) for v in args.sizes.split(",")] if args.sizes else (
        [10, 100, 1000, 10_000] if args.quick else [10, 100, 1000, 10_000, 100_000])
    rows, load0 = [], os.getloadavg()
    for graph in args.graphs.split(","):
        for n in sizes:
            engines = ["bare", "vectorized"] + (["reference"] if n <= REFERENCE_MAX[graph] else [])
            runs = {engine: [] for engine in engines}
            for _ in range(max(1, args.repeats)):
                for engine in engines:
                    runs[engine].append(measure(engine, graph, n, args.quick, args.estimator))
                    print(f"{graph} n={n} {engine}: {runs[engine][-1]['rounds_per_s']:,.1f} rounds/s "
                          f"(load {os.getloadavg()[0]:.2f})", file=sys.stderr)
            rows.extend(median_row(runs[engine]) for engine in engines)
    info = {**machine_info(), "estimator": args.estimator, "load_before": load0, "load_after": os.getloadavg()}
    print(_table(rows) + "\n\n" + _ratios(rows) + "\n\nmachine: " + json.dumps(info))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": info, "rows": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
