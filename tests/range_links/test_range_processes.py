"""Range links on the processes engine (real processes, real Zenoh) against the reference engine.

Every sensor decides its links at the start of each step from the positions it heard; the
reference engine decides them in one process from its own positions: the two must give the
same bits (np.array_equal of positions and G_hat) and the same record of links.
"""

import tomllib

import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.monitor.range_watch import RangeWatch
from agents.plan import plan_run
from scenarios import dump_toml, validate
from swarm_util import explain, make_scenario, random_positions

N = 30


def _range(estimator, steps, *, n=N, seed=1, radius=3.0, hysteresis=0.2, keep_connected=True, faults=None):
    sc = make_scenario(f"range-{estimator}", random_positions(n, 2, seed=seed), [0.5, -0.3],
                       control={"k_I": 2.0, "step": 0.05, "steps": steps},
                       network={"graph": "proximity", "radius": radius, "estimator": estimator, "rounds_per_step": 2,
                                "links": "range", "hysteresis": hysteresis, "keep_connected": keep_connected,
                                "timeout_s": 20.0})
    if faults is None:
        return sc
    return validate({**tomllib.loads(dump_toml(sc.resolved)), "faults": faults})


def _same_links(got, ref):
    a, b = got.swarm.links, ref.swarm.links
    assert a.summary_fields() == b.summary_fields()
    assert np.array_equal(a.pairs, b.pairs) and np.array_equal(a.steps, b.steps)
    return b.summary_fields()


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_a_range_run_of_30_sensors_is_the_reference_bit_for_bit(estimator):
    sc = _range(estimator, 100, hysteresis=0.2 if estimator == "flow" else 0.05)
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat), explain(got)
    fields = _same_links(got, ref)
    assert fields["edge_changes"] >= 50, fields
    assert got.extra["messages"]["dropped_total"] == 0, got.extra["messages"]


@pytest.mark.slow
def test_a_swarm_that_fans_out_over_several_radii_and_cells_is_the_reference_bit_for_bit():
    from test_range_reference import moving_swarm

    sc = moving_swarm("flow", steps=50)  # 30 sensors in a strip that fan out around the target
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat), explain(got)
    fields = _same_links(got, ref)
    assert fields["edge_changes"] >= 200 and fields["edges_max"] >= 2 * fields["edges_min"], fields


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_a_crash_is_a_link_down_for_good_on_both_engines(estimator):
    victim, at = 7, 40
    sc = _range(estimator, 100, hysteresis=0.2 if estimator == "flow" else 0.05,
                faults={"crashes": [{"agent": victim, "step": at, "mode": "exit"}]})
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    (gone,) = got.extra["faults"]["departed"]
    assert gone["agent"] == victim and gone["last_step"] == at, gone
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    # Every live sensor's estimate, bit for bit; the departed one's up to its last report
    # (after it, each engine shows its last estimate in its own scale: no number of the run).
    alive = ref.swarm.alive
    assert np.array_equal(alive, got.swarm.alive)
    assert np.array_equal(got.swarm.G_hat[alive], ref.swarm.G_hat[alive])
    assert np.array_equal(got.swarm.G_hat[:at + 1, victim], ref.swarm.G_hat[:at + 1, victim])
    fields = _same_links(got, ref)
    assert fields["edge_changes"] >= 50, fields
    assert victim not in got.swarm.links.at(at + 1)  # no link from its departure on


@pytest.mark.slow
def test_a_split_fails_both_engines_at_the_same_step_with_the_same_reason():
    sc = _range("flow", 200, n=12, seed=2, radius=4.3158, hysteresis=0.0, keep_connected=False)
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert ref.status == "failed" and "the range graph split at step" in ref.reason, ref.reason
    assert got.status == "failed" and got.reason == ref.reason, explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat)
    _same_links(got, ref)


class _Reported:
    """What the monitor's collector holds of a run: every step's positions, nobody gone."""

    def __init__(self, positions):
        self.positions, self.gone_after = positions, {}
        self.complete, self.converged_at = len(positions) - 1, None


