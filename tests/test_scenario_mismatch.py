"""Agents started with another scenario file than the monitor's (a multi-machine run) are refused."""


import pytest

from agents.fingerprint import differing_keys, fingerprint, mismatch_reason
from scenarios import load_scenario
from swarm_util import free_port, kill_groups, read_summary, start_swarm, stop_process, write_scenario

NAME = "fig4a-ellipse-2d-n2"


def test_the_fingerprint_names_the_key_that_differs():
    a = load_scenario(NAME, ["control.steps=30"]).resolved
    b = load_scenario(NAME, ["control.steps=30", "control.step=0.05"]).resolved
    assert fingerprint(a) == fingerprint(load_scenario(NAME, ["control.steps=30"]).resolved)
    assert fingerprint(a) != fingerprint(b)
    assert differing_keys(a, fingerprint(b)) == ["control.step"]
    reason = mismatch_reason(a, 1, fingerprint(b))
    assert "agent 1" in reason and "control.step differs" in reason and "0.1" in reason


@pytest.mark.slow
def test_an_agent_with_another_control_step_fails_the_run_naming_it(tmp_path):
    mine = load_scenario(NAME, ["control.steps=30"])
    theirs = load_scenario(NAME, ["control.steps=30", "control.step=0.05"])
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    path_a, path_b = write_scenario(mine, tmp_path / "a"), write_scenario(theirs, tmp_path / "b")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = ["--run-id", "mismatch-1", "--connect", endpoint]
    router = start_swarm("router", "--listen", endpoint)
    monitor = start_swarm("monitor", path_a, *run, "--out", tmp_path / "out", "--no-plots")
    agents = [start_swarm("agent", path_a if i == 0 else path_b, "--id", i, *run) for i in range(mine.n)]
    try:
        assert monitor.wait(timeout=120) == 1, monitor.stderr.read()
        codes = [a.wait(timeout=60) for a in agents]
        errs = [a.stderr.read() for a in agents]
    finally:
        stop_process(router)
        kill_groups([monitor, *agents])
    s = read_summary(tmp_path / "out")
    assert s["status"] == "failed"
    assert s["reason"].startswith("agent 1 runs another scenario than the monitor: control.step differs"), s["reason"]
    assert all(code != 0 for code in codes)
    assert errs[0].splitlines()[0].startswith("swarm agent 0: starting: scenario fig4a-ellipse-2d-n2 (n = 2)")
    assert "swarm agent 1: ended" in errs[1].splitlines()[-1]
