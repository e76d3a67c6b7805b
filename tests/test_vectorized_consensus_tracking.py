"""The vectorized consensus fusion (every sensor its own filter) against the reference runner, bit for bit."""

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.engines.vectorized import run_vectorized
from agents.results.summary import build_summary
from consensus.tracking.fusion import run_consensus_tracking as reference_run
from consensus.network.graphs import build_graph
from consensus.tracking.infofilter import contribution_i, fuse_i, predict_i
from consensus.tracking.ranging import measure_range
from consensus.tracking.central import noise_draws
from consensus.vectorized import run_consensus_tracking
from consensus.vectorized.infofilter import contributions, fuse_all, measure_ranges, predict_all
from scenarios import ScenarioError, load_scenario
from scenarios.tracking_schema import tracking_spec
from swarm_util import read_summary, swarm

FIELDS = ("positions", "G_hat", "sensor_estimate", "sensor_P", "sensor_steering", "estimate", "P", "steering",
          "measured_from", "optimality_error", "alive", "truth", "t")


def _runs(sets, kind=None, **options):
    """Return (reference record, vectorized record) of consensus-tracking-cycle8 with ``sets``."""
    sc = load_scenario("consensus-tracking-cycle8", ["tracking.duration=2", *sets])
    spec, net = tracking_spec(sc), sc["network"]
    law = sc.law(p=spec.initial_estimate)
    graph = sc.graph() if kind is None else build_graph(kind, sc.n, seed=2, radius=0.7)
    args = (law, sc.positions, graph, spec.motion, noise_draws(sc.seed, sc.n, spec.steps),
            np.array(sc["sensors"]["sigmas"], dtype=float), spec.initial_estimate, spec.initial_covariance)
    kwargs = {"dt": spec.dt, "q": spec.process_noise, "gradient_steps": spec.gradient_steps,
              "rounds_per_step": net["rounds_per_step"], "weights": net["weights"], "estimator": net["estimator"],
              **options}
    return reference_run(*args, **kwargs), run_consensus_tracking(*args, **kwargs)


def _same(ours, theirs):
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(ours, field), getattr(theirs, field), err_msg=field)
    assert (ours.failure, ours.departures, ours.lost) == (theirs.failure, theirs.departures, theirs.lost)


@pytest.mark.parametrize("estimator", ["dac", "flow"])
@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("kind", ["cycle", pytest.param("path", marks=pytest.mark.slow),   # path, grid: sparse like
                                  pytest.param("grid", marks=pytest.mark.slow),             # the cycle; whole suite
                                  "random_geometric", "complete"])
def test_every_sensor_filter_is_the_reference_bit_for_bit(kind, m, estimator):
    theirs, ours = _runs([f"network.estimator={estimator}", f"network.rounds_per_step={m}"], kind)
    assert theirs.failure == "" and len(theirs.t) == 20
    _same(ours, theirs)


def test_several_gradient_steps_max_degree_weights_and_still_sensors():
    _same(*reversed(_runs(["tracking.gradient_steps_per_update=2", "network.rounds_per_step=2",
                           "network.weights=max_degree"], "random_geometric")))
    _same(*reversed(_runs(["network.estimator=flow"], moving=False)))


def test_crashes_and_lost_messages_with_flow():
    theirs, ours = _runs(["network.estimator=flow"], departures={3: 7, 4: 12}, loss=0.1, seed=4)
    assert theirs.departures == {3: 7, 4: 12} and theirs.lost > 0 and not theirs.alive[-1, [3, 4]].any()
    assert theirs.failure == "" and len(theirs.t) == 20
    _same(ours, theirs)


def test_a_survivors_graph_that_falls_apart_ends_the_run_as_on_the_reference():
    theirs, ours = _runs(["network.estimator=flow"], departures={1: 5, 5: 5})
    assert theirs.failure.startswith("time step 5: the survivors' graph is disconnected after sensor 5 left")
    _same(ours, theirs)


