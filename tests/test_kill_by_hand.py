"""A scheduled kill with no launcher to send it: the agent sends SIGKILL to itself, at its step."""

import signal
import tomllib

import pytest

from agents.agent.robust import KILL_WAIT
from scenarios import dump_toml, validate
from swarm_util import free_port, kill_groups, make_scenario, random_positions, read_summary, start_swarm, stop_process, \
    write_scenario

#: A timeout far above a round on a loaded machine: the kill waits half of it (KILL_WAIT).
STEP, TIMEOUT_S = 20, 6.0


def _ring_with_a_kill(n=4):
    sc = make_scenario("kill-by-hand", random_positions(n, 3, seed=3), [0.3, -0.2, 0.1],
                       control={"k_I": 2.0, "step": 0.05, "steps": 400},
                       network={"graph": "cycle", "rounds_per_step": 2, "timeout_s": TIMEOUT_S, "estimator": "flow"})
    raw = tomllib.loads(dump_toml(sc.resolved))
    return validate({**raw, "faults": {"crashes": [{"agent": 1, "step": STEP, "mode": "kill"}]}})


@pytest.mark.slow
def test_an_agent_started_by_hand_kills_itself_at_its_step_and_the_run_goes_on(tmp_path):
    sc = _ring_with_a_kill()
    path = write_scenario(sc, tmp_path)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = ["--run-id", "kill-by-hand", "--connect", endpoint]
    router = start_swarm("router", "--listen", endpoint)
    monitor = start_swarm("monitor", path, *run, "--out", tmp_path / "out", "--no-plots")
    agents = [start_swarm("agent", path, "--id", i, *run) for i in range(sc.n)]
    try:
        code = monitor.wait(timeout=180)
        codes = [a.wait(timeout=60) for a in agents]
        errs = [a.stderr.read() for a in agents]
        context = f"monitor {code}: {monitor.stderr.read()[-2000:]}\nagents {codes}: {[e[-500:] for e in errs]}"
    finally:
        stop_process(router)
        kill_groups([monitor, *agents])
    assert code == 0, context
    assert codes[1] == -signal.SIGKILL and codes[0] == codes[2] == codes[3] == 0, context
    wait_s = KILL_WAIT * TIMEOUT_S
    assert f"no SIGKILL came within {wait_s:g} s of step {STEP} (faults.crashes); it sends it itself" in errs[1]
    s = read_summary(tmp_path / "out")
    (gone,) = s["faults"]["departed"]
    assert gone["agent"] == 1 and gone["cause"] == "kill" and gone["last_step"] == STEP, (gone, context)
    assert s["faults"]["survivors"] == [0, 2, 3] and s["steps"] == 400
    assert s["final"]["consensus_error"] < 1e-6, s["final"]
