"""Peak memory and wall time of one large vectorized run: a generated swarm on a cycle.

Loads a generated scenario (``[sensors] n``, a box around the target, ``[network] graph =
"cycle"``, ``control.step = 0.02 / n``), then runs, as an engine would, the swarm (the dac
law) and its all-to-all baseline with the ``[output] every`` default of its size, and
prints the wall time of each phase and the peak RSS of the process (``ru_maxrss``).

Usage::

    python benchmarks/vectorized_memory.py --n 100000 --steps 1000
"""

import argparse
import json
import os
import resource
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def scenario_raw(n, steps):
    """Return the raw scenario table of the run."""
    return {
        "name": f"scale-cycle-n{n}", "dim": 3, "seed": 0,
        "target": {"position": [0.0, 0.0, 0.0]},
        "sensors": {"n": n, "box": [[-10.0, 10.0], [-10.0, 10.0], [-10.0, 10.0]]},
        "control": {"step": 0.02 / n, "steps": steps},
        "network": {"graph": "cycle"},
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--no-baseline", action="store_true")
    args = parser.parse_args(argv)
    from consensus.vectorized import run_all_to_all, run_distributed
    from consensus.vectorized.network import edges_of
    from scenarios.output import output_every
    from scenarios.schema import validate

    times, t0 = {}, time.perf_counter()
    sc = validate(scenario_raw(args.n, args.steps))
    times["load_s"] = time.perf_counter() - t0
    t = time.perf_counter()
    graph = sc.graph()
    edges = edges_of(graph, sc.n)
    del graph
    times["graph_s"] = time.perf_counter() - t
    every, law, s0 = output_every(sc), sc.law(), sc.positions
    t = time.perf_counter()
    swarm = run_distributed(law, s0, edges, args.steps, every=every)
    times["swarm_s"] = time.perf_counter() - t
    if not args.no_baseline:
        t = time.perf_counter()
        baseline = run_all_to_all(law, s0, args.steps, every=every)
        times["baseline_s"] = time.perf_counter() - t
        times["baseline_stored"] = len(baseline.positions)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"n": sc.n, "steps": swarm.steps, "every": every, "stored": len(swarm.positions),
                      "final_optimality_error": float(swarm.optimality_error[-1]),
                      "final_consensus_error": float(swarm.consensus_error[-1]),
                      "swarm_rounds_per_s": swarm.steps / times["swarm_s"], **times,
                      "total_s": time.perf_counter() - t0, "peak_rss_mb": peak,
                      "load": os.getloadavg()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
