"""The reference engine: which law runs as the swarm, the baseline, tolerance and timing."""

import time

import numpy as np
import pytest

from agents.engines import reference
from agents.engines.reference import run_reference
from consensus.estimators.dac import run_distributed
from consensus.problem.law import run_all_to_all
from scenarios import load_scenario

CYCLE = ['network.graph="cycle"', 'network.estimator="dac"']


def _slowed(run, seconds):
    """Return ``run`` made to take at least ``seconds`` longer (a known share of the wall time)."""
    def slow(*args, **kw):
        out = run(*args, **kw)
        time.sleep(seconds)
        return out
    return slow


def test_without_network_the_swarm_is_the_all_to_all_run(monkeypatch):
    sc = load_scenario("fig4a-ellipse-2d-n2", ["control.steps=200"])
    monkeypatch.setattr(reference, "_run_swarm", _slowed(reference._run_swarm, 0.3))
    t0 = time.perf_counter()
    result = run_reference(sc)
    outer = time.perf_counter() - t0
    assert result.engine == "reference" and result.status == "completed"
    assert result.baseline is result.swarm and result.swarm.G_hat is None
    expected = run_all_to_all(sc.law(), sc.positions, 200)
    np.testing.assert_array_equal(result.swarm.positions, expected.positions)
    # wall_s is the swarm's run: at least its 0.3 s, at most the whole call; 200 steps in it.
    wall = result.timing["wall_s"]
    assert 0.3 <= wall <= outer
    assert 200 / outer <= result.timing["rounds_per_s"] <= 200 / 0.3


def test_rk4_scenario_runs_rk4():
    sc = load_scenario("fig4a-ellipse-2d-n2", ["control.steps=50", 'control.integrator="rk4"'])
    expected = run_all_to_all(sc.law(), sc.positions, 50, integrator="rk4")
    np.testing.assert_array_equal(run_reference(sc).swarm.positions, expected.positions)


@pytest.mark.slow
def test_with_network_the_swarm_is_distributed_and_the_baseline_all_to_all(monkeypatch):
    sc = load_scenario("fig4c-ellipse-2d-n4", CYCLE + ["network.rounds_per_step=2", "control.steps=300"])
    monkeypatch.setattr(reference, "_run_swarm", _slowed(reference._run_swarm, 0.5))
    monkeypatch.setattr(reference, "_run_baseline", _slowed(reference._run_baseline, 0.3))
    t0 = time.perf_counter()
    result = run_reference(sc)
    outer = time.perf_counter() - t0
    assert result.status == "completed"
    expected = run_distributed(sc.law(), sc.positions, sc.graph(), 300, rounds_per_step=2)
    np.testing.assert_array_equal(result.swarm.positions, expected.positions)
    np.testing.assert_array_equal(result.swarm.G_hat, expected.G_hat)
    np.testing.assert_array_equal(result.baseline.positions,
                                  run_all_to_all(sc.law(), sc.positions, 300).positions)
    # wall_s is the swarm's run (its 0.5 s at least), not the baseline's (its 0.3 s are outside);
    # a round is one of 300 steps x 2 consensus rounds.
    wall, timing = result.timing["wall_s"], result.timing
    assert 0.5 <= wall <= outer - 0.3 and 0.3 <= timing["baseline_wall_s"] <= outer - wall
    assert 600 / (outer - 0.3) <= timing["rounds_per_s"] <= 600 / 0.5


def test_complete_graph_with_two_rounds_is_the_baseline_one_step_behind():
    sc = load_scenario("fig5a-altitude-3d-n3", ['network.graph="complete"', "network.rounds_per_step=2", 'network.estimator="dac"',
                                                 "control.steps=200"])
    result = run_reference(sc)
    # Step 0 has no inter-sensor force: each G_hat_i holds only its own term.
    np.testing.assert_allclose(result.swarm.positions[1], result.swarm.positions[0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(result.swarm.positions[1:], result.baseline.positions[:-1],
                               rtol=1e-12, atol=1e-12)


def test_max_degree_weights_are_used_when_asked():
    # Degrees 1, 3, 2, 2: edge (2, 3) weighs 1/3 (Metropolis) or 1/4 (max degree).
    sc = load_scenario("fig4c-ellipse-2d-n4", ['network.graph="edges"', "network.edges=[[0,1],[1,2],[2,3],[1,3]]",
                                                'network.weights="max_degree"', "control.steps=50"])
    expected = run_distributed(sc.law(), sc.positions, sc.graph(), 50, weights="max_degree")
    np.testing.assert_array_equal(run_reference(sc).swarm.G_hat, expected.G_hat)
    metropolis = run_distributed(sc.law(), sc.positions, sc.graph(), 50)
    assert not np.array_equal(expected.G_hat, metropolis.G_hat)


@pytest.mark.slow
def test_distributed_tolerance_stops_at_the_first_converged_step_without_changing_steps():
    tol = 1e-9
    sc = load_scenario("fig4b-ellipse-2d-n3", CYCLE + [f"control.tolerance={tol}"])
    short = run_reference(sc).swarm
    full = run_distributed(sc.law(), sc.positions, sc.graph(), 1500)
    done = (full.optimality_error < tol) & (full.constraint_residual < tol)
    k = int(np.argmax(done))
    assert done.any() and 0 < short.steps == k < 1500
    np.testing.assert_array_equal(short.positions, full.positions[:k + 1])
    np.testing.assert_array_equal(short.G_hat, full.G_hat[:k + 1])


def test_a_diverging_run_is_failed_with_a_reason():
    result = run_reference(load_scenario("fig4b-ellipse-2d-n3", ["control.step=50", "control.steps=40"]))
    assert result.status == "failed"
    assert result.reason.startswith("diverged at step") and "control.step" in result.reason


def test_zero_steps_is_a_completed_run_of_the_initial_placement():
    sc = load_scenario("fig4b-ellipse-2d-n3", CYCLE + ["control.steps=0"])
    result = run_reference(sc)
    assert result.status == "completed" and result.swarm.steps == 0
    np.testing.assert_array_equal(result.swarm.positions[0], sc.positions)
    assert result.timing["rounds_per_s"] is None
