"""Compressed rounds (``network.compress``): the compressors, the sum invariant, the engines bit for bit."""

import networkx as nx
import numpy as np
import pytest

from agents.cli import main
from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.engines.vectorized import run_vectorized
from agents.transport import wire
from consensus.estimators.base import Setup
from consensus.estimators.flow import FLOW
from consensus.estimators.rounds import Rounds
from consensus.estimators.sparse import SparseEstimator
from consensus.network.compress import Packed, parse_compress
from consensus.network.graphs import edges_of
from consensus.network.traffic import message_bytes
from scenarios import ScenarioError, load_scenario
from swarm_util import completed

COMPRESSORS = ["float32", "float16", "quantize:8", "quantize:3", "topk:4"]
# the bit packing of quantize takes seconds over hundreds of rounds: those run in the whole suite
QUICK = [pytest.param(name, marks=pytest.mark.slow) if name.startswith("quantize") else name
         for name in COMPRESSORS]
# Bytes after the header for 9 numbers: 4 / 2 bytes each; the float64 scale and 9 x 8 (or 3)
# bits; 4 uint16 indices and 4 float64 values.
PAYLOAD = {"float32": 36, "float16": 18, "quantize:8": 8 + 9, "quantize:3": 8 + 4, "topk:4": 4 * 2 + 4 * 8}


@pytest.mark.parametrize("name", COMPRESSORS)
def test_a_compressor_sends_its_size_and_decodes_within_its_precision(name):
    codec = parse_compress(name)
    v = np.random.default_rng(3).standard_normal(9)
    data = codec.encode(v)
    assert len(data) == PAYLOAD[name] and message_bytes(Packed(data)) == 40 + PAYLOAD[name]
    back = np.array(codec.decode(data, 9))
    bound = {"float32": 2.0 ** -24, "float16": 2.0 ** -11, "quantize:8": 0.5 / 127,
             "quantize:3": 0.5 / 3}.get(name)
    if bound is not None:  # a rounding of at most half a step, relative to the largest entry
        assert np.max(np.abs(back - v)) <= bound * np.max(np.abs(v)) * (1 + 1e-12)
    else:  # top-k keeps the 4 largest exactly, zeros the rest
        keep = np.argsort(-np.abs(v))[:4]
        assert np.array_equal(back[keep], v[keep]) and np.count_nonzero(back) == 4


def test_a_packed_message_is_the_header_and_the_bytes():
    data = parse_compress("float16").encode([1.0, -2.0, 0.5])
    buf = wire.encode_packed(7, 3, 1, 0, 2, data)
    assert len(buf) == 40 + 6 == message_bytes(Packed(data))
    msg = wire.decode(buf, 7)
    assert msg.kind == wire.PACKED and msg.payload.tobytes() == data


def _sum_cases():
    """Each compressor but quantize at one trigger in the quick suite (0 and 0.01 taking turns); all in the whole."""
    for k, name in enumerate(COMPRESSORS):
        for j, trigger in enumerate([0.0, 0.01]):
            quick = (k + j) % 2 == 0 and not name.startswith("quantize")
            yield pytest.param(name, trigger, id=f"{trigger}-{name}", marks=() if quick else pytest.mark.slow)


@pytest.mark.parametrize("name, trigger", list(_sum_cases()))
def test_the_sum_invariant_holds_over_hundreds_of_rounds(name, trigger):
    rng = np.random.default_rng(11)
    graph = nx.random_regular_graph(3, 10, seed=2)
    n, size = 10, 9
    setup = Setup(n=n, dim=3, edges=edges_of(graph), weights="metropolis", rounds_per_step=2, robust=True)
    phi = rng.standard_normal((n, size))
    net = Rounds(SparseEstimator(FLOW, trigger, parse_compress(name)), graph, setup, None, phi.tolist())
    for k in range(200):  # 400 rounds
        new = phi + 0.05 * 0.97 ** k * rng.standard_normal((n, size))
        for i in range(n):
            net.nodes[i].inject(new[i].tolist(), phi[i].tolist())
        phi = new
        for r in range(2):
            net.round(k, r, list(range(n)))
        total = np.sum([node.x for node in net.nodes], axis=0)
        np.testing.assert_allclose(total, phi.sum(axis=0), rtol=0, atol=1e-12 * np.abs(phi).sum())
    for k in range(200, 400):  # the terms stand still: the states reach consensus on the average
        for r in range(2):
            net.round(k, r, list(range(n)))
    spread = np.max(np.abs(np.array([node.x for node in net.nodes]) - phi.mean(axis=0)))
    scale = np.abs(phi.mean(axis=0)).max()
    # error feedback: no floor at the compressor's precision (float16's: its smallest step,
    # 2^-24, of a change); a trigger: within about the trigger
    floor = 1e-9 if name != "float16" else 2.0 ** -24 * 10 / scale
    assert spread < (floor if trigger == 0 else 3 * trigger) * scale, spread / scale


