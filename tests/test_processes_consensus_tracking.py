"""tracking.fusion = "consensus" on the processes engine: every agent its own filter, no fusion.

Real agent processes over a real Zenoh router on 127.0.0.1 against the reference engine:
bit for bit without faults (dac and flow), and a SIGKILLed agent on the cycle of 8 (flow)
leaves the others tracking.
"""

import numpy as np
import pytest
import zenoh

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.results.summary import jsonable
from agents.transport import wire
from agents.transport.zconfig import client_config, open_router
from consensus.tracking.metrics import per_sensor_rmse
from scenarios import load_scenario

pytestmark = pytest.mark.slow

FIELDS = ("t", "truth", "estimate", "P", "measured_from", "optimality_error", "positions", "steering",
          "G_hat", "sensor_estimate", "sensor_P", "sensor_steering", "alive")


def _run_watched(sc, run_id):
    """Run ``sc`` on processes; return the result and how many RANGE / ESTIMATE messages went by."""
    router, endpoint = open_router()
    watcher = zenoh.open(client_config(endpoint))
    keys, seen = wire.Keys(run_id), []
    subs = [watcher.declare_subscriber(f"{keys.root}/agent/*/range", seen.append),
            watcher.declare_subscriber(keys.estimate, seen.append)]
    try:
        got = run_processes(sc, connect=endpoint, run_id=run_id, quiet=True)
    finally:
        for sub in subs:
            sub.undeclare()
        watcher.close()
        router.close()
    return got, len(seen)


@pytest.mark.parametrize("estimator, consensus, model", [
    ("dac", "measurements", "constant_velocity"), ("flow", "measurements", "constant_velocity"),
    ("dac", "hybrid", "constant_velocity"), ("flow", "information_weighted", "constant_velocity"),
    ("dac", "squared_ranges", "constant_velocity"), ("flow", "common_point", "constant_velocity"),
    ("dac", "common_point", "constant_velocity"), ("dac", "common_point", "random_walk"),
    ("flow", "hybrid", "random_walk"), ("dac", "common_point_shared", "constant_velocity"),
    ("flow", "common_point_shared", "random_walk")])
def test_processes_reproduce_the_reference_bit_for_bit(estimator, consensus, model):
    sc = load_scenario("consensus-tracking-cycle8", [
        f"network.estimator={estimator}", "tracking.duration=3.0", "network.rounds_per_step=2",
        "tracking.gradient_steps_per_update=2", f"tracking.consensus={consensus}", f"tracking.process_model={model}"])
    assert sc["tracking"]["process_model"] == model
    ref = run_reference(sc)
    got, fusion_messages = _run_watched(sc, f"consensus-{estimator}-{consensus.replace('_', '-')}-{model[0]}")
    assert got.status == "completed", got.reason
    assert fusion_messages == 0  # no RANGE, no ESTIMATE: nobody holds the whole picture
    a, b = ref.records["moving"], got.records["moving"]
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert not np.array_equal(b.sensor_estimate[:, 0], b.sensor_estimate[:, 4])  # own filters differ
    for label in ("central", "stationary", "all_to_all"):
        assert np.array_equal(ref.records[label].estimate, got.records[label].estimate), label
    assert np.array_equal(ref.swarm.positions, got.swarm.positions)
    assert jsonable(got.extra["tracking"]["moving"]) == jsonable(ref.extra["tracking"]["moving"])
    assert got.extra["tracking"]["fusion"] == "consensus"
    assert got.extra["tracking"]["consensus"] == consensus
    assert got.extra["messages"]["dropped_total"] == 0


def test_a_killed_agent_leaves_the_others_tracking_on_the_cycle_of_8():
    """Agent 3 is SIGKILLed at gradient step 200 (t = 20 s of 60): the survivors go on."""
    sets = ["network.estimator=flow"]
    free = run_reference(load_scenario("consensus-tracking-cycle8", sets)).records["moving"]
    sc = load_scenario("consensus-tracking-cycle8", sets + ["faults.crashes=[{agent=3, step=200}]"])
    got = run_processes(sc, quiet=True)
    assert got.status == "completed", got.reason
    moving = got.records["moving"]
    assert len(moving.t) == 600 and moving.failure == ""
    left = moving.departures[3]
    assert set(moving.departures) == {3} and 200 <= left < 260
    assert moving.alive[:200].all() and not moving.alive[left:, 3].any() and moving.alive[left:].sum(axis=1).min() == 7
    survivors = [r for i, r in enumerate(per_sensor_rmse(moving)) if i != 3]
    assert max(survivors) <= 1.5 * max(per_sensor_rmse(free)), (survivors, per_sensor_rmse(free))
    # the summary says who left and when
    block = got.extra["tracking"]["moving"]
    assert [(e["agent"], e["gradient_step"]) for e in block["departures"]] == [(3, left)]
    faults = got.extra["faults"]
    assert [e["agent"] for e in faults["departed"]] == [3] and faults["departed"][0]["cause"] == "kill"
    assert faults["survivors"] == [0, 1, 2, 4, 5, 6, 7]
