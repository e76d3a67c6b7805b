"""The vectorized "accelerated" and "finite_time" estimators and "optimal" weights against the reference runners."""

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.engines.vectorized import run_vectorized
from agents.results.summary import build_summary
from consensus import vectorized
from consensus.estimators.accelerated import run_accelerated
from consensus.estimators.dac import run_distributed
from consensus.estimators.finite_time import run_finite_time
from consensus.network.graphs import build_graph
from scenarios import ScenarioError, load_scenario

#: The path and the grid (more sparse graphs of even degrees, like the cycle) run in the whole suite.
GRAPHS = ["cycle", pytest.param("path", marks=pytest.mark.slow), pytest.param("grid", marks=pytest.mark.slow),
          "random_geometric", "complete"]
STEPS = 30


def _case(name="swarm-uav-ugv-ring-3d", kind="cycle"):
    sc = load_scenario(name)
    return sc.law(), sc.positions, build_graph(kind, sc.n, seed=3, radius=0.6)


def _same(ours, theirs, measures_exact=True):
    """Positions, G_hat and every measure are the reference's bits (the vectorized dac takes
    its measures from G = sum_i phi_i: the same up to round-off, one ulp per step)."""
    assert ours.steps == theirs.steps == STEPS
    assert ours.stored_steps.tolist() == list(range(STEPS + 1))
    np.testing.assert_array_equal(ours.positions, theirs.positions)
    np.testing.assert_array_equal(ours.G_hat, theirs.G_hat)
    for key in ("objective", "optimality_error", "constraint_residual"):
        if measures_exact:
            np.testing.assert_array_equal(getattr(ours, key), getattr(theirs, key))
        else:
            scale = np.abs(theirs.objective).max()
            np.testing.assert_allclose(getattr(ours, key), getattr(theirs, key), rtol=0, atol=STEPS * 1e-16 * scale)


@pytest.mark.parametrize("weights", ["metropolis", "optimal"])
@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("kind", GRAPHS)
def test_accelerated_is_the_reference_bit_for_bit(kind, m, weights):
    law, s0, graph = _case(kind=kind)
    _same(vectorized.run_accelerated(law, s0, graph, STEPS, rounds_per_step=m, weights=weights),
          run_accelerated(law, s0, graph, STEPS, rounds_per_step=m, weights=weights))


@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("kind", GRAPHS)
def test_dac_with_optimal_weights_is_the_reference_bit_for_bit(kind, m):
    law, s0, graph = _case(kind=kind)
    _same(vectorized.run_distributed(law, s0, graph, STEPS, rounds_per_step=m, weights="optimal"),
          run_distributed(law, s0, graph, STEPS, rounds_per_step=m, weights="optimal"), measures_exact=False)


@pytest.mark.parametrize("weights", ["metropolis", "optimal"])
@pytest.mark.parametrize("kind", GRAPHS)
def test_finite_time_is_the_reference_bit_for_bit(kind, weights):
    law, s0, graph = _case(kind=kind)
    _same(vectorized.run_finite_time(law, s0, graph, STEPS, weights=weights),
          run_finite_time(law, s0, graph, STEPS, weights=weights))


def test_a_given_momentum_and_a_2d_constraint_are_the_reference_bit_for_bit():
    law, s0, graph = _case("swarm-ellipse-path-2d", "path")
    _same(vectorized.run_accelerated(law, s0, graph, STEPS, rounds_per_step=2, momentum=0.5),
          run_accelerated(law, s0, graph, STEPS, rounds_per_step=2, momentum=0.5))
    _same(vectorized.run_finite_time(law, s0, graph, STEPS), run_finite_time(law, s0, graph, STEPS))


def test_finite_time_estimates_are_the_placements_G_and_accelerated_keeps_the_sum():
    """Theory: after the K rounds every G_hat_i is G of the placement (p(W) = 11^T / n);
    the heavy ball keeps sum_i x_i = sum_i phi_i, so the mean of the G_hat_i is G."""
    law, s0, graph = _case(kind="grid")
    for run in (vectorized.run_finite_time, vectorized.run_accelerated):
        history = run(law, s0, graph, STEPS)
        G = np.array([law.G(s) for s in history.positions])
        scale = np.abs(G).max()
        mean = history.G_hat.mean(axis=1)
        np.testing.assert_allclose(mean, G, atol=1e-12 * scale)
        if run is vectorized.run_finite_time:
            np.testing.assert_allclose(history.G_hat[1:], np.broadcast_to(G[1:, None], history.G_hat[1:].shape),
                                       atol=1e-11 * scale)
    assert history.consensus_error[-1] < history.consensus_error[0]