def test_the_monitor_recomputes_the_reference_links_from_the_positions():
    sc = _range("flow", 60, hysteresis=0.1)
    ref = run_reference(sc)
    watch = RangeWatch(plan_run(sc))
    reported = _Reported(ref.swarm.positions)
    assert watch.follow(reported, final=True) == ""
    record = watch.attach(reported, ref.swarm).links
    assert record.summary_fields() == ref.swarm.links.summary_fields()
    assert record.summary_fields()["edge_changes"] > 0
    assert np.array_equal(record.pairs, ref.swarm.links.pairs) and np.array_equal(record.steps, ref.swarm.links.steps)


def _position(run, sender, step, s):
    from agents.transport import wire

    return wire.encode(wire.POSITION, run, sender, step, -1, 1, s)


@pytest.mark.slow
def test_an_agent_follows_only_the_cells_around_its_own_and_hears_positions_there():
    import time

    import zenoh

    from agents.transport import wire
    from agents.transport.positions import PositionTimeout
    from agents.transport.range_link import RangeLink
    from swarm_util import LOAD_SLACK_S
    from agents.transport.zconfig import client_config, open_router

    router, endpoint = open_router()
    agent, other = zenoh.open(client_config(endpoint)), zenoh.open(client_config(endpoint))
    keys = wire.Keys("cells")
    link = RangeLink(agent, keys, 0, 3, [1], 1, (2, 2), 0.5, side=1.0, s0=(0.5, 0.5))
    try:
        cells = set(link.positions.cells)
        assert len(cells) == 25 and cells == {(x, y) for x in range(-2, 3) for y in range(-2, 3)}
        link.publish_position(1, (2.7, 0.5))  # into cell (2, 0): the block moves with it
        cells = set(link.positions.cells)
        assert len(cells) == 25 and cells == {(x, y) for x in range(0, 5) for y in range(-2, 3)}
        time.sleep(0.5)  # the subscriptions reach the router
        other.put(keys.position((9, 9)), _position(keys.run, 2, 1, (9.5, 9.5)))     # far: not followed
        other.put(keys.position((4, -2)), _position(keys.run, 1, 1, (4.5, -1.5)))   # a corner of the block
        got = link.positions.wait(1, [1], lambda j: False, link)
        assert got == {1: (4.5, -1.5)}
        time.sleep(0.3)
        link.positions.drain()
        assert 2 not in link.positions.heard.get(1, {})
        t0 = time.monotonic()
        with pytest.raises(PositionTimeout, match=r"no position of sensors \[2\] for step 1 within network.timeout_s"):
            link.positions.wait(1, [1, 2], lambda j: False, link)  # sensor 2's cell is not followed
        assert 0.5 <= time.monotonic() - t0 < 0.5 + LOAD_SLACK_S
    finally:
        link.close()
        agent.close()
        other.close()
        router.close()


def test_a_position_that_comes_after_its_step_was_decided_fails_loudly_if_it_was_near():
    from agents.agent.exits import Unheard
    from agents.agent.range_sensor import RangeSensor
    from agents.monitor.messages import unheard_reason
    from agents.transport import wire

    sensor = RangeSensor.__new__(RangeSensor)  # the check alone: this sensor decided step 3 with sensor 1 only
    sensor.i, sensor.known, sensor.out = 0, {}, set()
    sensor.own, sensor.decided, sensor.R2 = {3: (0.0, 0.0)}, {3: {1}}, 2.0 * 2.0
    sensor._heard(2, 3, (2.5, 0.0))      # beyond radius + hysteresis: nothing was missed
    sensor._heard(1, 3, (0.5, 0.0))      # decided with it
    sensor._heard(2, 4, (0.5, 0.0))      # a step not decided yet: it will be waited for
    assert sensor.known[2] == (4, (0.5, 0.0))
    with pytest.raises(Unheard, match=r"sensor 0: sensor 2 came within radius \+ hysteresis at step 3 before") as got:
        sensor._heard(2, 3, (1.9, 0.5))
    assert (got.value.sensor, got.value.step, got.value.what) == (2, 3, 0)
    report = wire.decode(wire.encode(wire.UNHEARD, 0, 0, 3, -1, 1, [2.0, 0.0]))  # what the agent tells the monitor
    assert unheard_reason(report) == ("the range links of step 3 could not be decided alike: sensor 2 came within "
                                      "radius + hysteresis of sensor 0 before sensor 0 heard it (a sensor moved more "
                                      "than (radius + hysteresis) / 2 in one step; lower control.step)")


