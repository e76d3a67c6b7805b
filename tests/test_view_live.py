"""swarm view on a run's router: it follows what agents publish, then exits when the run ends.

The "agents" here are this test's own Zenoh session publishing what real agents publish (tokens,
TELEMETRY batches of a reference run, DONE, the monitor's START and END): one subprocess only.
"""

import json
import re
import time
import urllib.request

import numpy as np
import pytest
import zenoh

from agents.transport import wire
from agents.engines.reference import run_reference
from agents.transport.zconfig import client_config, open_router
from scenarios import load_scenario
from swarm_util import explain, kill_groups, read_summary, start_swarm, write_scenario

SETS = ["control.steps=20"]


def _state(url):
    with urllib.request.urlopen(url + "state", timeout=10) as resp:
        return json.loads(resp.read())


def _wait(what, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = what()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError("timed out")


@pytest.mark.slow
def test_swarm_view_follows_a_run_and_ends_with_it():
    scenario = load_scenario("swarm-ellipse-path-2d", SETS)
    result = run_reference(scenario)
    router, endpoint = open_router()
    session = zenoh.open(client_config(endpoint))
    keys = wire.Keys("view-live-test")
    proc = start_swarm("view", "swarm-ellipse-path-2d", "--set", SETS[0], "--connect", endpoint,
                       "--run-id", "view-live-test")
    try:
        line = proc.stderr.readline()
        url = re.search(r"live view at (http://127\.0\.0\.1:\d+/)", line).group(1)
        meta = _wait(lambda: _state(url)["meta"])
        assert meta["scenario"] == "swarm-ellipse-path-2d" and meta["n"] == 6 and meta["steps"] == 20
        time.sleep(0.5)  # the view's subscriptions reach the router
        tokens = [session.liveliness().declare_token(keys.alive(i)) for i in range(6)]
        session.put(keys.control, wire.encode(wire.START, keys.run, wire.MONITOR, -1, -1, 0))
        P, G = np.asarray(result.swarm.positions), np.asarray(result.swarm.G_hat)
        width = 2 + 4 + len(wire.DROP_REASONS) + len(wire.TRAFFIC)
        for first in range(0, 21, 16):
            last = min(first + 16, 21)
            for i in range(6):
                rows = np.zeros((last - first, width))
                rows[:, :2], rows[:, 2:6] = P[first:last, i], G[first:last, i].reshape(-1, 4)
                rows[:, 6 + wire.DROP_REASONS.index("stale")] = i  # agent i reports i stale drops
                session.put(keys.telemetry(i), wire.encode(wire.TELEMETRY, keys.run, i, first, last - first, 2,
                                                           rows.ravel()))
        state = _wait(lambda: (s := _state(url))["status"] and s["status"]["complete"] == 20 and s)
        steps = [p for event in state["points"] for p in event["steps"]]
        assert [p[0] for p in steps] == list(range(21))
        assert np.allclose([p[1] for p in steps], result.swarm.optimality_error, rtol=1e-9, atol=1e-12)
        status = state["status"]
        assert status["phase"] == "running" and [a["state"] for a in status["agents"]] == ["running"] * 6
        assert status["drops"][wire.DROP_REASONS.index("stale")] == 0 + 1 + 2 + 3 + 4 + 5
        for i in range(6):
            session.put(keys.telemetry(i), wire.encode(wire.DONE, keys.run, i, 20, -1, 2))
        session.put(keys.control, wire.encode(wire.END, keys.run, wire.MONITOR, -1, -1, 0))
        for token in tokens:
            token.undeclare()
        assert proc.wait(30) == 0
        assert "the run ended (completed)" in proc.stderr.read()  # the status the monitor writes
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        session.close()
        router.close()


@pytest.mark.slow
def test_a_view_started_before_the_monitor_shows_every_step_and_the_written_status(tmp_path):
    # Issue 26: real agents and monitor, each its own command; the view, there from the start,
    # has numbers for every step (none null) and ends with the status the monitor writes.
    scenario = load_scenario("swarm-ellipse-path-2d", ["control.steps=60"])
    path = write_scenario(scenario, tmp_path)
    router, endpoint = open_router()
    run = ["--run-id", "view-real", "--connect", endpoint]
    view = start_swarm("view", path, *run)
    procs = [view]
    try:
        url = re.search(r"live view at (http://127\.0\.0\.1:\d+/)", view.stderr.readline()).group(1)
        time.sleep(0.5)  # the view's subscriptions reach the router
        monitor = start_swarm("monitor", path, *run, "--out", tmp_path / "out", "--no-plots")
        procs += [monitor] + [start_swarm("agent", path, "--id", i, *run, "--quiet") for i in range(scenario.n)]
        state = None
        while monitor.poll() is None:
            try:
                state = _state(url)
            except OSError:  # the view stops serving as the run ends
                pass
            time.sleep(0.2)
        assert monitor.returncode == 0, explain(monitor, tmp_path / "out")
        assert view.wait(30) == 0
        summary = read_summary(tmp_path / "out")
        assert f"the run ended ({summary['status']})" in view.stderr.read() and summary["status"] == "completed"
        steps = [p for event in state["points"] for p in event["steps"]]
        assert steps and [p[0] for p in steps] == list(range(len(steps)))
        assert all(p[1] is not None and None not in p[3][0] for p in steps)
    finally:
        kill_groups(procs)
        router.close()
