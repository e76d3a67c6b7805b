"""Estimator "finite_time": exact averages after the graph's rounds; the all-to-all run one step behind."""

import numpy as np
import pytest

import consensus.estimators.finite_time as ft
from consensus.estimators.finite_time import finite_time_plan, finite_time_round, leja_order, plan_for, run_finite_time
from consensus.network.graphs import build_graph, edges_of, sensor_weights, weight_matrix
from consensus.problem.law import run_all_to_all
from fast_util import cycle_of_100
from scenarios.fields import ScenarioError
from scenarios.loader import dump_toml, load_scenario

RING = "swarm-uav-ugv-ring-3d"
GRAPHS = [
    ("cycle", 10, {}, 5),                  # eigenvalues 1/3 + 2/3 cos(2 pi k / 10): 6 distinct
    ("path", 10, {}, 9),                   # W = I - L / 3, L's n eigenvalues are distinct
    ("star", 10, {}, 2),                   # W = I - L / 10, L's eigenvalues {0, 1, 10}
    ("complete", 7, {}, 1),                # W = 11^T / n
    ("grid", 12, {}, None),
    ("random_geometric", 20, {"radius": 0.45}, None),
]


def _rounds(graph, weights, x, roots):
    """Run the per-sensor rounds for the given roots on x (list of lists); return an (n, 9) array."""
    local = sensor_weights(graph, weights)
    for root in roots:
        x = [finite_time_round(x[i], local[i][0], [(w, x[j]) for j, w in local[i][1].items()], root, 1.0 - root)
             for i in range(len(x))]
    return np.array(x)


@pytest.mark.parametrize("weights", ["metropolis", "optimal"])
@pytest.mark.parametrize("kind, n, params, expected", GRAPHS, ids=[g[0] for g in GRAPHS])
def test_exact_average_after_the_graph_s_rounds(kind, n, params, expected, weights):
    graph = build_graph(kind, n, seed=0, **params)
    plan = plan_for(edges_of(graph), n, weights)
    if expected is not None and weights == "metropolis":
        assert plan.rounds == expected
    rng = np.random.default_rng(np.random.SeedSequence(1, spawn_key=(n,)))
    x0 = rng.standard_normal((n, 9))
    out = _rounds(graph, weights, [list(r) for r in x0], plan.roots)
    np.testing.assert_allclose(out, np.broadcast_to(x0.mean(axis=0), out.shape), rtol=0,
                               atol=1e-13 * np.abs(x0).max())
    if expected is not None and plan.rounds > 1:  # a round less is far from the average
        # (not so on the larger graphs: there p without one factor is tiny on the whole spectrum)
        short = _rounds(graph, weights, [list(r) for r in x0], plan.roots[1:])
        assert np.abs(short - x0.mean(axis=0)).max() > 1e-3


def test_leja_order_is_what_keeps_it_exact():
    W = weight_matrix(build_graph("path", 50, seed=0))
    roots = finite_time_plan(W).roots
    x0 = np.random.default_rng(0).standard_normal((50, 1))

    def apply(order):
        x = x0
        for r in order:
            x = (W @ x - r * x) / (1 - r)
        return np.abs(x - x0.mean()).max()
    assert apply(roots) < 1e-12 and apply(sorted(roots)) > 1.0
    assert sorted(leja_order(roots)) == sorted(roots)


def test_size_limit_and_residual_guard_name_the_key(monkeypatch):
    W = weight_matrix(build_graph("path", 12, seed=0))
    with pytest.raises(ValueError, match="network.estimator: 'finite_time' is limited to 10"):
        finite_time_plan(W, max_nodes=10)
    monkeypatch.setattr(ft, "RESIDUAL_TOLERANCE", 0.0)
    with pytest.raises(ValueError, match="network.estimator: 'finite_time' is not exact"):
        finite_time_plan(W)


def test_ring_of_10_is_the_all_to_all_run_one_step_behind():
    sc = load_scenario(RING, ["network.estimator=finite_time", "network.rounds_per_step=5"])
    law = sc.law()
    assert law.potential.value(sc.positions) == 0.0   # the sensors start on their constraints
    base = run_all_to_all(law, sc.positions, 2000, tolerance=1e-6)
    h = run_finite_time(law, sc.positions, sc.graph(), 2000, rounds_per_step=5, tolerance=1e-6)
    assert h.steps == base.steps + 1 == 132
    first = [int(np.argmax(x.optimality_error < 1e-6)) for x in (base, h)]  # summary's steps_to_1e-6
    assert first[1] == first[0] + 1 == 109
    np.testing.assert_allclose(h.positions[1], sc.positions, rtol=0, atol=1e-14)  # V_E and V_I forces zero
    np.testing.assert_allclose(h.positions[1:], base.positions, rtol=0, atol=1e-10)
    for k in range(1, h.steps + 1):   # every estimate exact from step 1 on
        G = law.G(h.positions[k])
        np.testing.assert_allclose(h.G_hat[k], np.broadcast_to(G, h.G_hat[k].shape), rtol=0,
                                   atol=1e-13 * np.abs(G).max())


@pytest.mark.slow
def test_cycle_of_100_is_the_all_to_all_run_one_step_behind():
    law, s0, graph = cycle_of_100()
    base = run_all_to_all(law, s0, 2000, tolerance=1e-6).steps
    h = run_finite_time(law, s0, graph, 2000, tolerance=1e-6)
    assert plan_for(edges_of(graph), 100).rounds == 50 and h.steps == base + 1 == 350


def test_rounds_per_step_must_be_the_graph_s():
    sc = load_scenario(RING, ["network.estimator=finite_time", "network.rounds_per_step=5"])
    with pytest.raises(ValueError, match="5 rounds"):
        run_finite_time(sc.law(), sc.positions, sc.graph(), 1, rounds_per_step=4)
    with pytest.raises(ScenarioError, match="network.rounds_per_step: .* 5 rounds"):
        load_scenario(RING, ["network.estimator=finite_time"])   # the file says 4


def test_scenario_resolves_the_rounds_and_reloads(tmp_path):
    sc = load_scenario("fig5b-altitude-3d-n4", ["network.estimator=finite_time", "network.graph=path"])
    assert sc["network"]["rounds_per_step"] == 3
    path = tmp_path / "scenario.toml"
    path.write_text(dump_toml(sc.resolved))
    assert load_scenario(str(path)).resolved == sc.resolved
