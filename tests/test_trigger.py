"""Event-triggered rounds (``network.trigger``): the sum invariant, the engines bit for bit, the counts."""

import networkx as nx
import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.engines.vectorized import run_vectorized
from agents.results.summary import build_summary
from consensus.estimators.base import Setup
from consensus.estimators.dac import DAC
from consensus.estimators.rounds import Rounds
from consensus.estimators.sparse import SparseEstimator, moved
from consensus.network.graphs import edges_of
from scenarios import load_scenario
from swarm_util import assert_refused, completed, turns

BASE = ["control.steps=80", "control.tolerance=0.0"]


def _scenario(*extra, name="swarm-ellipse-path-2d"):
    return load_scenario(name, [*BASE, *extra])


def test_the_trigger_compares_the_infinity_norm_of_the_change_with_the_last_message():
    assert not moved([1.0, -2.0], [1.0, -2.0], 0.0)          # nothing new: nothing sent, even at 0
    assert moved([1.0, -2.0], [0.0, 0.0], 5.0)               # the first message: the copy is zero
    assert not moved([1.0, -2.19], [1.0, -2.0], 0.1)         # 0.19 <= 0.1 * 2
    assert moved([1.0, -2.21], [1.0, -2.0], 0.1)             # 0.21 > 0.1 * 2


#: Each trigger once in the quick suite (the plain and the robust form taking turns), all six in the whole suite.
@pytest.mark.parametrize("trigger, robust", turns([1e-3, 0.05, 0.5], [False, True]))
def test_the_sum_of_the_states_follows_the_sum_of_the_local_terms_over_hundreds_of_rounds(trigger, robust):
    rng = np.random.default_rng(7)
    graph = nx.random_regular_graph(3, 12, seed=1)
    n, size = 12, 9
    setup = Setup(n=n, dim=3, edges=edges_of(graph), weights="metropolis", rounds_per_step=3, robust=robust)
    phi = rng.standard_normal((n, size))
    net = Rounds(SparseEstimator(DAC, trigger), graph, setup, None, phi.tolist())
    skipped = 0
    for k in range(150):  # 450 rounds, the local terms change every step
        new = phi + 0.05 * 0.96 ** k * rng.standard_normal((n, size))  # the swarm settles
        for i in range(n):
            net.nodes[i].inject(new[i].tolist(), phi[i].tolist())
        phi = new
        for r in range(3):
            before = net.traffic.bytes
            net.round(k, r, list(range(n)))
            skipped += (n * (40 + 8 * size) - (net.traffic.bytes - before)) // (40 + 8 * size)
        total = np.sum([node.x for node in net.nodes], axis=0)
        np.testing.assert_allclose(total, phi.sum(axis=0), rtol=0, atol=1e-12 * np.abs(phi).sum())
    assert skipped > 0  # some rounds were skipped: the invariant held through them


def test_trigger_zero_is_todays_run_bit_for_bit():
    for estimator in ("dac", "flow"):
        plain = run_reference(_scenario(f"network.estimator={estimator}"))
        zero = run_reference(_scenario(f"network.estimator={estimator}", "network.trigger=0"))
        assert np.array_equal(plain.swarm.positions, zero.swarm.positions)
        assert np.array_equal(plain.swarm.G_hat, zero.swarm.G_hat)
        assert np.array_equal(plain.swarm.bytes_sent, zero.swarm.bytes_sent)


#: Each scenario on one estimator in the quick suite (dac and flow taking turns), on both in the whole suite.
@pytest.mark.parametrize("name, extra, estimator", [
    pytest.param(name, extra, estimator, id=f"{label}-{estimator}", marks=() if k % 2 == j else pytest.mark.slow)
    for k, (label, name, extra) in enumerate([("path-2d", "swarm-ellipse-path-2d", []),
                                              ("ring-3d", "swarm-uav-ugv-ring-3d", []),
                                              ("rgg-3d", "swarm-rgg-3d-n30", ["network.rounds_per_step=1"])])
    for j, estimator in enumerate(["dac", "flow"])])
def test_the_vectorized_engine_gives_the_reference_bits(estimator, name, extra):
    sc = _scenario(f"network.estimator={estimator}", "network.trigger=0.01", *extra, name=name)
    ref, vec = run_reference(sc), run_vectorized(sc)
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    assert np.array_equal(ref.swarm.positions, vec.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, vec.swarm.G_hat)
    assert np.array_equal(ref.swarm.messages_sent, vec.swarm.messages_sent)
    assert np.array_equal(ref.swarm.bytes_sent, vec.swarm.bytes_sent)
    assert ref.swarm.bytes_sent[-1] < 0.9 * run_reference(_scenario(
        "network.estimator=dac", *extra, name=name)).swarm.bytes_sent[-1]  # fewer bytes than periodic dac


def test_a_path_of_three_with_a_trigger_never_met_sends_once_then_skips():
    # k_I so small that nobody moves: after round 0 (every copy starts at zero) no state moves by
    # more than 1e9 times its last message, so every later message is an empty one (0 bytes).
    sc = load_scenario("swarm-ellipse-path-2d", [
        "sensors.positions=[[4.0, 0.0], [3.2, 1.8], [1.4, 2.8]]", "control.k_I=1e-300", "control.steps=5",
        "control.tolerance=0.0", "network.rounds_per_step=2", "network.trigger=1e9"])
    for run in (run_reference, run_vectorized):
        swarm = run(sc).swarm
        assert np.array_equal(swarm.messages_sent, [0, 6, 12, 18, 24, 30])
        # step 1: round 0, 3 x (40 + 8 * 4); round 1 and every later one, 3 empty messages
        assert np.array_equal(swarm.bytes_sent, [0, 216, 216, 216, 216, 216])


def test_a_small_trigger_reaches_the_all_to_all_optimum():
    sc = load_scenario("swarm-ellipse-path-2d", ["control.tolerance=0.0", "network.trigger=1e-4",
                                                 "network.estimator=dac"])
    summary = build_summary(run_vectorized(sc))
    assert summary["final"]["optimality_error"] < 1e-7
    assert summary["network"]["bytes_to_1e-6"] is not None


@pytest.mark.parametrize("setting, key", [
    ("network.trigger=-0.1", "network.trigger"),
    ("network.estimator=\"accelerated\"", "network.trigger"),
])
def test_bad_values_name_the_key(setting, key, tmp_path, capsys):
    overrides = ["network.trigger=0.1", setting] if "trigger" not in setting else [setting]
    assert_refused("swarm-ellipse-path-2d", overrides, key, tmp_path / "out", capsys)


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_the_processes_engine_gives_the_reference_bits_and_counts(estimator):
    sc = _scenario(f"network.estimator={estimator}", "network.trigger=0.01", "control.steps=60")
    ref, proc = run_reference(sc), completed(run_processes(sc, quiet=True))
    assert np.array_equal(ref.swarm.positions, proc.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, proc.swarm.G_hat)
    assert np.array_equal(ref.swarm.messages_sent, proc.swarm.messages_sent)
    assert np.array_equal(ref.swarm.bytes_sent, proc.swarm.bytes_sent)
    full = 6 * 3 * 60 * (40 + 32)
    assert 0.1 * full < proc.swarm.bytes_sent[-1] < 0.9 * full  # some rounds skipped, some sent
    assert proc.swarm.bytes_sent[-1] % 72 == 0  # every message sent is a whole state, every skip empty
