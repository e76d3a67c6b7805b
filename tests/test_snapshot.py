"""The monitor's SNAPSHOT of the latest complete step and the live Foxglove server's use of it.

The figures are checked against the results folder's own measures (``history_from_positions``,
``consensus_errors``, the traffic added by hand); the positions are the telemetry's bits.
"""

import time

import numpy as np
import pytest

from agents.monitor.collector import Collector
from agents.monitor.snapshot import PERIOD_S, Snapshots
from agents.plan import plan_run
from agents.results.summary import consensus_errors
from agents.transport import wire
from agents.transport.snapshotcodec import FIGURES, decode_snapshot, encode_snapshot
from agents.view.feed import TICK_S
from consensus.problem.law import history_from_positions
from scenarios import load_scenario

RUN = wire.run_hash("snap")


def test_a_snapshot_carries_the_bits_and_nan_for_what_is_undefined():
    s = np.array([[0.1, -2.5], [np.nan, np.nan], [1e-300, 7.0]])
    buf = encode_snapshot(RUN, 12, {"optimality_error": 0.25, "consensus_error": None, "V_E": 1.5}, s,
                          np.array([np.nan, np.nan]))
    msg = wire.decode(buf, RUN)  # NaN is no reason to drop a SNAPSHOT
    assert (msg.kind, msg.sender, msg.step) == (wire.SNAPSHOT, wire.MONITOR, 12)
    assert len(msg.payload) == len(FIGURES) + 3 * 2 + 2
    snap = decode_snapshot(msg, 3, 2, tracking=True)
    assert snap.step == 12 and np.array_equal(snap.positions, s, equal_nan=True)
    assert snap.figures == {"optimality_error": 0.25, "consensus_error": None, "V_E": 1.5, "bytes": None}
    assert snap.estimate is None  # no estimate yet
    with pytest.raises(wire.Dropped) as exc:
        decode_snapshot(msg, 3, 2, tracking=False)  # a payload of another shape
    assert exc.value.reason == "wrong_shape"
    other = wire.decode(wire.encode(wire.SNAPSHOT, RUN, 4, 12, -1, 0, msg.payload))
    with pytest.raises(wire.Dropped) as exc:
        decode_snapshot(other, 3, 2, tracking=True)
    assert exc.value.reason == "unknown_sender"
    with pytest.raises(wire.Dropped) as exc:  # other kinds still drop what is not finite
        wire.decode(wire.encode(wire.STATE, RUN, 0, 1, 0, 1, [np.nan]), RUN)
    assert exc.value.reason == "non_finite"


def test_the_snapshot_period_is_the_live_views_tick():
    assert PERIOD_S == TICK_S


def _filled(scenario, steps, rng):
    """Return a Collector of ``scenario`` with ``steps + 1`` steps of telemetry, and what went in."""
    plan = plan_run(scenario)
    collector = Collector(scenario, plan)
    n, d = plan.n, plan.dim
    s = scenario.positions[None] + 0.3 * rng.standard_normal((steps + 1, n, d))
    law = scenario.law()
    G = np.array([law.G(sk) for sk in s])
    G_hat = G[:, None] + 0.01 * rng.standard_normal((steps + 1, n, d, d))
    sent = np.cumsum(rng.integers(0, 500, (steps + 1, n)), axis=0).astype(float)
    for i in range(n):
        rows = [np.concatenate([s[k, i], G_hat[k, i].ravel(), np.zeros(plan.telemetry_extra + len(wire.DROP_REASONS)),
                                [k, sent[k, i]]]) for k in range(steps + 1)]
        msg = wire.decode(wire.encode(wire.TELEMETRY, RUN, i, 0, steps + 1, 2, np.ravel(rows)))
        assert collector.add(msg) is None
    collector.update()
    return collector, s, G_hat, sent


