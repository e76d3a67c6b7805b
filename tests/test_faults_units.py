"""The pieces of fault handling without processes: flow payloads, survivors' bounds and
summaries, the monitor's verdicts, the schema's refusals, the reference engine's fault runs."""

import numpy as np
import pytest

from agents.transport import wire
from agents.monitor.collector import Collector
from agents.results.survivors import recovered_step
from agents.monitor.faultwatch import FaultWatch
from agents.plan import plan_run
from agents.engines.reference import run_reference
from agents.transport.flowcodec import FlowCodec
from agents.transport.flowcodec import pack_flow, pick_flow
from agents.results.summary import build_summary, timeseries_rows
from consensus.problem.law import Law
from consensus.problem.potentials import NoPotential
from consensus.faults.runs import survivor_bound, survivor_measures
from scenarios import ScenarioError, load_scenario
from swarm_util import make_scenario, random_positions


def test_flow_payload_round_trip_and_refusals():
    rng = np.random.default_rng(0)
    sent = {1: rng.normal(size=(3, 3)), 4: rng.normal(size=(3, 3)), 7: rng.normal(size=(3, 3))}
    payload = pack_flow(sent)
    assert payload.shape == (3 * 10,)
    for j in sent:
        np.testing.assert_array_equal(pick_flow(payload, 3, j, 3), sent[j])
    assert pick_flow(payload, 3, 2, 3) is None                      # no block for us
    assert pick_flow(payload, 2, 1, 3) is None                      # header and length disagree
    assert pick_flow(payload[:-1], 3, 1, 3) is None
    shuffled = np.concatenate([payload[10:20], payload[:10], payload[20:]])
    assert pick_flow(shuffled, 3, 1, 3) is None                     # labels not increasing
    fractional = payload.copy()
    fractional[0] = 1.5
    assert pick_flow(fractional, 3, 4, 3) is None
    assert pick_flow(np.zeros(0), 0, 1, 3) is None


def test_flow_codec_packs_the_bytes_of_encode_and_reads_what_decode_and_pick_flow_read():
    run = wire.run_hash("codec")
    rng = np.random.default_rng(1)
    sent = {7: rng.normal(size=9).tolist(), 1: rng.normal(size=9).tolist(), 4: [-0.0, 5e-324] + [1e300] * 7}
    codec = FlowCodec(run, 9)
    buf = codec.pack(3, 5, 0, 3, sent, 11)
    assert buf == wire.encode(wire.STATE, run, 3, 5, 0, 3, pack_flow({j: np.array(v) for j, v in sent.items()}), 11)
    for j in sent:  # the receiver's block, bit for bit, with the header's degree and stop
        block, degree, stop = codec.unpack(buf, 3, 5, 0, j)
        assert (block, degree, stop) == (tuple(sent[j]), 3, 11)
        assert np.array_equal(block, pick_flow(wire.decode(buf, run).payload, 3, j, 3).ravel())
        assert codec.unpack(buf, 3, 5, 0, j) == (block, 3, 11)  # again, with the labels known
    assert codec.unpack(buf, 3, 5, 0, 2) is None                          # no block for 2
    assert codec.unpack(buf, 2, 5, 0, 1) is None                          # another sender
    assert codec.unpack(buf, 3, 5, 1, 1) is None                          # another round
    assert codec.unpack(buf, 3, 4, 0, 1) is None                          # another step
    assert codec.unpack(buf[:-8], 3, 5, 0, 1) is None                     # short
    assert FlowCodec(run + 1, 9).unpack(buf, 3, 5, 0, 1) is None          # another run
    assert codec.unpack(wire.encode(wire.HELLO, run, 3, 5, 0, 3, pack_flow({1: np.zeros(9)})), 3, 5, 0, 1) is None
    assert codec.unpack(codec.pack(3, 5, 0, 2, {1: [0.0] * 9}), 3, 5, 0, 1) is None  # degree != blocks
    bad = wire.encode(wire.STATE, run, 3, 5, 0, 2, np.concatenate([[4.0], np.zeros(9), [1.0], np.zeros(9)]))
    assert codec.unpack(bad, 3, 5, 0, 1) is None and pick_flow(wire.decode(bad, run).payload, 2, 1, 3) is None
    nan = codec.pack(3, 5, 0, 1, {1: [np.nan] + [0.0] * 8})
    assert codec.unpack(nan, 3, 5, 0, 1) is None                          # decode() drops it as non_finite
    big = codec.pack(3, 5, 0, 1, {1: [1e308, 1e308] + [0.0] * 7})
    assert codec.unpack(big, 3, 5, 0, 1) is None and wire.decode(big, run) is not None  # the slow way takes it


