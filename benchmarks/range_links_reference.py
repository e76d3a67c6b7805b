"""What range links cost on the reference engine: the same swarm with fixed and with range links.

Each pair runs one scenario twice in this process, ``network.links`` absent and ``"range"``
(interleaved, so the ratio survives the machine's load), and prints the median wall time of
each per step, the median of the per-pair ratios and the range run's link changes (a range run
whose links split stops there: the times are per step done)::

    python benchmarks/range_links_reference.py [--n 30,120] [--radius 4,100] [--steps 100] [--repeat 3] [--json PATH]

The swarm: n sensors in a strip beside the target (2D, drawn from a fixed seed), a proximity
graph at each radius, 3 rounds a step, estimator "flow"; the sensors fan out around the
target. At radius 4 range links keep changing and the graph thins out (the fixed-links run
keeps the dense initial graph, so it does more work a round). At radius 100 every link is up
at every step in both runs: the ratio is the cost of deciding the links every step.
"""

import argparse
import json
import statistics
import sys
import time


def scenario(n, steps, links, radius=4.0):
    """Return the scenario of the benchmark (``links``: "fixed" or "range")."""
    import numpy as np

    from scenarios import validate

    rng = np.random.default_rng(1)
    s0 = np.column_stack([rng.uniform(3.0, 9.0, n), rng.uniform(-1.5, 1.5, n)])
    net = {"graph": "proximity", "radius": radius, "rounds_per_step": 3, "estimator": "flow"}
    if links == "range":
        net.update(links="range", hysteresis=0.1, keep_connected=False)
    return validate({"name": f"range-bench-{n}", "dim": 2, "target": {"position": [0.0, 0.0]},
                     "sensors": {"positions": s0.tolist()}, "control": {"steps": steps, "step": 0.05},
                     "network": net})


def run_once(sc):
    """Return ``(wall_s, steps, edge_changes)`` of the swarm's run (the baseline is not timed)."""
    from agents.engines.reference import run_distributed_reference

    start = time.perf_counter()
    history = run_distributed_reference(sc, sc.law())
    wall = time.perf_counter() - start
    links = history.links
    return wall, history.steps, None if links is None else links.changes()


def measure(n, radius, steps, repeat):
    """Return the row of one case: ``repeat`` interleaved pairs of fixed and range links."""
    pairs = []
    for r in range(repeat):
        fixed = run_once(scenario(n, steps, "fixed", radius))
        ranged = run_once(scenario(n, steps, "range", radius))
        pairs.append((fixed, ranged))
        print(f"n = {n}, radius {radius:g} #{r + 1}: fixed {fixed[0]:.2f} s, range {ranged[0]:.2f} s "
              f"({ranged[1]} steps, {ranged[2]} link changes)", file=sys.stderr)
    per_step = [(f[0] / max(f[1], 1), g[0] / max(g[1], 1)) for f, g in pairs]
    return {"n": n, "radius": radius, "fixed_ms": 1e3 * statistics.median(p[0] for p in per_step),
            "range_ms": 1e3 * statistics.median(p[1] for p in per_step),
            "ratio": statistics.median(b / a for a, b in per_step),
            "range_steps": pairs[-1][1][1], "edge_changes": pairs[-1][1][2]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", default="30,120")
    parser.add_argument("--radius", default="4,100", help="radii (100: beyond the swarm, every link up)")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    rows = [measure(int(n), float(radius), args.steps, args.repeat)
            for radius in args.radius.split(",") for n in args.n.split(",")]
    head = ("n", "radius", "fixed ms/step", "range ms/step", "range/fixed", "steps", "changes")
    print(" ".join(f"{h:>14}" for h in head))
    for row in rows:
        cells = (row["n"], f"{row['radius']:g}", f"{row['fixed_ms']:.1f}", f"{row['range_ms']:.1f}",
                 f"{row['ratio']:.2f}", row["range_steps"], row["edge_changes"])
        print(" ".join(f"{c:>14}" for c in cells))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