def test_every_thins_the_stored_rows_not_the_measures():
    law, s0, graph = _case()
    full = vectorized.run_accelerated(law, s0, graph, STEPS)
    thin = vectorized.run_accelerated(law, s0, graph, STEPS, every=7)
    assert thin.stored_steps.tolist() == [0, 7, 14, 21, 28, 30]
    np.testing.assert_array_equal(thin.positions, full.positions[thin.stored_steps])
    np.testing.assert_array_equal(thin.optimality_error, full.optimality_error)
    np.testing.assert_array_equal(thin.consensus_error, full.consensus_error)


def test_the_tolerance_stops_at_the_reference_step():
    law, s0, graph = _case()
    kwargs = {"rounds_per_step": 4, "tolerance": 1e-3}
    ours = vectorized.run_accelerated(law, s0, graph, 2000, **kwargs)
    theirs = run_accelerated(law, s0, graph, 2000, **kwargs)
    assert 0 < ours.steps == theirs.steps < 2000
    np.testing.assert_array_equal(ours.positions[-1], theirs.positions[-1])


@pytest.mark.parametrize("name, sets", [
    ("swarm-uav-ugv-ring-3d", ["network.estimator=accelerated"]),
    pytest.param("swarm-uav-ugv-ring-3d", ["network.estimator=accelerated", "network.weights=optimal",   # as on the
                                           "network.rounds_per_step=1"], marks=pytest.mark.slow),     # path below
    ("swarm-uav-ugv-ring-3d", ["network.estimator=finite_time", "network.rounds_per_step=5"]),
    ("swarm-uav-ugv-ring-3d", ["network.estimator=dac", "network.weights=optimal"]),
    ("swarm-grid-3d-n12", ["network.estimator=accelerated", "network.rounds_per_step=1"]),
    ("swarm-star-ellipse-2d-n7", ["network.estimator=finite_time", "network.rounds_per_step=2"]),
    ("swarm-ellipse-path-2d", ["network.estimator=accelerated", "network.weights=optimal", "network.rounds_per_step=1"]),
])
def test_the_engine_ends_as_the_reference_does(name, sets):
    scenario = load_scenario(name, ["control.steps=250", *sets])
    ref, vec = build_summary(run_reference(scenario)), build_summary(run_vectorized(scenario))
    assert vec["engine"] == "vectorized" and vec["status"] == ref["status"] == "completed"
    assert vec["steps"] == ref["steps"] and vec["network"] == ref["network"]
    assert ref["steps_to_1e-6"] is not None and abs(vec["steps_to_1e-6"] - ref["steps_to_1e-6"]) <= 1
    scale = max(abs(ref["lower_bound"]), 1.0)
    assert abs(vec["final"]["optimality_error"] - ref["final"]["optimality_error"]) <= 1e-9 * scale
    np.testing.assert_array_equal(vec["final"]["positions"], ref["final"]["positions"])


def test_what_the_reference_refuses_stays_refused():
    with pytest.raises(ScenarioError, match="network.estimator: 'accelerated' does not run with a \\[faults\\]"):
        load_scenario("faults-cycle10-kill", ["network.estimator=accelerated"])
    with pytest.raises(ScenarioError, match="network.weights: 'optimal' is not available with estimator 'flow'"):
        load_scenario("swarm-uav-ugv-ring-3d", ["network.weights=optimal", "network.estimator=flow"])


@pytest.mark.parametrize("sets", [["network.estimator=accelerated"],
                                  ["network.estimator=finite_time", "network.rounds_per_step=5"]])
def test_a_run_that_diverges_stops_where_the_reference_stops(sets):
    scenario = load_scenario("swarm-uav-ugv-ring-3d", ["control.step=50", "control.steps=200", *sets])
    ref, vec = build_summary(run_reference(scenario)), build_summary(run_vectorized(scenario))
    assert ref["status"] == vec["status"] == "failed" and ref["reason"].startswith("diverged at step")
    assert (vec["reason"], vec["steps"]) == (ref["reason"], ref["steps"])
