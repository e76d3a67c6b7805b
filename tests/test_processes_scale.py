"""The processes engine at scale: a cycle of 200 agent processes, and the one-interpreter-per-agent path."""

import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.plan import plan_run
from swarm_util import completed, make_scenario


def _far_cycle(n, steps, seed=0):
    """n sensors 5-10 units from the target in 3D on a cycle; steps of 0.02 / n keep every move small."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
    directions = rng.standard_normal((n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    positions = directions * rng.uniform(5.0, 10.0, size=(n, 1))
    return make_scenario(f"cycle-{n}", positions, [0.0, 0.0, 0.0], control={"step": 0.02 / n, "steps": steps},
                         network={"graph": "cycle", "estimator": "dac", "timeout_s": 10.0})


@pytest.mark.slow
def test_a_cycle_of_200_agent_processes_completes_and_reproduces_the_reference():
    sc = _far_cycle(200, steps=40)
    plan = plan_run(sc)
    got = completed(run_processes(sc, quiet=True))
    # Within the code's own start-up allowance (timeout_s + 30 s + 0.6 s x n = 160 s here; about
    # 3-6 s on an idle 2-core machine, docs/benchmarks.md): nothing in the start-up grows faster than n.
    assert got.timing["startup_s"] < plan.startup_s, got.timing
    ref = run_reference(sc).swarm
    assert np.array_equal(got.swarm.positions, ref.positions)
    assert np.array_equal(got.swarm.G_hat, ref.G_hat)


@pytest.mark.slow
def test_one_interpreter_per_agent_without_the_fork_server_gives_the_same_bits(monkeypatch):
    monkeypatch.setenv("SWARM_FORK_SERVER", "0")
    sc = _far_cycle(6, steps=60, seed=3)
    got = completed(run_processes(sc, quiet=True))
    ref = run_reference(sc).swarm
    assert np.array_equal(got.swarm.positions, ref.positions) and np.array_equal(got.swarm.G_hat, ref.G_hat)