def test_the_stacked_filter_functions_are_the_per_sensor_ones_bit_for_bit():
    rng = np.random.default_rng(7)
    n, d = 300, 3
    x, s = 5.0 * rng.standard_normal((n, d)), 10.0 * rng.standard_normal((n, d))
    sigmas, z, p = 0.5 + rng.random(n), rng.standard_normal(n), rng.standard_normal(d)
    A = rng.standard_normal((n, d, d))
    P = A @ np.swapaxes(A, 1, 2) + np.eye(d)
    np.testing.assert_array_equal(predict_all(x, P, dt=0.1, q=4.0)[1], [predict_i(x[i], P[i], dt=0.1, q=4.0)[1]
                                                                     for i in range(n)])
    xv = np.concatenate([x, rng.standard_normal((n, d))], axis=1)
    B = rng.standard_normal((n, 2 * d, 2 * d))
    Pv = B @ np.swapaxes(B, 1, 2) + np.eye(2 * d)
    mine = predict_all(xv, Pv, dt=0.1, q=0.3, model="constant_velocity")
    theirs = [predict_i(xv[i], Pv[i], dt=0.1, q=0.3, model="constant_velocity") for i in range(n)]
    np.testing.assert_array_equal(mine[0], [a for a, _ in theirs])
    np.testing.assert_array_equal(mine[1], [b for _, b in theirs])
    m = measure_ranges(p, s, sigmas, z)
    np.testing.assert_array_equal(m, [measure_range(p, s[i], sigmas[i], z[i]) for i in range(n)])
    for xs, Ps in ((x, P), (xv, Pv)):                   # the random walk's state, then [p, v]
        c = contributions(xs, s, m, sigmas)
        np.testing.assert_array_equal(c, [contribution_i(xs[i], s[i], m[i], sigmas[i]) for i in range(n)])
        fused = fuse_all(xs, Ps, 0.3 * c, 8)
        theirs = [fuse_i(xs[i], Ps[i], 0.3 * c[i], 8) for i in range(n)]
        np.testing.assert_array_equal(fused[0], [a for a, _ in theirs])
        np.testing.assert_array_equal(fused[1], [b for _, b in theirs])


def _summaries(sets):
    scenario = load_scenario("consensus-tracking-cycle8", ["tracking.duration=6", *sets])
    return build_summary(run_reference(scenario)), build_summary(run_vectorized(scenario))


@pytest.mark.parametrize("sets", [[], ["network.estimator=flow", "faults.crashes=[{agent=3, step=30}]",
                                       "faults.loss=0.05"]])
def test_the_engine_reports_what_the_reference_reports(sets):
    ref, vec = _summaries(sets)
    assert vec["engine"] == "vectorized" and vec["status"] == ref["status"] == "completed"
    assert vec["tracking"]["fusion"] == "consensus" and vec["steps"] == ref["steps"]
    np.testing.assert_allclose(vec["final"]["positions"], ref["final"]["positions"], rtol=1e-9, atol=1e-9)
    for run in ("moving", "central", "stationary", "all_to_all"):
        for key, value in ref["tracking"][run].items():
            if isinstance(value, float) or (isinstance(value, list) and value and isinstance(value[0], float)):
                np.testing.assert_allclose(vec["tracking"][run][key], value, rtol=1e-9, err_msg=f"{run}.{key}")
            else:
                assert vec["tracking"][run][key] == value, f"{run}.{key}"
    assert len(vec["tracking"]["moving"]["per_sensor_rmse"]) == 8
    if "faults" in ref:
        assert vec["faults"]["departed"] == ref["faults"]["departed"]
        assert vec["faults"]["survivors"] == ref["faults"]["survivors"] == [0, 1, 2, 4, 5, 6, 7]
        assert vec["faults"]["dropped"] == ref["faults"]["dropped"] and ref["faults"]["dropped"]["lost"] > 0


def test_what_the_reference_refuses_stays_refused_with_its_message():
    scenario = load_scenario("consensus-tracking-cycle8", ["tracking.duration=1", "network.weights=optimal"])
    with pytest.raises(ValueError) as theirs:
        run_reference(scenario)
    with pytest.raises(ValueError) as ours:
        run_vectorized(scenario)
    assert str(ours.value) == str(theirs.value) and str(ours.value).startswith("network.weights:")
    with pytest.raises(ScenarioError, match="network.estimator: a consensus-tracking run supports 'dac' or 'flow'"):
        load_scenario("consensus-tracking-cycle8", ["network.estimator=accelerated"])


@pytest.mark.slow
def test_swarm_run_on_the_vectorized_engine_writes_the_folder(tmp_path):
    proc = swarm("run", "consensus-tracking-cycle8", "--engine", "vectorized", "--no-plots", "--quiet",
                 "--set", "tracking.duration=3", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    summary = read_summary(tmp_path)
    assert summary["engine"] == "vectorized" and summary["tracking"]["fusion"] == "consensus"
    assert len(summary["tracking"]["moving"]["per_sensor_rmse"]) == 8
    header = (tmp_path / "tracking.csv").read_text().splitlines()[0].split(",")
    assert "sensor7_z" in header and "disagreement" in header
