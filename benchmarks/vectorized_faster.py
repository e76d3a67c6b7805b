"""Benchmark: the vectorized "accelerated", "finite_time" and consensus fusion against the reference runners.

The problem of ``benchmarks/vectorized.py`` (3D, no constraint, n sensors 5-10 units from
a target at the origin in seeded random directions, ``h = 0.02 / n``) on a cycle, m = 1:

- ``accelerated``: :func:`consensus.estimators.accelerated.run_accelerated` /
  :func:`consensus.vectorized.run_accelerated`, β given to both (computed once, outside the
  timed runs: the default :func:`consensus.estimators.accelerated.momentum_for` of the Metropolis
  weights; above 2,000 sensors, whose dense spectrum is too big, the optimal momentum of
  the cycle's closed-form ρ = 1/3 + (2/3) cos(2π/n); or ``--momentum``: the rate of a step
  does not depend on β);
- ``finite_time``: :func:`consensus.estimators.finite_time.run_finite_time` / the vectorized twin
  (K = n/2 rounds a step on a cycle of even n; limited to 500 sensors);
- ``consensus_fusion``: :func:`consensus.tracking.fusion.run_consensus_tracking` / the
  vectorized twin, estimator dac, a target circling at 0.15 rad/s, sensors 20-30 units
  away, one gradient step per time step; σ = 300, so that the filters stay well posed on
  a cycle of 1,000 with one round a step (with σ = 3 the averages mix so slowly that
  n Ū is indefinite at the first fusion, on both engines alike).

Per figure: steps (time steps) per second of a run with its one-off set-up taken off
(a 1-step run is timed first and subtracted), wall and CPU time of this process.

Usage::

    python benchmarks/vectorized_faster.py [--cases accelerated:1000,finite_time:500] [--steps-scale 1]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from consensus.estimators.accelerated import momentum_for, optimal_momentum, run_accelerated  # noqa: E402
from consensus.tracking.fusion import run_consensus_tracking  # noqa: E402
from consensus.estimators.finite_time import run_finite_time  # noqa: E402
from consensus.network.graphs import edges_of  # noqa: E402
from consensus.problem.law import Law  # noqa: E402
from consensus.tracking.motion import Circular  # noqa: E402
from consensus.problem.potentials import NoPotential  # noqa: E402
from consensus import vectorized  # noqa: E402

RUNNERS = {
    "accelerated": (run_accelerated, vectorized.run_accelerated),
    "finite_time": (run_finite_time, vectorized.run_finite_time),
    "consensus_fusion": (run_consensus_tracking, vectorized.run_consensus_tracking),
}
#: Steps timed per (case, engine) at n = 1,000 (scaled by 1000 / n, at least 2).
STEPS = {("accelerated", "reference"): 60, ("accelerated", "vectorized"): 2000,
         ("finite_time", "reference"): 2, ("finite_time", "vectorized"): 20,
         ("consensus_fusion", "reference"): 10, ("consensus_fusion", "vectorized"): 500}


#: Above this n the momentum comes from the cycle's closed-form rho (the reference's dense rho is too big).
DENSE_RHO_MAX = 2000
#: Range noise of the consensus-fusion problem.
SIGMA = 300.0


def _ran(record):
    if record.failure:
        raise RuntimeError(f"the benchmark run failed: {record.failure}")
    return record


def _cycle(n):
    import networkx as nx

    return nx.cycle_graph(n)


def _positions(n, low, high):
    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return directions * rng.uniform(low, high, size=(n, 1))


def _call(case, run, n, steps, momentum):
    """Return a function running ``steps`` steps of ``case`` with ``run`` on n sensors."""
    graph = _cycle(n)
    if case == "consensus_fusion":
        law = Law(p=np.array([8.0, 4.0, 2.0]), c=np.full(n, 1.0 / SIGMA), potential=NoPotential(), h=0.02 / n)
        s0, motion = _positions(n, 20.0, 30.0), Circular((12.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.15)
        z = np.random.default_rng(1).standard_normal((steps, n))
        return lambda: _ran(run(law, s0, graph, motion, z, np.full(n, SIGMA), law.p, 25.0 * np.eye(3), dt=0.1, q=4.0))
    law = Law(p=np.zeros(3), c=np.ones(n), potential=NoPotential(), h=0.02 / n)
    s0 = _positions(n, 5.0, 10.0)
    extra = {"rounds_per_step": 1, "momentum": momentum} if case == "accelerated" else {}
    return lambda: run(law, s0, graph, steps, **extra)


def _timed(fn):
    cpu, wall = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def measure(case, engine, n, scale, momentum):
    """Return a result row: steps, steps/s (wall), steps/s (cpu)."""
    run = RUNNERS[case][engine == "vectorized"]
    if case == "accelerated" and momentum is None:      # computed once, outside the timed runs
        if n > DENSE_RHO_MAX:   # rho of the cycle's Metropolis weights (all 1/3): 1/3 + (2/3) cos(2 pi / n)
            momentum = optimal_momentum(1.0 / 3.0 + 2.0 / 3.0 * np.cos(2.0 * np.pi / n))
        else:
            momentum = momentum_for(edges_of(_cycle(n)), n)
    steps = max(2, int(scale * STEPS[case, engine] * 1000 / n))
    _timed(_call(case, run, n, 1, momentum))                 # caches (plan, momentum), imports
    wall1, cpu1 = _timed(_call(case, run, n, 1, momentum))
    wall, cpu = _timed(_call(case, run, n, steps, momentum))
    per = steps - 1
    return {"case": case, "engine": engine, "n": n, "steps": steps,
            "steps_per_s": per / max(wall - wall1, 1e-9), "steps_per_s_cpu": per / max(cpu - cpu1, 1e-9)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="accelerated:1000,finite_time:500,consensus_fusion:1000")
    parser.add_argument("--engines", default="reference,vectorized")
    parser.add_argument("--steps-scale", type=float, default=1.0)
    parser.add_argument("--momentum", type=float, default=None, help="β for 'accelerated' (default: from ρ)")
    args = parser.parse_args(argv)
    print("| case | n | engine | steps | steps/s | steps/s (cpu) |\n| --- | ---: | --- | ---: | ---: | ---: |")
    for item in args.cases.split(","):
        case, n = item.split(":")
        for engine in args.engines.split(","):
            row = measure(case, engine, int(n), args.steps_scale, args.momentum)
            print(f"| {case} | {int(n):,} | {engine} | {row['steps']} | {row['steps_per_s']:,.1f} | "
                  f"{row['steps_per_s_cpu']:,.1f} |", flush=True)


if __name__ == "__main__":
    main()
