"""A shaped trigger (``network.trigger_initial``, ``trigger_decay``, ``deadband``): the sum
invariant, the engines bit for bit, the silence after convergence, the errors."""

import math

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
from consensus.estimators.sparse import SparseEstimator, level, quiet_edge
from consensus.network.compress import parse_compress
from consensus.network.graphs import edges_of
from scenarios import load_scenario
from swarm_util import assert_refused, completed

SHAPED = ["network.trigger=1e-4", "network.trigger_initial=0.1", "network.trigger_decay=0.05",
          "network.deadband=1e-4"]


def _scenario(*extra, name="swarm-ellipse-path-2d", steps=80):
    return load_scenario(name, [f"control.steps={steps}", "control.tolerance=0.0", *extra])


def test_the_trigger_decays_from_eps_plus_c1_to_eps_and_the_deadband_compares_infinity_norms():
    assert level(1e-3, (0.0, 0.5, 0.0), 10) == 1e-3                       # no c1: the trigger itself
    assert level(1e-3, (0.2, 0.5, 0.0), 0) == 1e-3 + 0.2                  # round 0: eps + c1
    assert level(1e-3, (0.2, 0.5, 0.0), 4) == 1e-3 + 0.2 * math.exp(-2.0)
    # copies [1, -2] and [1, -2.19]: differ by 0.19, the larger copy's max is 2.19
    assert quiet_edge([0.0, 0.19], [1.0, -2.0], [1.0, -2.19], 0.1)        # 0.19 <= 0.1 * 2.19
    assert not quiet_edge([0.0, 0.23], [1.0, -2.0], [1.0, -2.23], 0.1)    # 0.23 > 0.223


@pytest.mark.parametrize("compress", ["none", "float16", "quantize:6"])
def test_the_sum_of_the_states_follows_the_sum_of_the_local_terms_with_a_deadband(compress):
    rng = np.random.default_rng(3)
    graph = nx.random_regular_graph(3, 12, seed=2)
    n, size = 12, 9
    setup = Setup(n=n, dim=3, edges=edges_of(graph), weights="metropolis", rounds_per_step=3, robust=False)
    phi = rng.standard_normal((n, size))
    estimator = SparseEstimator(DAC, 1e-3, parse_compress(compress), True, (0.3, 0.02, 1e-2))
    net = Rounds(estimator, graph, setup, None, phi.tolist())
    quiet = 0
    for k in range(150):  # 450 rounds, the local terms change every step and settle
        new = phi + 0.05 * 0.96 ** k * rng.standard_normal((n, size))
        for i in range(n):
            net.nodes[i].inject(new[i].tolist(), phi[i].tolist())
        phi = new
        for r in range(3):
            before = [list(f) for node in net.nodes for f in node.flows.values()]
            net.round(k, r, list(range(n)))
            after = [list(f) for node in net.nodes for f in node.flows.values()]
            quiet += sum(a == b for a, b in zip(before, after))
        total = np.sum([node.x for node in net.nodes], axis=0)
        np.testing.assert_allclose(total, phi.sum(axis=0), rtol=0, atol=1e-12 * np.abs(phi).sum())
    assert quiet > 0  # some edges sat in the deadband: the invariant held through them


def test_absent_shape_keys_and_zeros_are_the_plain_trigger_bit_for_bit():
    plain = run_reference(_scenario("network.estimator=flow", "network.trigger=0.01"))
    zeros = run_reference(_scenario("network.estimator=flow", "network.trigger=0.01", "network.trigger_initial=0",
                                    "network.trigger_decay=0", "network.deadband=0"))
    assert np.array_equal(plain.swarm.positions, zeros.swarm.positions)
    assert np.array_equal(plain.swarm.G_hat, zeros.swarm.G_hat)
    assert np.array_equal(plain.swarm.bytes_sent, zeros.swarm.bytes_sent)


#: Each case on one estimator in the quick suite (dac and flow taking turns), on both in the whole suite.
@pytest.mark.parametrize("name, extra, estimator", [
    pytest.param(name, extra, estimator, id=f"{label}-{estimator}", marks=() if k % 2 == j else pytest.mark.slow)
    for k, (label, name, extra) in enumerate([
        ("path-2d", "swarm-ellipse-path-2d", []),
        ("ring-3d-float16", "swarm-uav-ugv-ring-3d", ["network.compress=\"float16\""]),
        ("ring-3d-two-rounds-quantize", "swarm-uav-ugv-ring-3d",
         ["network.rounds_per_step=2", "network.compress=\"quantize:8\""])])
    for j, estimator in enumerate(["dac", "flow"])])
