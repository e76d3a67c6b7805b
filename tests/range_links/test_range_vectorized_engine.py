"""Range links on the vectorized engine against the reference engine: the same bits, links,
counts and verdicts (a crash, loss, a split, the spacing filter, the shipped range scenarios)."""

import numpy as np
import pytest


def _engines(sc):
    from agents.engines.reference import run_reference
    from agents.engines.vectorized import run_vectorized

    return run_reference(sc), run_vectorized(sc)


@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_the_vectorized_engine_is_the_reference_engine_bit_for_bit(estimator):
    from test_range_reference import moving_swarm

    ref, vec = _engines(moving_swarm(estimator, keep_connected=False, steps=60))
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    a, b = ref.swarm, vec.swarm
    assert a.links.changes() >= 50
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.G_hat, b.G_hat)
    assert np.array_equal(a.links.pairs, b.links.pairs) and np.array_equal(a.links.steps, b.links.steps)
    assert a.links.summary_fields() == b.links.summary_fields()
    assert np.array_equal(a.messages_sent, b.messages_sent) and np.array_equal(a.bytes_sent, b.bytes_sent)


@pytest.mark.slow
def test_a_crash_loss_and_a_split_as_the_reference_engine():
    from test_range_reference import moving_swarm

    for sc in (moving_swarm(keep_connected=False, steps=60, faults={"crashes": [{"agent": 4, "step": 20}]}),
               moving_swarm("dac", keep_connected=False, steps=40, faults={"loss": 0.2}),
               moving_swarm(keep_connected=False, steps=40, faults={"loss": 0.2, "crashes": [{"agent": 7, "step": 9}]}),
               moving_swarm(radius=2.0, keep_connected=False, steps=300)):
        ref, vec = _engines(sc)
        assert (ref.status, ref.reason, ref.swarm.lost) == (vec.status, vec.reason, vec.swarm.lost)
        assert np.array_equal(ref.swarm.positions, vec.swarm.positions)
        assert np.array_equal(ref.swarm.G_hat, vec.swarm.G_hat)
        assert np.array_equal(ref.swarm.links.steps, vec.swarm.links.steps)
        assert np.array_equal(ref.swarm.alive, vec.swarm.alive)
    assert vec.status == "failed" and vec.reason.startswith("the range graph split at step ")


@pytest.mark.parametrize("estimator", ["dac", pytest.param("flow", marks=pytest.mark.slow)])  # flow: whole suite
def test_the_spacing_filter_on_the_vectorized_engine_is_the_reference_s(estimator):
    from test_range_reference import moving_swarm

    # radius 2: without the filter this swarm splits (test_a_crash_loss_and_a_split_as_the_reference_engine),
    # at step 8-10; 150 steps hold every link change of 300 steps but one (dac 166 of 167, flow 224 of 224)
    ref, vec = _engines(moving_swarm(estimator, radius=2.0, keep_connected=True, steps=150))
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    a, b = ref.swarm, vec.swarm
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.G_hat, b.G_hat)
    assert np.array_equal(a.links.steps, b.links.steps)


@pytest.mark.slow
def test_the_shipped_range_scenarios_run_on_the_vectorized_engine_as_on_the_reference():
    from scenarios.loader import load_scenario

    for name, steps in (("range-safety-ellipse-2d-n3", 400), ("range-cluster-3d-n12", 200)):
        sc = load_scenario(name, [f"control.steps={steps}"])
        ref, vec = _engines(sc)
        assert ref.status == vec.status == "completed", (name, ref.reason, vec.reason)
        assert np.array_equal(ref.swarm.positions, vec.swarm.positions), name
        assert np.array_equal(ref.swarm.G_hat, vec.swarm.G_hat), name
