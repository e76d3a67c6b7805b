"""The agents' fork server (agents.engines.forkserver) and its launcher side (agents.engines.forked)."""

import os
import signal
import time

import pytest

from agents.engines.children import Children
from agents.engines.forked import ForkedChild
from agents.transport.zconfig import open_router
from swarm_util import free_port, make_scenario, random_positions, write_scenario


def _scenario_file(tmp_path):
    sc = make_scenario("fork", random_positions(4, 2, seed=2), [0.0, 0.0],
                       network={"graph": "cycle", "estimator": "dac", "timeout_s": 5.0})
    return write_scenario(sc, tmp_path)


def _comm(pid):
    with open(f"/proc/{pid}/comm") as fh:
        return fh.read().strip()


@pytest.mark.slow
def test_forked_agents_report_exit_codes_run_in_their_own_group_and_are_named(tmp_path):
    path = _scenario_file(tmp_path)
    router, endpoint = open_router()  # agent 1 connects, then waits for neighbours that never come
    nobody = f"tcp/127.0.0.1:{free_port()}"
    with router, Children(str(tmp_path)) as children:
        assert children.start_fork_server(path) is not None
        bad = children.start_forked("agent 9", scenario=path, id=9, run_id="r", connect=nobody, zenoh_config=None)
        waiting = children.start_forked("agent 1", scenario=path, id=1, run_id="r", connect=endpoint,
                                        zenoh_config=None)
        assert isinstance(waiting, ForkedChild)
        assert bad.wait(timeout=30) == 2  # --id 9 of 4 sensors: bad input, as `swarm agent` says
        assert "--id: 9 is not a sensor" in children.last_error("agent 9")
        deadline = time.monotonic() + 30
        while waiting.pid is None or _comm(waiting.pid) != "agent 1":
            assert time.monotonic() < deadline, "the forked agent never named itself"
            time.sleep(0.02)
        assert os.getpgid(waiting.pid) == waiting.pid and waiting.poll() is None
        with pytest.raises(Exception):
            waiting.wait(timeout=0.1)
        time.sleep(1.0)  # into its handshake (a signal during zenoh.open is handled once open returns)
        os.killpg(waiting.pid, signal.SIGTERM)  # SIGTERM ends an agent as Ctrl-C does
        assert waiting.wait(timeout=30) == 130
        server = children.fork_server
    assert server._proc.returncode == 0  # it ended once its stdin closed and its children were reaped


def test_a_kill_9_is_reported_as_a_negative_code_and_the_fallback_is_popen(tmp_path, monkeypatch):
    path = _scenario_file(tmp_path)
    nobody = f"tcp/127.0.0.1:{free_port()}"
    with Children(str(tmp_path)) as children:
        children.start_fork_server(path)
        child = children.start_forked("agent 0", scenario=path, id=0, run_id="r", connect=nobody, zenoh_config=None)
        deadline = time.monotonic() + 30
        while child.pid is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(child.pid, signal.SIGKILL)
        assert child.wait(timeout=30) == -signal.SIGKILL
        assert children.failures() == "agent 0 was killed by SIGKILL"
    from agents.engines import forked

    monkeypatch.setenv("SWARM_FORK_SERVER", "0")
    assert not forked.fork_server_wanted()


def test_an_agent_outliving_a_killed_fork_server_is_watched_through_proc(tmp_path):
    path = _scenario_file(tmp_path)
    router, endpoint = open_router()
    with router, Children(str(tmp_path)) as children:
        server = children.start_fork_server(path)
        child = children.start_forked("agent 2", scenario=path, id=2, run_id="r", connect=endpoint, zenoh_config=None)
        deadline = time.monotonic() + 30
        while child.pid is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(server._proc.pid, signal.SIGKILL)
        server._proc.wait(timeout=30)
        server._reader.join(timeout=30)
        assert child.poll() is None  # still running, no longer the server's to report
        os.killpg(child.pid, signal.SIGKILL)
        assert child.wait(timeout=30) == 1  # its exit code is unknown: 1


def test_a_fork_server_that_cannot_start_leaves_the_launcher_its_popen_path(tmp_path):
    t0 = time.monotonic()
    with Children(str(tmp_path)) as children:
        assert children.start_fork_server(str(tmp_path / "no-such-scenario.toml")) is None
    assert time.monotonic() - t0 < 30  # it says so as soon as the server ends, not after a time-out
    assert "no-such-scenario" in (tmp_path / "fork-server.err").read_text()


def _trace(path):
    """Return ``{event: (monotonic_s, cpu_s)}`` and the modules listed on the ``imported`` line."""
    events, imported = {}, None
    for line in path.read_text().splitlines():
        fields = line.split("\t")
        if fields[0] == "imported":
            imported = [m for m in fields[1].split(",") if m]
        else:
            events.setdefault(fields[0], (float(fields[1]), float(fields[2])))
    return events, imported


def test_the_start_up_timeline_is_ordered_and_a_forked_agent_imports_nothing_itself(tmp_path, monkeypatch):
    from agents.engines.launcher import run_processes
    from swarm_util import completed

    n = 4
    monkeypatch.setenv("SWARM_STARTUP_TRACE", str(tmp_path))
    sc = make_scenario("traced", random_positions(n, 3, seed=4), [0.0, 0.0, 0.0], control={"steps": 3},
                       network={"graph": "cycle", "estimator": "flow", "timeout_s": 10.0})
    got = completed(run_processes(sc, quiet=True))
    launcher, _ = _trace(tmp_path / "launcher.tsv")
    monitor, _ = _trace(tmp_path / "monitor.tsv")
    t0 = launcher["launch"][0]
    assert got.timing["startup_s"] == pytest.approx(monitor["start"][0] - t0, abs=1e-3)
    steps = ("fork", "session", "subscribed", "hello", "heard", "handshake", "token", "start")
    for i in range(n):
        events, imported = _trace(tmp_path / f"agent-{i}.tsv")
        # Everything an agent runs was imported by the fork server: a module imported after
        # the fork costs every agent CPU and private memory.
        assert imported == [], imported
        times = [events[s][0] for s in steps]
        assert t0 <= times[0] and times == sorted(times), events
        cpus = [events[s][1] for s in steps]
        assert cpus == sorted(cpus) and 0 < cpus[-1] < 30.0, events  # its own CPU seconds, from the fork
        assert events["start"][0] >= monitor["start"][0]  # START comes from the monitor