def test_survivor_bound_is_the_frame_bound_or_orthogonal_bearings():
    # c^2 = (1, 4, 0.25, 2.25), sorted (4, 2.25, 1, 0.25), d = 3: 4 * 3 > 7.5 and 2.25 * 2 > 3.5,
    # but 1 * 1 <= 1.25, so k0 = 2 and the bound is 4^2 + 2.25^2 + (1 + 0.25)^2 / 1 = 22.625.
    c = np.array([1.0, 2.0, 0.5, 1.5])
    assert survivor_bound(c, 3) == (2, 22.625)
    k0, bound = survivor_bound(c[:2], 3)                            # fewer sensors than dimensions
    assert (k0, bound) == (2, 17.0)                                 # c^4 summed: 1 + 16
    law = Law(p=np.zeros(3), c=c[:2], potential=NoPotential(), k_I=1.0, k_E=1.0, h=0.1)
    both = np.ones(2, dtype=bool)
    _, err, _, G = survivor_measures(law, np.array([[3.0, 0.0, 0.0], [0.0, -2.0, 0.0]]), both)
    np.testing.assert_array_equal(G, np.diag([1.0, 4.0, 0.0]))      # orthogonal bearings reach it
    assert err == 0.0
    # At 45 degrees: ||G||^2 = 1 + 16 + 2 * 1 * 4 * cos^2(45) = 21, four above the bound.
    _, err, _, _ = survivor_measures(law, np.array([[3.0, 0.0, 0.0], [2.0, 2.0, 0.0]]), both)
    assert err == pytest.approx(4.0, abs=1e-13)


def test_survivor_measures_drop_the_departed():
    sc = load_scenario("faults-cycle10-kill")
    law, s = sc.law(), sc.positions
    alive = np.ones(sc.n, dtype=bool)
    alive[4] = False
    obj, err, v_e, G = survivor_measures(law, s, alive)
    sub = sc.law()
    G_true = sum(np.outer(g, g) * sub.c[i] ** 2 for i, g in
                 ((i, (s[i] - law.p) / np.linalg.norm(s[i] - law.p)) for i in range(sc.n) if i != 4))
    np.testing.assert_allclose(G, G_true, rtol=1e-13)
    # nine equal weights in 3D (Theorem 1): (sum c^2)^2 / d = 81 / 3 = 27
    assert np.array_equal(np.delete(sc.c, 4), np.ones(9))
    assert err == pytest.approx(float(np.sum(G_true * G_true)) - 27.0, rel=1e-12)


def test_recovered_step():
    e = np.array([1.0, 1e-7, 0.5, 1e-3, 1e-7, 1e-8, 1e-9])
    assert recovered_step(e, 2) == 4
    assert recovered_step(e, 5) == 5
    assert recovered_step(np.r_[e, 1.0], 2) is None
    assert recovered_step(None, 2) is None


def _star_flow(n=5):
    return make_scenario("star", random_positions(n, 2, seed=3), [0.0, 0.0], control={"steps": 20},
                         network={"graph": "star", "estimator": "flow", "timeout_s": 2.0})


def _telemetry(collector, sc, steps):
    width = sc.dim + sc.dim ** 2 + len(wire.DROP_REASONS) + len(wire.TRAFFIC)
    s0 = sc.positions
    for i in range(sc.n):
        rows = np.zeros((steps + 1, width))
        rows[:, :sc.dim] = s0[i]
        rows[:, sc.dim:sc.dim + sc.dim ** 2] = np.eye(sc.dim).ravel()
        msg = wire.Message(wire.TELEMETRY, i, 0, steps + 1, 1, -1, rows.ravel())
        assert collector.add(msg) is None
    collector.update()


