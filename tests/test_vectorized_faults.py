"""Vectorized flow and faults against consensus.faults.runs.run_with_faults; loss draws on arrays."""

import numpy as np
import pytest

from consensus.faults.runs import run_with_faults as reference_faults
from consensus.faults.loss import loss_draw
from consensus.network.graphs import GraphError, build_graph
from consensus.problem.law import Law
from consensus.problem.potentials import Altitude
from consensus.vectorized import run_flow, run_with_faults


def _problem(n, k=0):
    rng = np.random.default_rng(np.random.SeedSequence(99, spawn_key=(k,)))
    s0 = rng.uniform(-6.0, 6.0, (n, 3))
    law = Law(p=np.array([0.2, -0.1, 0.3]), c=rng.uniform(0.6, 1.4, n),
              potential=Altitude(tuple(rng.uniform(0.0, 4.0, n))), k_I=2.0, h=0.05)
    return law, s0


def _assert_same(ours, theirs):
    assert np.array_equal(ours.positions, theirs.positions)
    assert np.array_equal(ours.G_hat, theirs.G_hat)
    assert np.array_equal(ours.alive, theirs.alive)
    assert ours.lost == theirs.lost
    for name in ("objective", "optimality_error", "constraint_residual", "consensus_error"):
        np.testing.assert_allclose(getattr(ours, name), getattr(theirs, name), rtol=1e-12, atol=1e-13)


def test_loss_draws_on_arrays_are_the_scalar_bits():
    rng = np.random.default_rng(5)
    receiver = rng.integers(0, 2 ** 62, 300)
    sender = np.concatenate([rng.integers(-50, 50, 150), rng.integers(0, 2 ** 40, 150)])
    got = loss_draw(2 ** 63 + 11, receiver, sender, 7, np.uint64(3))
    expected = [loss_draw(2 ** 63 + 11, int(a), int(b), 7, 3) for a, b in zip(receiver, sender)]
    assert got.shape == (300,) and np.array_equal(got, expected)
    assert np.array_equal(loss_draw(1, np.arange(4)[:, None], np.arange(3), 0, 0),
                          [[loss_draw(1, i, j, 0, 0) for j in range(3)] for i in range(4)])


def test_loss_draws_refuse_non_integer_arrays():
    with pytest.raises(ValueError, match="receiver"):
        loss_draw(0, np.array([1.5]), 2, 3, 4)


@pytest.mark.parametrize("kind, params", [("cycle", {}), ("grid", {}), ("random_geometric", {"radius": 0.6}),
                                          ("complete", {})])
@pytest.mark.parametrize("m", [1, 3])
def test_flow_without_faults_is_the_reference_bits(kind, params, m):
    law, s0 = _problem(10, k=m)
    graph = build_graph(kind, 10, seed=2, **params)
    theirs = reference_faults(law, s0, graph, 30, rounds_per_step=m, estimator="flow")
    _assert_same(run_flow(law, s0, graph, 30, rounds_per_step=m), theirs)


@pytest.mark.parametrize("estimator", ["flow", "dac"])
@pytest.mark.parametrize("kind", ["grid", "complete"])
def test_loss_and_crashes_are_the_reference_bits(estimator, kind):
    law, s0 = _problem(10, k=7)
    graph = build_graph(kind, 10, seed=2)
    args = dict(rounds_per_step=3, estimator=estimator, departures={3: 8, 5: 19}, loss=0.25, seed=11)
    theirs = reference_faults(law, s0, graph, 35, **args)
    ours = run_with_faults(law, s0, graph, 35, **args)
    assert theirs.lost > 0 and not theirs.alive[-1, 3] and theirs.alive[8, 5]
    _assert_same(ours, theirs)


def test_every_keeps_alive_and_measures_per_step():
    law, s0 = _problem(8, k=8)
    graph = build_graph("cycle", 8, seed=0)
    args = dict(rounds_per_step=2, departures={2: 6}, loss=0.1, seed=3)
    theirs = reference_faults(law, s0, graph, 17, **args)
    ours = run_with_faults(law, s0, graph, 17, every=4, **args)
    rows = [0, 4, 8, 12, 16, 17]
    assert ours.stored().tolist() == rows
    assert np.array_equal(ours.positions, theirs.positions[rows])
    assert np.array_equal(ours.G_hat, theirs.G_hat[rows])
    assert np.array_equal(ours.alive, theirs.alive) and len(ours.consensus_error) == 18


def test_a_departure_that_splits_the_survivors_fails_as_the_reference():
    law, s0 = _problem(8, k=9)
    graph = build_graph("cycle", 8, seed=0)
    args = dict(departures={1: 3, 5: 4})
    with pytest.raises(GraphError) as theirs:
        reference_faults(law, s0, graph, 10, **args)
    with pytest.raises(GraphError) as ours:
        run_with_faults(law, s0, graph, 10, **args)
    assert str(ours.value) == str(theirs.value)


def test_an_unknown_estimator_is_refused():
    law, s0 = _problem(4)
    with pytest.raises(ValueError, match="estimator"):
        run_with_faults(law, s0, build_graph("cycle", 4, seed=0), 3, estimator="push_sum")
