"""Tracking (Algorithm 1) on the processes engine against the reference engine.

Real agent processes measure their ranges and steer by the estimate that the fusion (the
EKF on a thread of the monitor) publishes, over a real Zenoh router on 127.0.0.1.
"""

import csv
import json
import os
import signal
import threading
import time

import numpy as np
import pytest
import zenoh

from conftest import agent_processes

from agents.transport import wire
from agents.cli import main
from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.results.folder import write_results
from agents.transport.zconfig import client_config, open_router
from scenarios import load_scenario
from swarm_util import completed as _completed
from swarm_util import explain, read_summary, rel_error, swarm


def _all_to_all_tolerance(sc):
    """How far the all-to-all engines may differ: one ulp per gradient step, never contracted.

    The agents sum G term by term and use the one-sensor force, ``euler_step`` is vectorised
    (docs/tracking.md: about 2e-14 m in 400 steps, 9e-16 relative). With ``[network]`` (dac) the two
    engines agree bit for bit: tolerance 0.
    """
    if not sc.all_to_all:
        return 0.0
    t = sc["tracking"]
    return t["steps"] * t["gradient_steps_per_update"] * np.finfo(float).eps


def _same(a, b, tol):
    """Equal bit for bit when ``tol`` is 0, else within ``tol`` relative."""
    return np.array_equal(a, b) if tol == 0 else rel_error(a, b) <= tol


def _block_difference(a, b, path="tracking"):
    """Return the largest relative difference of two summary blocks; fail on any other mismatch."""
    if isinstance(a, dict):
        assert set(a) == set(b), (path, set(a) ^ set(b))
        return max([_block_difference(a[k], b[k], f"{path}.{k}") for k in a] + [0.0])
    if isinstance(a, (list, tuple, np.ndarray)):
        assert len(a) == len(b), path
        return max([_block_difference(x, y, path) for x, y in zip(a, b)] + [0.0])
    if isinstance(a, (float, np.floating)) and not isinstance(a, bool):
        return abs(float(a) - float(b)) / max(abs(float(a)), 1e-300)
    assert a == b, (path, a, b)
    return 0.0


def _assert_same_runs(ref, got, tol):
    """Every tracking run of the two results: same estimates, covariances and positions.

    Bit for bit when ``tol`` is 0; the stationary run is the same code in the monitor, always
    bit for bit.
    """
    assert set(ref.records) == set(got.records)
    for label, a in ref.records.items():
        b = got.records[label]
        tol_run = 0.0 if label == "stationary" else tol
        assert len(a.t) == len(b.t) and a.positions.shape == b.positions.shape, label
        assert np.array_equal(a.t, b.t) and np.array_equal(a.truth, b.truth), label
        for name in ("estimate", "P", "measured_from", "positions", "steering"):
            assert _same(getattr(a, name), getattr(b, name), tol_run), (label, name, explain(got))
        assert (a.G_hat is None) == (b.G_hat is None), label
        if a.G_hat is not None:
            assert _same(a.G_hat, b.G_hat, tol_run), label
    assert _same(ref.swarm.positions, got.swarm.positions, tol)
    assert _same(ref.baseline.positions, got.baseline.positions, tol)
    assert _block_difference(ref.extra["tracking"], got.extra["tracking"]) <= tol


@pytest.mark.slow
def test_swarm_run_paper_tracking_on_processes_matches_the_reference(tmp_path):
    # The default engine, from the command line; the reference written by the same writer.
    proc = swarm("run", "paper-tracking", "--out", tmp_path / "p", "--no-plots", "--quiet", timeout=180)
    assert proc.returncode == 0, explain(proc, tmp_path / "p")
    summary = read_summary(tmp_path / "p")
    assert summary["engine"] == "processes" and summary["status"] == "completed"
    sc = load_scenario("paper-tracking")
    assert sc.all_to_all
    tol = _all_to_all_tolerance(sc)
    ref = run_reference(sc)
    write_results(ref, tmp_path / "r", plots=False)
    expected = read_summary(tmp_path / "r")["tracking"]
    assert _block_difference(expected, summary["tracking"]) <= tol
    block = summary["tracking"]
    assert block["time_steps"] == 400 and block["moving"]["time_steps"] == 400
    assert block["moving"]["rmse"] < 0.7 * block["stationary"]["rmse"]
    assert summary["messages"]["dropped_total"] == 0
    with open(tmp_path / "p" / "tracking.csv") as fh:
        rows = list(csv.DictReader(fh))
    estimate = np.array([[float(r[f"moving_{a}"]) for a in "xyz"] for r in rows])
    assert rel_error(ref.records["moving"].estimate, estimate) <= tol
    positions = np.load(tmp_path / "p" / "trajectory.npz")["positions"]
    assert rel_error(ref.records["moving"].positions, positions) <= tol
    # the sensors did move: this is not a comparison of two initial placements
    assert rel_error(positions[0], positions[-1]) > 0.1


