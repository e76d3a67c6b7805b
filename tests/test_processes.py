"""The processes engine (real processes, real Zenoh on 127.0.0.1) against theory and the reference."""

import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.results.summary import consensus_errors, steps_to
from consensus.network.graphs import rho, weight_matrix
from consensus.problem.law import run_all_to_all
from scenarios import load_scenario
from swarm_util import completed as _completed
from swarm_util import explain, make_scenario, random_positions, rel_error

EPS = np.finfo(float).eps


SLOW = pytest.mark.slow
GRAPHS = [
    ("cycle", {}),
    ("path", {}),
    ("star", {}),
    ("grid", {"rows": 2, "cols": 3}),
    ("random_geometric", {"radius": 0.8}),
]


@pytest.mark.slow
@pytest.mark.parametrize("graph, params", GRAPHS, ids=[g for g, _ in GRAPHS])
def test_static_average_consensus_contracts_by_rho_and_keeps_the_average(graph, params):
    # k_I so small that no sensor moves: the rounds are plain average consensus of phi_i.
    n, steps = 6, 25
    sc = make_scenario(f"static-{graph}", random_positions(n, 3, seed=11), [0.0, 0.0, 0.0],
                       control={"k_I": 1e-300, "steps": steps},
                       network={"graph": graph, **params, "timeout_s": 20.0, "estimator": "dac"})
    result = _completed(run_processes(sc, quiet=True))
    hist = result.swarm
    assert hist.steps == steps
    assert np.array_equal(hist.positions[-1], hist.positions[0])
    assert np.array_equal(hist.G_hat, run_reference(sc).swarm.G_hat)      # bit for bit (docs)
    X = hist.G_hat.reshape(steps + 1, n, -1) / n
    mean = X.mean(axis=1)
    assert np.max(np.abs(mean - mean[0])) <= 1e-12 * np.max(np.abs(mean[0]))
    r = rho(weight_matrix(sc.graph()))
    e = np.linalg.norm(X - mean[:, None, :], axis=(1, 2))
    assert (e[1:] <= r * e[:-1] * (1 + 1e-9) + 1e-15).all(), (r, e[1:] / e[:-1])
    assert e[-1] < 0.5 * e[0]


#: The cycle stays in the quick suite (-m "not slow"), the one processes-engine run there.
CASES = [
    # (graph, params, rounds_per_step, dim, constraint)
    pytest.param("cycle", {}, 1, 3, "altitude", id="cycle"),
    pytest.param("grid", {"rows": 2, "cols": 3}, 2, 2, "ellipse", id="grid", marks=SLOW),
    pytest.param("random_geometric", {"radius": 0.7}, 3, 3, "none", id="random_geometric", marks=SLOW),
]


def _case_scenario(graph, params, m, dim, constraint, steps=120):
    n = 6
    s0 = random_positions(n, dim, seed=5)
    kw = {}
    if constraint == "altitude":
        kw = {"constraint": {"kind": "altitude"}, "altitudes": [0.0, 2.0, 4.0, 0.0, 3.0, 5.0]}
    elif constraint == "ellipse":
        kw = {"constraint": {"kind": "ellipse", "center": [0.0, 0.0], "semi_axes": [5.0, 4.0]}}
    return make_scenario(f"exact-{graph}", s0, [0.3, -0.2, 0.1][:dim],
                         control={"k_I": 2.0, "step": 0.05, "steps": steps},
                         network={"graph": graph, **params, "rounds_per_step": m, "timeout_s": 20.0,
                                  "estimator": "dac"}, **kw)


@pytest.mark.parametrize("graph, params, m, dim, constraint", CASES)
def test_processes_reproduce_the_reference_distributed_run(graph, params, m, dim, constraint):
    sc = _case_scenario(graph, params, m, dim, constraint)
    ref = run_reference(sc)
    got = _completed(run_processes(sc, quiet=True))
    # Bit for bit (docs): positions and every G_hat_i; the baseline is the same code in the monitor.
    assert np.array_equal(ref.swarm.positions, got.swarm.positions), explain(got)
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat), explain(got)
    assert np.array_equal(ref.baseline.positions, got.baseline.positions)
    assert np.array_equal(ref.swarm.optimality_error, got.swarm.optimality_error)
    assert got.extra["messages"]["dropped_total"] == 0
    # the run did move: the comparison is not of two initial placements
    assert rel_error(ref.swarm.positions[0], ref.swarm.positions[-1]) > 1e-3