def test_the_live_view_of_a_processes_run_draws_the_links_of_each_step_from_the_telemetry():
    from agents.transport import wire
    from agents.view.model import LiveModel

    sc = _range("flow", 30, hysteresis=0.1)
    ref = run_reference(sc)
    run = wire.run_hash("live")
    model = LiveModel(sc, run, meta=False)
    P, G = ref.swarm.positions, ref.swarm.G_hat
    for i in range(sc.n):  # one telemetry batch per agent: every step, no drops, no traffic
        rows = [list(P[k, i]) + list(G[k, i].ravel()) + [0.0] * (len(wire.DROP_REASONS) + len(wire.TRAFFIC))
                for k in range(len(P))]
        buf = wire.encode(wire.TELEMETRY, run, i, 0, len(rows), 1, np.ravel(rows))
        model.on_telemetry(f"swarm/live/agent/{i}/telemetry", buf, 0.0)
    model.tick(0.0)
    changed = [k for k in range(1, len(P) - 1) if not np.array_equal(ref.swarm.links.at(k), ref.swarm.links.at(k - 1))]
    assert changed, "the run's links must change for this test to mean anything"
    for k in range(len(P) - 1):
        assert model.edges_at(k) == ref.swarm.links.at(k).tolist(), k


@pytest.mark.slow
def test_swarm_run_writes_the_links_of_each_step_as_the_reference_engine_does(tmp_path):
    import csv

    from swarm_util import read_summary, swarm, write_scenario
    from test_range_reference import moving_swarm

    path = write_scenario(moving_swarm("dac", steps=20), str(tmp_path))
    out = {}
    for engine in ("processes", "reference"):
        out[engine] = tmp_path / engine
        done = swarm("run", path, "--engine", engine, "--out", out[engine], "--no-plots", "--quiet", timeout=300)
        assert done.returncode == 0, explain(done, out[engine])
    a, b = (np.load(out[e] / "trajectory.npz") for e in ("processes", "reference"))
    for key in ("positions", "G_hat", "edge_pairs", "edge_steps"):
        assert np.array_equal(a[key], b[key]), key
    sa, sb = (read_summary(out[e])["network"] for e in ("processes", "reference"))
    keys = ("links", "edge_changes", "edges_min", "edges_max", "messages_sent", "bytes_sent")
    assert {k: sa[k] for k in keys} == {k: sb[k] for k in keys}
    assert sa["links"] == "range" and sa["edge_changes"] > 0
    cols = [[row["edges"] for row in csv.DictReader(open(out[e] / "timeseries.csv"))] for e in ("processes", "reference")]
    assert cols[0] == cols[1] and len(cols[0]) == 21


@pytest.mark.slow
def test_a_crash_that_splits_the_range_graph_fails_both_engines_at_its_step():
    sc = validate({"name": "range-line", "dim": 2, "target": {"position": [0.0, 0.0]},
                   "sensors": {"positions": [[5.0, 0.0], [6.0, 0.5], [7.0, 1.0]]}, "control": {"steps": 10},
                   "network": {"graph": "proximity", "radius": 1.2, "links": "range", "hysteresis": 0.1},
                   "faults": {"crashes": [{"agent": 1, "step": 3, "mode": "exit"}]}})
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert ref.status == "failed" and ref.reason.startswith("the range graph split at step 3 into components [[0], [2]]")
    # The launcher adds what its children said (agent 1 left as scheduled) after the monitor's reason.
    assert got.status == "failed" and got.reason.startswith(ref.reason), explain(got)
    assert got.swarm.steps == ref.swarm.steps == 3
    assert np.array_equal(got.swarm.positions, ref.swarm.positions)
    _same_links(got, ref)


@pytest.mark.slow
@pytest.mark.parametrize("name, steps", [("range-safety-ellipse-2d-n3", 400), ("range-cluster-3d-n12", 150)])
def test_the_shipped_range_scenarios_with_the_spacing_filter_are_the_reference_bit_for_bit(name, steps):
    from scenarios.loader import load_scenario

    sc = load_scenario(name, [f"control.steps={steps}"])
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed" and ref.status == "completed", explain(got)
    assert np.array_equal(got.swarm.positions, ref.swarm.positions), explain(got)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat), explain(got)
    _same_links(got, ref)