def test_the_monitor_snapshot_is_the_results_folders_step(tmp_path):
    from agents.transport.zconfig import open_router

    scenario = load_scenario("swarm-star-ellipse-2d-n7")
    collector, s, G_hat, sent = _filled(scenario, 6, np.random.default_rng(3))
    assert collector.complete == 6
    session, _ = open_router()
    try:
        snaps = Snapshots(session, scenario, wire.Keys("snap"), collector)
        history = history_from_positions(scenario.law(), s, G_hat)
        cons = consensus_errors(history, scenario.law())
        for k in (0, 3, 6):  # as steps complete
            snap = decode_snapshot(wire.decode(snaps.encode(k), RUN), scenario.n, scenario.dim, False)
            assert np.array_equal(snap.positions, s[k])  # the bits the agents reported
            f = snap.figures
            assert f["optimality_error"] == pytest.approx(history.optimality_error[k], rel=1e-12, abs=1e-12)
            assert f["V_E"] == pytest.approx(history.constraint_residual[k], rel=1e-12, abs=1e-15)
            assert f["consensus_error"] == pytest.approx(cons[k], rel=1e-12)
            # what the agents sent after step 0, by hand (each counts from its own first report)
            assert f["bytes"] == (sent[k] - sent[0]).sum()
        snaps.close()
    finally:
        session.close()


def test_snapshots_come_at_most_every_period_and_the_last_one_is_forced():
    from agents.transport.zconfig import open_router

    scenario = load_scenario("swarm-star-ellipse-2d-n7")
    collector, s, _, _ = _filled(scenario, 40, np.random.default_rng(5))
    session, _ = open_router()
    try:
        keys = wire.Keys("snap")
        sub = session.declare_subscriber(keys.snapshot)
        snaps = Snapshots(session, scenario, keys, collector)
        t0 = time.monotonic()
        for k in range(35):  # the collector's steps completing one by one
            collector.complete = k
            snaps.update()
        elapsed = time.monotonic() - t0
        assert 1 <= snaps.count <= 1 + elapsed / PERIOD_S
        collector.complete = 40
        snaps.update(force=True)
        sent = snaps.count
        snaps.update(force=True)  # no new step: nothing more
        assert snaps.count == sent and snaps.sent == 40
        got, deadline = [], time.monotonic() + 10.0
        while len(got) < sent and time.monotonic() < deadline:
            sample = sub.try_recv()
            if sample is None:
                time.sleep(0.01)
                continue
            got.append(decode_snapshot(wire.decode(sample.payload.to_bytes(), RUN), scenario.n, scenario.dim, False))
        assert [g.step for g in got][0] == 0 and got[-1].step == 40 and len(got) == sent
        assert np.array_equal(got[-1].positions, s[40])
        snaps.close()
        sub.undeclare()
    finally:
        session.close()


def test_the_server_logs_a_snapshot_as_the_scene_and_figures(tmp_path):
    pytest.importorskip("foxglove")
    pytest.importorskip("google.protobuf")
    import foxglove

    from agents.record.channels import Channels
    from agents.record.live import FoxgloveHub
    from agents.record.readback import read_messages
    from agents.record.source import stage_of

    scenario = load_scenario("swarm-star-ellipse-2d-n7")
    s = scenario.positions + np.array([1e-17, -3.0])
    figures = {"optimality_error": 0.5, "consensus_error": 0.01, "V_E": 2.0, "bytes": 1234.0}
    snaps = [decode_snapshot(wire.decode(encode_snapshot(RUN, k, figures, s + k), RUN), scenario.n, scenario.dim, False)
             for k in (7, 9)]
    context = foxglove.Context()
    path = tmp_path / "live.mcap"
    with foxglove.open_mcap(path, context=context):
        hub = FoxgloveHub(Channels(context), stage_of(scenario), scenario)
        hub.take(snaps)
    h = float(scenario["control"]["step"])
    scenes = list(read_messages(path, topics=["/swarm/scene"]))
    figs = [m for _, _, m in read_messages(path, topics=["/swarm/figures"])]
    assert len(scenes) == 1 and hub.logged == 1  # the scene of the last one only
    _, log_time, scene = scenes[0]
    assert log_time == round(9 * h * 1e9)
    sensors = {e.id: e for e in scene.entities}["sensors"]
    assert np.array_equal([[p.pose.position.x, p.pose.position.y] for p in sensors.spheres], s + 9)
    edges = len(plan_run(scenario).edges())
    assert [f["step"] for f in figs] == [7, 9]
    assert figs[-1] == {"step": 9, "t": 9 * h, **figures, "edges": edges, "bytes": 1234}