@pytest.mark.slow
def test_all_to_all_processes_reproduce_run_all_to_all():
    sc = load_scenario("fig5b-altitude-3d-n4", ["control.steps=400"])
    assert sc.all_to_all
    got = _completed(run_processes(sc, quiet=True))
    base = run_all_to_all(sc.law(), sc.positions, 400)
    assert got.swarm.G_hat is None
    # Round-off only (docs): the agents sum G term by term and take the one-sensor force,
    # euler_step is vectorised. At most one ulp per step, never contracted: 400 eps
    # (measured 1.5e-15, about 7 eps).
    assert rel_error(base.positions, got.swarm.positions) <= 400 * EPS, explain(got)
    assert np.array_equal(base.positions, got.baseline.positions)  # the monitor runs run_all_to_all
    assert got.swarm.optimality_error[-1] < 1e-3 * got.swarm.optimality_error[0]


def test_rk4_on_the_processes_engine_is_refused_naming_the_key():
    sc = load_scenario("fig5b-altitude-3d-n4", ["control.integrator=rk4"])
    with pytest.raises(ValueError, match="control.integrator"):
        run_processes(sc, quiet=True)


@pytest.mark.slow
def test_complete_graph_with_two_rounds_is_the_all_to_all_run_one_step_behind():
    # No constraint: step 0 (only the own term in G_hat) does not move anyone.
    n, steps = 5, 60
    sc = make_scenario("complete-m2", random_positions(n, 3, seed=3), [0.0, 0.0, 0.0],
                       control={"k_I": 1.0, "step": 0.05, "steps": steps},
                       network={"graph": "complete", "rounds_per_step": 2, "timeout_s": 20.0,
                                "estimator": "dac"})
    base = run_all_to_all(sc.law(), sc.positions, steps - 1)
    ref, got = run_reference(sc), _completed(run_processes(sc, quiet=True))
    assert np.array_equal(ref.swarm.positions, got.swarm.positions), explain(got)
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat)
    s = got.swarm.positions
    assert np.array_equal(s[1], s[0])
    # Two rounds of 1/n weights average exactly up to round-off (other sums than G's):
    # at most one ulp per step (measured 1.6e-15).
    assert rel_error(base.positions, s[1:]) <= steps * EPS
    assert base.optimality_error[-1] < 0.1 * base.optimality_error[0]


@pytest.mark.slow
def test_tolerance_stops_at_the_same_step_as_the_reference():
    sc = load_scenario("swarm-ellipse-path-2d", ["control.tolerance=1e-7"])
    ref = run_reference(sc)
    got = _completed(run_processes(sc, quiet=True))
    assert 0 < ref.swarm.steps < sc["control"]["steps"]
    assert got.swarm.steps == ref.swarm.steps, explain(got)
    assert np.array_equal(ref.swarm.positions, got.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat)


SHIPPED = ["swarm-uav-ugv-ring-3d", "swarm-ellipse-path-2d", "swarm-grid-3d-n12",
           "swarm-star-ellipse-2d-n7", "swarm-rgg-3d-n30"]


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_swarm_scenario_converges_on_the_processes_engine(name):
    sc = load_scenario(name)
    assert sc.name == name and not sc.all_to_all
    result = _completed(run_processes(sc, quiet=True))
    hist = result.swarm
    assert hist.steps == sc["control"]["steps"]
    ref = run_reference(sc)
    assert np.array_equal(ref.swarm.positions, hist.positions) and np.array_equal(ref.swarm.G_hat, hist.G_hat)
    assert hist.optimality_error[-1] < 1e-8
    assert consensus_errors(hist, sc.law())[-1] < 1e-8
    ours, theirs = steps_to(hist), steps_to(result.baseline)
    assert ours is not None and theirs is not None
    assert ours <= 1.25 * theirs