def test_monitor_verdicts_on_departures():
    sc = _star_flow()
    plan = plan_run(sc)
    assert plan.survives_departures and plan.lease_ms > 1000 * sc.timeout_s
    assert plan.monitor_timeout_s > sc.timeout_s
    watch, collector = FaultWatch(sc, plan), Collector(sc, plan)
    _telemetry(collector, sc, 5)
    assert watch.depart([3], collector) is None                    # a leaf: the rest stays connected
    assert collector.needed[6] == sc.n - 1 and collector.needed[5] == sc.n
    reason = watch.depart([0], collector)                          # the hub
    assert reason.startswith("agent 0 left the run") and "[[1], [2], [4]]" in reason
    history = collector.history()
    assert history.alive[-1].all()                                  # both had reported every step kept
    assert watch.laggards(collector, {1}) == "; furthest behind: agents [2, 4] at step 5"
    plain = make_scenario("plain", random_positions(4, 2, seed=3), [0.0, 0.0], control={"steps": 20},
                          network={"graph": "cycle", "estimator": "dac"})
    plain_plan = plan_run(plain)
    assert not plain_plan.survives_departures
    assert FaultWatch(plain, plain_plan).depart([2], Collector(plain, plain_plan)).startswith("agents [2] left the run")


def test_the_silent_agent_is_the_one_reported_that_reports_nobody():
    sc = _star_flow()
    watch = FaultWatch(sc, plan_run(sc))
    for sender, silent in ((1, 2), (0, 1), (3, 2), (4, 0)):        # 2 is frozen; 1 and 0 wait behind it
        assert watch.note_silent(wire.Message(wire.SILENT, sender, 7, 1, 1, -1, np.array([float(silent)])))
    assert not watch.note_silent(wire.Message(wire.SILENT, 3, 7, 1, 1, -1, np.array([9.0])))
    reason = watch.silence_reason()
    assert reason.startswith("agent 2 is silent: agents 1, 3 got no message from it for step 7 round 1")
    assert "agent 0 is silent" not in reason and "agent 1 is silent" not in reason
    assert 0 < watch.silence_window() <= 1.3


@pytest.mark.parametrize("override", ["network.weights=max_degree"])
def test_fault_surviving_runs_need_metropolis_weights(override):
    with pytest.raises(ScenarioError, match="network.weights"):
        load_scenario("faults-cycle8-loss", [override])
    with pytest.raises(ScenarioError, match="network.weights"):
        load_scenario("swarm-star-ellipse-2d-n7", ["network.estimator=flow", override])


def test_reference_engine_fault_runs():
    kill = run_reference(load_scenario("faults-cycle10-kill", ["control.steps=160"]))  # the crash is at 150
    assert kill.status == "completed" and not kill.swarm.alive[-1][4] and kill.swarm.alive[150].all()
    summary = build_summary(kill)
    assert summary["faults"]["departed"][0] == {"agent": 4, "cause": "kill", "step": 151, "last_step": 150,
                                                 "detection_s": 0.0, "silence_s": 0.0}
    assert summary["final"]["n"] == 9 and summary["n"] == 10
    header, rows = timeseries_rows(kill)
    assert header[-1] == "n_alive" and rows[150][-1] == 10 and rows[151][-1] == 9
    hub = run_reference(load_scenario("swarm-star-ellipse-2d-n7",
                                      ["network.estimator=flow", "faults.crashes=[{agent=0, step=10}]"]))
    assert hub.status == "failed" and "disconnected" in hub.reason and "[[1], [2], [3], [4], [5], [6]]" in hub.reason


def test_survivor_measures_add_the_survivors_local_terms_in_order_bit_for_bit():
    from consensus.problem.local import PlacementError
    from consensus.problem.placement import local_term

    rng = np.random.default_rng(5)
    for d, n in ((2, 4), (3, 7), (3, 30)):
        law = Law(p=rng.normal(size=d), c=rng.uniform(0.5, 2.0, n), potential=NoPotential())
        for _ in range(5):
            s = 5.0 * rng.normal(size=(n, d))
            alive = rng.random(n) < 0.7
            alive[1] = True
            expected = sum(local_term(s[i], law.p, law.c[i]) for i in np.flatnonzero(alive))
            obj, err, _, G = survivor_measures(law, s, alive)
            assert np.array_equal(G, expected)
            assert obj == float(np.sum(expected * expected))
            assert err == obj - survivor_bound(law.c[alive], d)[1]
        s[1] = law.p
        with pytest.raises(PlacementError):
            survivor_measures(law, s, alive)