DAC = {
    # the paper's UAVs on a path, 2 consensus rounds, 2 gradient steps per EKF update
    "paper-path": ("paper-tracking", ["network.graph=path", "network.rounds_per_step=2",
                                      "tracking.duration=10.0", "tracking.gradient_steps_per_update=2"]),
    # the same with the cubature Kalman filter's update in the monitor's central filter
    "paper-path-cubature": ("paper-tracking", ["network.graph=path", "network.rounds_per_step=2",
                                               "tracking.duration=10.0", "tracking.gradient_steps_per_update=2",
                                               "tracking.update=cubature", "tracking.compare_stationary=true"]),
    # 2D: seven sensors on an ellipse around a circling target, a star graph, unequal sigmas
    "star-circular-2d": ("swarm-star-ellipse-2d-n7", [
        "tracking.motion=circular", "tracking.center=[0.0, 0.0]", "tracking.omega=0.3",
        "tracking.dt=0.1", "tracking.steps=60", "tracking.initial_estimate=[0.5, 0.0]",
        "tracking.compare_stationary=true", "sensors.sigmas=[1.0, 1.5, 1.0, 2.0, 1.0, 1.2, 0.8]"]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(DAC))
def test_dac_tracking_on_processes_matches_the_reference(case):
    name, overrides = DAC[case]
    sc = load_scenario(name, overrides)
    assert not sc.all_to_all
    ref = run_reference(sc)
    got = _completed(run_processes(sc, quiet=True))
    _assert_same_runs(ref, got, _all_to_all_tolerance(sc))      # 0: bit for bit
    assert got.swarm.G_hat is not None and got.baseline.G_hat is None
    assert got.extra["messages"]["dropped_total"] == 0
    assert got.extra["tracking"]["all_to_all"] is not None
    moving = got.records["moving"]
    assert rel_error(moving.positions[0], moving.positions[-1]) > 1e-2


def _flood(session, keys, stop, counts):
    d = 3
    junk = [
        (keys.estimate, b"not a message"),                                                        # malformed
        (keys.estimate, wire.encode(wire.ESTIMATE, wire.run_hash("other"), wire.MONITOR, 0, -1, 0, np.zeros(d))),
        (keys.estimate, wire.encode(wire.ESTIMATE, keys.run, wire.MONITOR, -5, -1, 0, np.zeros(d))),  # stale
        (keys.estimate, wire.encode(wire.ESTIMATE, keys.run, wire.MONITOR, 10**6, -1, 0, np.zeros(2))),  # shape
        (keys.estimate, wire.encode(wire.ESTIMATE, keys.run, 1, 10**6, -1, 0, np.zeros(d))),  # not the monitor
        (keys.range(0), b"garbage"),                                                              # malformed
        (keys.range(0), wire.encode(wire.RANGE, keys.run, 1, 10**6, -1, 2, np.zeros(d + 1))),     # foreign
    ]
    while not stop.is_set():
        for key, buf in junk:
            session.put(key, buf)
        counts[0] += 1
        time.sleep(0.02)


@pytest.mark.slow
def test_bad_estimate_and_range_messages_are_dropped_counted_and_change_nothing():
    sc = load_scenario("paper-tracking", ["tracking.duration=20.0", "tracking.compare_stationary=false"])
    run_id = "tracking-flood"
    router, endpoint = open_router()
    flooder = zenoh.open(client_config(endpoint))
    stop, counts = threading.Event(), [0]
    thread = threading.Thread(target=_flood, args=(flooder, wire.Keys(run_id), stop, counts), daemon=True)
    try:
        thread.start()
        got = run_processes(sc, connect=endpoint, run_id=run_id, quiet=True)
    finally:
        stop.set()
        thread.join()
        flooder.close()
        router.close()
    _completed(got)
    assert counts[0] > 10
    _assert_same_runs(run_reference(sc), got, _all_to_all_tolerance(sc))
    dropped = got.extra["messages"]["dropped"]
    # Each round of the flood reaches the n agents (5 estimate messages: one each of malformed,
    # foreign, stale, wrong_shape, unknown_sender) and the fusion (2 range messages: malformed,
    # foreign); at most counts + 1 rounds (the last one may be partial), and only they are dropped.
    rounds, n = counts[0] + 1, sc.n
    per_round = {"malformed": n + 1, "foreign": n + 1, "stale": n, "wrong_shape": n, "unknown_sender": n}
    for reason, most in per_round.items():
        assert 0 < dropped[reason] <= most * rounds, (reason, dropped, rounds)
    assert {r for r, v in dropped.items() if v} <= set(per_round), dropped
    # Each agent reads the estimate junk in the order sent: its counts differ by at most a round.
    estimate_only = [dropped[r] for r in ("stale", "wrong_shape", "unknown_sender")]
    assert max(estimate_only) - min(estimate_only) <= n, dropped
    assert got.extra["messages"]["dropped_total"] == sum(dropped[r] for r in per_round)
    json.dumps(got.extra["messages"])  # plain numbers for summary.json


BAD = [
    (["network.graph=cycle", "network.estimator=flow"], "network.estimator"),
    (["network.graph=cycle", "faults.loss=0.1"], "tracking: a tracking run with [faults]"),
    (["control.integrator=rk4"], "control.integrator"),
]


@pytest.mark.parametrize("overrides, key", BAD, ids=["flow", "faults", "rk4"])
def test_unsupported_tracking_combinations_exit_2_naming_the_key(tmp_path, overrides, key, capsys):
    # The command line's main in this interpreter: refused before any process is started.
    sets = [arg for o in overrides for arg in ("--set", o)]
    assert main(["run", "paper-tracking", *sets, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith(f"swarm: error: {key}"), lines[0]
    assert not (tmp_path / "o" / "summary.json").exists()


def _child_agent(i):
    """Return the pid of agent ``i`` started by this process (the launcher runs in it), or None."""
    return agent_processes(os.getpid()).get(i)


@pytest.mark.slow
def test_a_killed_agent_fails_the_tracking_run_and_keeps_what_ran():
    sc = load_scenario("paper-tracking", ["network.graph=path", "tracking.gradient_steps_per_update=5",
                                          "tracking.duration=20.0"])
    run_id = "tracking-kill"
    router, endpoint = open_router()
    watcher = zenoh.open(client_config(endpoint))
    keys, killed = wire.Keys(run_id), threading.Event()

    def on_progress(sample):
        msg = wire.decode(sample.payload.to_bytes(), keys.run)
        if msg.step >= 200 and not killed.is_set():
            killed.set()
            os.kill(_child_agent(1), signal.SIGKILL)

    sub = watcher.declare_subscriber(keys.progress, on_progress)
    try:
        got = run_processes(sc, connect=endpoint, run_id=run_id, quiet=True)
    finally:
        sub.undeclare()
        watcher.close()
        router.close()
    assert killed.is_set()
    assert got.status == "failed" and "agent 1" in got.reason, explain(got)
    moving = got.records["moving"]
    steps = len(moving.t)
    assert 10 <= steps < 200 and moving.failure.startswith(f"time step {steps}: ")
    assert got.extra["tracking"]["moving"]["time_steps"] == steps
    # what ran is the reference's run up to there; the in-process runs cover the same time steps
    ref = run_reference(sc)
    last = moving.positions.shape[0]
    assert np.array_equal(ref.records["moving"].estimate[:steps], moving.estimate)    # dac: bit for bit
    assert np.array_equal(ref.records["moving"].positions[:last], moving.positions)
    assert np.array_equal(ref.records["moving"].G_hat[:last], moving.G_hat)
    for label in ("stationary", "all_to_all"):
        assert len(got.records[label].t) == steps
        assert np.array_equal(ref.records[label].estimate[:steps], got.records[label].estimate)
