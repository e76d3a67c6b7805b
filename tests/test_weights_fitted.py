"""network.weights = "optimal" fits the estimators that track a moving sum: never slower than Metropolis."""

import numpy as np
import pytest

from consensus.network.fitted_weights import SLACK, fitted_weights
from consensus.network.graphs import build_graph, edges_of, weight_matrix
from consensus.network.optimal_weights import optimal_weights
from consensus.vectorized.batched_runs import run_accelerated
from consensus.vectorized.runs import run_distributed
from scenarios.loader import load_scenario

#: The grid and the random geometric graph of 100 (the same kinds are checked at 12 and 20) run in the whole suite.
GRAPHS = [("cycle", 10), ("cycle", 100), ("path", 100), ("grid", 12), pytest.param("grid", 100, marks=pytest.mark.slow),
          ("random_geometric", 20), pytest.param("random_geometric", 100, marks=pytest.mark.slow), ("star", 7),
          ("complete", 6)]


@pytest.mark.parametrize("kind, n", GRAPHS)
def test_the_weights_run_keep_the_spectrum_inside_metropolis_interval(kind, n):
    graph = build_graph(kind, n, seed=0)
    table = fitted_weights(edges_of(graph), n)
    lam = np.linalg.eigvalsh(weight_matrix(graph, kind="optimal"))
    lam_m = np.linalg.eigvalsh(weight_matrix(graph, kind="metropolis"))
    lam_f = np.linalg.eigvalsh(optimal_weights(edges_of(graph), n).matrix())
    assert lam[0] >= lam_m[0] - SLACK and lam[-2] <= lam_m[-2] + SLACK
    fastest_fits = lam_f[0] >= lam_m[0] - SLACK and lam_f[-2] <= lam_m[-2] + SLACK
    if fastest_fits:  # then the fastest-mixing weights run, bit for bit
        assert table.values == optimal_weights(edges_of(graph), n).values
    else:  # else Metropolis', bit for bit, and the summary's message says so
        assert np.array_equal(weight_matrix(graph, kind="optimal"), weight_matrix(graph, kind="metropolis"))
        assert table.message.startswith("network.weights: the fastest-mixing weights") and lam_f[0] < lam_m[0] - 1e-9


def test_the_complete_graph_runs_its_fastest_mixing_weights():
    # 1/n on every edge (to 2^-30): W = 11^T / n, both rules agree (every eigenvalue but the 1 is 0)
    edges = edges_of(build_graph("complete", 5, seed=0))
    table = fitted_weights(edges, 5)
    assert table.values == optimal_weights(edges, 5).values and table.message == ""
    assert max(abs(v - 0.2) for v in table.values) <= 2.0 ** -31


def _first(history):
    below = np.nonzero(np.asarray(history.optimality_error) < 1e-6)[0]
    return int(below[0]) if len(below) else None


def _steps(name, sets, steps):
    sc = load_scenario(name, sets)
    law, s0, graph = sc.law(), sc.positions, sc.graph()
    out = {}
    for weights in ("metropolis", "optimal"):
        out["dac", weights] = _first(run_distributed(law, s0, graph, steps, weights=weights, tolerance=1e-9))
        out["accelerated", weights] = _first(run_accelerated(law, s0, graph, steps, weights=weights,
                                                             tolerance=1e-9))
    return out


def _check(out):
    for estimator in ("dac", "accelerated"):
        plain, fast = out[estimator, "metropolis"], out[estimator, "optimal"]
        assert plain is not None and fast is not None, out   # both converge
        assert fast <= plain, out


def test_ring_of_10_at_one_round_a_step_optimal_is_never_slower():
    # the fastest-mixing weights took dac past 3,000 steps here (not converged) and accelerated 104 steps
    # against 102 with Metropolis weights
    _check(_steps("swarm-uav-ugv-ring-3d", ["network.rounds_per_step=1"], 2000))


@pytest.mark.slow
@pytest.mark.parametrize("graph", ["cycle", "path", "grid", "random_geometric"])
def test_graphs_of_100_at_one_round_a_step_optimal_is_never_slower(graph):
    # benchmarks/faster_study.toml at n = 100 (docs/estimators.md): with the fastest-mixing weights dac did
    # not converge on the cycle, the path and the grid, and accelerated took 709 steps against 502 on the cycle
    _check(_steps("benchmarks/faster_study.toml", [f"network.graph={graph}", "sensors.n=100", "control.k_I=1",
                                                   "control.step=0.02"], 3000))
