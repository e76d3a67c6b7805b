"""The processes engine from the command line: bad input, several runs at once, a router
shared between runs, Ctrl-C and a killed agent; no process is ever left behind."""

import os
import signal
import threading
import time

import numpy as np
import pytest
import zenoh

from agents.transport import wire
from agents.cli import main
from agents.engines.reference import run_reference
from agents.transport.zconfig import client_config, open_router
from conftest import agent_processes, swarm_processes
from agents.engines.children import TERM_GRACE_S
from agents.monitor.monitor import DONE_GRACE_S
from swarm_util import (LOAD_SLACK_S, explain, free_port, kill_groups, make_scenario, random_positions, read_summary,
                        start_swarm, stop_process, swarm, write_scenario)

PATH = "swarm-ellipse-path-2d"


@pytest.mark.parametrize("argv, key", [
    (["run", "fig4a-ellipse-2d-n2", "--set", "control.integrator=rk4"], "control.integrator"),
    (["run", PATH, "--connect", "bogus"], "--connect"),
    (["agent", PATH, "--id", "6", "--run-id", "r1", "--connect", "tcp/127.0.0.1:9"], "--id"),
    (["agent", PATH, "--id", "0", "--run-id", "a/b", "--connect", "tcp/127.0.0.1:9"], "--run-id"),
    (["agent", PATH, "--id", "0", "--run-id", "r1", "--connect", "nowhere"], "--connect"),
    (["monitor", PATH, "--run-id", "r1", "--connect", "nope"], "--connect"),
    (["router", "--listen", "nope"], "--listen"),
    (["agent", PATH, "--id", "x", "--run-id", "r1", "--connect", "tcp/127.0.0.1:9"], "--id"),
])
def test_bad_input_is_exit_2_with_one_line(argv, key, tmp_path, capsys):
    out = tmp_path / "out"
    if argv[0] == "run":
        argv = [*argv, "--out", str(out), "--no-plots"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and key in err[0] and "Traceback" not in err[0]
    assert not (out / "summary.json").exists()


def test_bad_scenario_from_a_fresh_process_is_exit_2_and_starts_nothing(tmp_path):
    done = swarm("run", "fig4a-ellipse-2d-n2", "--set", "control.integrator=rk4", "--out", tmp_path / "o")
    assert done.returncode == 2
    assert "control.integrator" in done.stderr and "Traceback" not in done.stderr
    assert swarm_processes() == {}


def _small(name, n, seed, steps=150, graph="cycle", timeout_s=20.0):
    return make_scenario(name, random_positions(n, 3, seed=seed), [0.0, 0.0, 0.0],
                         control={"k_I": 1.0, "step": 0.05, "steps": steps},
                         network={"graph": graph, "rounds_per_step": 2, "timeout_s": timeout_s,
                                  "estimator": "dac"})


#: Seconds between two rounds of the fuzzer's garbage. A flood faster than an agent drains its
#: channels stalls its link and fails the run by timeout (docs/faults.md, "Hostile or broken
#: messages"); on a loaded machine agents drain slowly, so the garbage comes at 50 rounds/s.
FUZZ_PERIOD_S = 0.02


def _fuzz(session, stop):
    junk_state = wire.encode(wire.STATE, wire.run_hash("not-a-run"), 0, 0, 0, 2, np.ones(9))
    while not stop.is_set():
        session.put("swarm/*/agent/*/state", b"garbage")
        session.put("swarm/*/agent/*/state", junk_state)
        session.put("swarm/*/agent/*/telemetry", b"garbage")
        time.sleep(FUZZ_PERIOD_S)


@pytest.mark.slow
def test_two_swarms_share_a_router_without_seeing_each_other(tmp_path):
    router, endpoint = open_router()
    fuzzer = zenoh.open(client_config(endpoint))
    stop = threading.Event()
    thread = threading.Thread(target=_fuzz, args=(fuzzer, stop), daemon=True)
    # Two swarms start at once (11 interpreters): on a loaded machine (load 100+ seen) their
    # start-up outlasts the allowance of timeout_s + 30 s + 0.6 s n (agents.plan), so the
    # timeout is long; it bounds only a failure, never a run that goes well.
    scenarios = [_small("swarm-a", 4, seed=1, timeout_s=60.0),
                 _small("swarm-b", 5, seed=2, graph="path", timeout_s=60.0)]
    try:
        thread.start()
        runs = [start_swarm("run", write_scenario(sc, tmp_path), "--connect", endpoint,
                            "--out", tmp_path / sc.name, "--no-plots", "--quiet") for sc in scenarios]
        codes = [p.wait(timeout=300) for p in runs]
    finally:
        stop.set()
        thread.join()
        fuzzer.close()
        router.close()
    assert codes == [0, 0], "\n".join(explain(p, tmp_path / sc.name) for p, sc in zip(runs, scenarios))
    for sc in scenarios:
        summary = read_summary(tmp_path / sc.name)
        assert summary["status"] == "completed" and summary["n"] == sc.n
        dropped = summary["messages"]["dropped"]
        assert dropped["malformed"] > 0 and dropped["foreign"] > 0
        ref = run_reference(sc)
        # Bit for bit (summary.json writes floats by repr, which reads back exactly).
        assert np.array_equal(ref.swarm.positions[-1], summary["final"]["positions"])


@pytest.mark.slow
def test_routers_monitor_and_agents_as_separate_commands(tmp_path):
    # Two linked routers (as on two hosts): the monitor and agent 0 on one, the rest on the other.
    sc = _small("multi", 3, seed=4, steps=100)
    path = write_scenario(sc, tmp_path)
    first, second = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    run = ["--run-id", "mm-1", "--connect"]
    # Clients come first: they keep retrying until their router listens.
    monitor = start_swarm("monitor", path, *run, first, "--out", tmp_path / "out", "--no-plots")
    agents = [start_swarm("agent", path, "--id", i, *run, first if i == 0 else second) for i in range(sc.n)]
    time.sleep(1.0)
    routers = [start_swarm("router", "--listen", first),
               start_swarm("router", "--listen", second, "--connect", first)]
    try:
        assert monitor.wait(timeout=120) == 0, explain(monitor, tmp_path / "out")
        assert [a.wait(timeout=30) for a in agents] == [0] * sc.n, "\n".join(explain(a) for a in agents)
    finally:
        router_codes = [stop_process(router) for router in routers]
        kill_groups([monitor, *agents])
    assert router_codes == [0, 0]
    summary = read_summary(tmp_path / "out")
    assert summary["status"] == "completed" and summary["engine"] == "processes"
    assert np.array_equal(run_reference(sc).swarm.positions[-1], summary["final"]["positions"])


def _wait_for_agents(count, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        agents = agent_processes()  # {sensor id: pid}
        if len(agents) >= count:
            return agents
        time.sleep(0.1)
    raise AssertionError(f"fewer than {count} agents came up")


@pytest.fixture
def running(tmp_path):
    """Start a long run through a router of the test's own; yield (launcher, wait_for_step)."""
    router, endpoint = open_router()
    watcher = zenoh.open(client_config(endpoint))
    steps = []

    def on_progress(sample):
        try:
            run = wire.run_hash(str(sample.key_expr).split("/")[1])
            steps.append(wire.decode(sample.payload.to_bytes(), run).step)
        except wire.Dropped:
            pass

    sub = watcher.declare_subscriber("swarm/*/progress", on_progress)
    sc = _small("long", 3, seed=6, steps=200000)
    launcher = start_swarm("run", write_scenario(sc, tmp_path), "--connect", endpoint,
                           "--out", tmp_path / "out", "--no-plots", "--quiet")

    def wait_for_step(step, timeout_s=90.0):
        deadline = time.monotonic() + timeout_s
        while not (steps and max(steps) >= step):
            assert time.monotonic() < deadline and launcher.poll() is None, "the run made no progress"
            time.sleep(0.05)

    try:
        yield launcher, wait_for_step
    finally:
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait()
        sub.undeclare()
        watcher.close()
        router.close()


@pytest.mark.slow
def test_ctrl_c_ends_the_run_with_130_and_removes_every_process(running, tmp_path):
    launcher, wait_for_step = running
    wait_for_step(50)
    launcher.send_signal(signal.SIGINT)
    assert launcher.wait(timeout=30) == 130, explain(launcher, tmp_path / "out")
    summary = read_summary(tmp_path / "out")
    assert summary["status"] == "interrupted" and summary["steps"] >= 50


@pytest.mark.slow
def test_a_killed_agent_fails_the_run_quickly(running, tmp_path):
    launcher, wait_for_step = running
    wait_for_step(50)
    agents = _wait_for_agents(3)
    victim = agents[1]
    os.kill(victim, signal.SIGKILL)
    t0 = time.monotonic()
    assert launcher.wait(timeout=60) == 1, explain(launcher, tmp_path / "out")
    # A vanished token waits DONE_GRACE_S for a DONE, then the run fails and is cleaned up.
    assert time.monotonic() - t0 < DONE_GRACE_S + TERM_GRACE_S + LOAD_SLACK_S, explain(folder=tmp_path / "out")
    summary = read_summary(tmp_path / "out")
    assert summary["status"] == "failed" and "[1]" in summary["reason"], summary["reason"]
    assert summary["steps"] >= 50