@pytest.mark.parametrize("name", QUICK)
@pytest.mark.parametrize("estimator, trigger", [("dac", "0"), ("flow", "0.01")])
def test_reference_and_vectorized_agree_bit_for_bit(name, estimator, trigger):
    sc = load_scenario("swarm-uav-ugv-ring-3d", ["control.steps=60", "control.tolerance=0.0",
                                                 f"network.estimator={estimator}", f"network.trigger={trigger}",
                                                 f'network.compress="{name}"'])
    ref, vec = run_reference(sc), run_vectorized(sc)
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    assert np.array_equal(ref.swarm.positions, vec.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, vec.swarm.G_hat)
    assert np.array_equal(ref.swarm.bytes_sent, vec.swarm.bytes_sent)
    if trigger == "0":  # every round sends: 10 sensors x 4 rounds x 60 steps of one size
        assert ref.swarm.bytes_sent[-1] == 10 * 4 * 60 * (40 + PAYLOAD[name])


@pytest.mark.slow
def test_float16_with_error_feedback_goes_below_the_floor_of_float16_without():
    base = ["control.steps=2500", "control.tolerance=0.0", 'network.compress="float16"']
    with_feedback = run_vectorized(load_scenario("swarm-uav-ugv-ring-3d", base))
    without = run_vectorized(load_scenario("swarm-uav-ugv-ring-3d", [*base, "network.error_feedback=false"]))
    assert with_feedback.swarm.optimality_error[-1] < 1e-6
    assert without.swarm.optimality_error[-1] > 10 * with_feedback.swarm.optimality_error[-1]


@pytest.mark.parametrize("value, words", [
    ("quantize:0", "quantize:<n>"), ("quantize:17", "quantize:<n>"), ("topk:10", "more entries than the state"),
    ("zip", "expected"), ("topk:x", "topk:<n>"),
])
def test_bad_values_exit_2_naming_the_key(value, words, tmp_path, capsys):
    with pytest.raises(ScenarioError) as info:
        load_scenario("swarm-ellipse-path-2d", [f'network.compress="{value}"', "dim=3",
                                                "sensors.positions=[[4.0, 0.0, 1.0], [3.2, 1.8, 1.0], [1.4, 2.8, 1.0]]",
                                                "target.position=[1.0, 0.5, 0.0]"], unset=["constraint"])
    assert str(info.value).startswith("network.compress:") and words in str(info.value), str(info.value)
    assert main(["run", "swarm-ellipse-path-2d", f'--set=network.compress="{value}"',
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 1 and err[0].startswith("swarm: error: network.compress:"), err


def test_an_estimator_without_the_form_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match=r"^network.compress: only allowed with network.estimator"):
        load_scenario("swarm-ellipse-path-2d", ['network.compress="float16"', "network.estimator=accelerated"])


@pytest.mark.slow
@pytest.mark.parametrize("name", COMPRESSORS)
def test_the_processes_engine_gives_the_reference_bits(name):
    sc = load_scenario("swarm-ellipse-path-2d", ["control.steps=40", "control.tolerance=0.0",
                                                 "network.trigger=0.01", f'network.compress="{name}"'])
    ref, proc = run_reference(sc), completed(run_processes(sc, quiet=True))
    assert np.array_equal(ref.swarm.positions, proc.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, proc.swarm.G_hat)
    assert np.array_equal(ref.swarm.bytes_sent, proc.swarm.bytes_sent)
    assert np.array_equal(ref.swarm.messages_sent, proc.swarm.messages_sent)