def test_the_vectorized_engine_gives_the_reference_bits(estimator, name, extra):
    sc = _scenario(f"network.estimator={estimator}", *SHAPED, *extra, name=name)
    ref, vec = run_reference(sc), run_vectorized(sc)
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    assert np.array_equal(ref.swarm.positions, vec.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, vec.swarm.G_hat)
    assert np.array_equal(ref.swarm.messages_sent, vec.swarm.messages_sent)
    assert np.array_equal(ref.swarm.bytes_sent, vec.swarm.bytes_sent)
    plain = run_vectorized(_scenario(f"network.estimator={estimator}", "network.trigger=1e-4", *extra, name=name))
    assert not np.array_equal(plain.swarm.bytes_sent, vec.swarm.bytes_sent)  # the shape keys did something


def test_with_the_deadband_a_converged_swarm_falls_silent_and_without_it_keeps_sending():
    # A fixed trigger alone: the copies disagree by up to the trigger, the states drift by
    # sum_j w_ij (xhat_j - xhat_i) a round and cross it again, so messages go on for good.
    # With the deadband the last message goes out near step 170: the last 200 of 600 steps are
    # silent with room to spare.
    keys = ["network.estimator=flow", "network.trigger=1e-4"]
    plain = run_vectorized(_scenario(*keys, steps=600)).swarm.bytes_sent
    banded = run_vectorized(_scenario(*keys, "network.deadband=1e-4", steps=600))
    last = banded.swarm.bytes_sent
    assert plain[-1] - plain[400] > 0
    assert last[-1] - last[400] == 0
    summary = build_summary(banded)
    assert summary["final"]["optimality_error"] < 1e-6
    assert (summary["network"]["deadband"], summary["network"]["trigger_initial"]) == (1e-4, 0.0)


@pytest.mark.parametrize("setting, key", [
    ("network.trigger_initial=-0.1", "network.trigger_initial"),
    ("network.trigger_decay=-1", "network.trigger_decay"),
    ("network.deadband=\"wide\"", "network.deadband"),
])
def test_bad_values_name_the_key(setting, key, tmp_path, capsys):
    for overrides in (["network.trigger=0.1", setting], [setting.replace("-", "").replace('"wide"', "0.1")]):
        # a bad value, or a good one without a trigger
        assert_refused("swarm-ellipse-path-2d", overrides, key, tmp_path / "out", capsys)


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["network.compress=\"float16\""]], ids=["float64", "float16"])
def test_the_processes_engine_gives_the_reference_bits_and_counts(extra):
    sc = _scenario("network.estimator=flow", *SHAPED, *extra, steps=60)
    ref, proc = run_reference(sc), completed(run_processes(sc, quiet=True))
    assert np.array_equal(ref.swarm.positions, proc.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, proc.swarm.G_hat)
    assert np.array_equal(ref.swarm.messages_sent, proc.swarm.messages_sent)
    assert np.array_equal(ref.swarm.bytes_sent, proc.swarm.bytes_sent)


def test_a_path_of_three_whose_copies_sit_in_the_deadband_never_mixes():
    # Nobody moves (k_I and k_E tiny) and nobody sends after round 0 (trigger 1e9): the copies are the
    # round-0 states. With a deadband of 10 every edge is quiet (copies differ by at most their
    # own size), so no flow ever changes: x_i = phi_i, G_hat_i = 3 phi_i at every step, while
    # without the deadband the fixed copies keep feeding the flows.
    keys = ["sensors.positions=[[4.0, 0.0], [3.2, 1.8], [1.4, 2.8]]", "control.k_I=1e-300", "control.k_E=1e-300",
            "control.steps=5", "control.tolerance=0.0", "network.estimator=flow", "network.trigger=1e9"]
    banded = run_vectorized(load_scenario("swarm-ellipse-path-2d", [*keys, "network.deadband=10"])).swarm
    plain = run_vectorized(load_scenario("swarm-ellipse-path-2d", keys)).swarm
    assert all(np.array_equal(banded.G_hat[k], banded.G_hat[0]) for k in range(len(banded.G_hat)))
    assert not np.array_equal(plain.G_hat[-1], plain.G_hat[0])
    assert np.array_equal(banded.bytes_sent, [0, 216, 216, 216, 216, 216])  # 3 x (40 + 8 * 4), then skips
    assert np.array_equal(run_reference(load_scenario("swarm-ellipse-path-2d", [*keys, "network.deadband=10"]))
                          .swarm.G_hat, banded.G_hat)
