"""A generated scenario shared by the tests of the faster estimators."""

import numpy as np

from consensus.network.graphs import build_graph
from consensus.problem.law import Law


def cycle_of_100():
    """Return (law, s0, graph): 100 sensors in 3D on a cycle, seeded directions 5-10 from the target.

    The placement of ``benchmarks/engine.py``'s scenario for n = 100, with step h = 0.008
    (the all-to-all law reaches an optimality error of 1e-6 in 349 steps).
    """
    n = 100
    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    s0 = directions * rng.uniform(5.0, 10.0, size=(n, 1))
    return Law(p=np.zeros(3), c=np.ones(n), h=0.008), s0, build_graph("cycle", n, seed=0)
