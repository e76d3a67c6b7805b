"""Rejoin on the processes engine: a crashed sensor's new process re-enters the running swarm.

Real processes through a router of the test's own (:class:`fault_util.Watched`): the
launcher restarts the sensor (``faults.crashes[k].restart_after_s``), or the test starts
``swarm agent`` by hand for the departed id. Either way the run completes with every
sensor in it and the final placement optimal for all n.
"""

import subprocess
import time

import numpy as np
import pytest

from agents.engines.reference_faults import run_recorded
from consensus.problem.placement import local_term
from fault_util import Watched
from swarm_util import make_scenario, random_positions, read_summary, start_swarm, write_scenario

#: A cycle of 6 in 3D, 3 rounds a step (as tests/test_crash_processes.py). The rejoiner
#: comes back at its initial position some 200 to 2000 steps after its crash (the restart
#: delay, its interpreter's start-up: 1 to 10 s under load, at 100 to 300 steps/s), and
#: the swarm of 6 is back below 1e-8 / 1e-6 within ~400 steps of that (reference engine).
N, ROUNDS, VICTIM, CRASH_STEP = 6, 3, 2, 100


def _ring(name, steps, crash):
    import tomllib

    from scenarios import dump_toml, validate

    sc = make_scenario(name, random_positions(N, 3, seed=5), [0.3, -0.2, 0.1],
                       control={"k_I": 2.0, "step": 0.1, "steps": steps},
                       network={"graph": "cycle", "rounds_per_step": ROUNDS, "timeout_s": 10.0})
    raw = tomllib.loads(dump_toml(sc.resolved))
    return validate({**raw, "faults": {"crashes": [crash]}})


def _finish(run, timeout_s=400.0):
    try:
        run.proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        pass
    err = run.proc.stderr.read() if run.proc.poll() is not None else "(still running)"
    return run.proc.returncode, err


def _check_rejoined(sc, folder, context):
    """The summary and trajectory of a run where VICTIM left and came back; return (left, back)."""
    summary = read_summary(folder)
    context = (f"{context}\nsummary: {summary.get('status')!r}, {summary.get('reason')!r}, "
               f"dropped {summary.get('messages')}")
    assert summary["status"] == "completed", context
    faults, final = summary["faults"], summary["final"]
    assert len(faults["departed"]) == 1 and len(faults["rejoined"]) == 1, f"{context}\n{faults}"
    (left,), (back,) = faults["departed"], faults["rejoined"]
    assert left["agent"] == back["agent"] == VICTIM and back["step"] > left["last_step"] >= CRASH_STEP, faults
    assert faults["survivors"] == final["survivors"] == list(range(N)) and final["n"] == N, final
    assert abs(final["optimality_error"]) < 1e-8 and final["consensus_error"] < 1e-6, final
    assert back["detection_s"] is not None and back["detection_s"] >= 0.0, back
    # Nothing the rejoiner and its neighbours sent each other lacked a block or had the wrong length.
    assert summary["messages"]["dropped"]["wrong_shape"] == 0, summary["messages"]
    data = np.load(folder / "trajectory.npz")
    positions, K = data["positions"], back["step"]
    # A fresh process knows nothing of its past: it comes back at its initial position,
    # with x = phi there (G_hat = n_alive phi, n_alive counting it: all six).
    assert np.array_equal(positions[K, VICTIM], sc.positions[VICTIM])
    phi = local_term(sc.positions[VICTIM], sc.law().p, sc.law().c[VICTIM])
    assert np.array_equal(data["G_hat"][K, VICTIM], N * phi)
    # Until then it stands where it last reported.
    assert (positions[left["last_step"] + 1:K, VICTIM] == positions[left["last_step"], VICTIM]).all()
    # The reference model of the same departure and rejoin: bit for bit up to its last report; after
    # it, each sensor counts the departure and the rejoin in n_alive at the step it learns of
    # them (timing), so only the end point is compared: both optimal for all six.
    ref = run_recorded(sc, {VICTIM: left["last_step"]}, {VICTIM: K})
    last = left["last_step"]
    assert np.array_equal(positions[:last + 1], ref.positions[:last + 1])
    assert np.array_equal(data["G_hat"][:last + 1], ref.G_hat[:last + 1])
    assert ref.alive[-1].all() and abs(ref.optimality_error[-1]) < 1e-8
    gap = np.abs(positions[-1] - ref.positions[-1]).max()
    print(f"final positions: processes vs the reference rejoin model differ by {gap:.2e}")
    return left, back


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["kill", "exit"])
def test_a_crash_with_restart_after_s_rejoins_and_the_placement_is_optimal_for_all_n(tmp_path, mode):
    sc = _ring("rejoin", 5000, {"agent": VICTIM, "step": CRASH_STEP, "mode": mode, "restart_after_s": 0.5})
    run = Watched(sc, tmp_path)
    try:
        code, err = _finish(run)
    finally:
        run.close()
    out = run.proc.stdout.read()
    left, back = _check_rejoined(sc, tmp_path / "out", f"exit {code}; stderr: ...{err[-3000:]}")
    assert code == 0 and f"rejoined: agent {VICTIM} from step {back['step']}" in out, out
    # The launcher's restart came restart_after_s after it saw the process end (polled every 50 ms).
    assert back["restarted_at"] - left["token_lost_at"] >= 0.5 - 0.05, (left, back)
    print(f"agent {VICTIM} ({mode}) left after step {left['last_step']}, back at step {back['step']}: "
          f"{back['detection_s']:.2f} s from its restart to its re-admission")


@pytest.mark.slow
def test_swarm_agent_by_hand_for_a_departed_id_rejoins_the_running_swarm(tmp_path):
    sc = _ring("rejoin-by-hand", 6000, {"agent": VICTIM, "step": CRASH_STEP, "mode": "kill"})
    run = Watched(sc, tmp_path)
    agent = None
    try:
        run.wait_step(CRASH_STEP)
        assert run.run_id is not None
        # The launcher kills it once its telemetry shows the step: wait for its token to go.
        key, deadline = f"swarm/{run.run_id}/alive/{VICTIM}", time.monotonic() + 60.0
        while any(True for _ in run.session.liveliness().get(key, timeout=5.0)):
            assert time.monotonic() < deadline and run.proc.poll() is None, "the victim's token never went"
            time.sleep(0.05)
        path = write_scenario(sc, tmp_path)
        agent = start_swarm("agent", path, "--id", VICTIM, "--run-id", run.run_id, "--connect", run.endpoint)
        code, err = _finish(run)
        agent_code = agent.wait(timeout=120)
    finally:
        if agent is not None and agent.poll() is None:
            agent.kill()
            agent.wait()
        run.close()
    agent_err = agent.stderr.read()
    left, back = _check_rejoined(sc, tmp_path / "out", f"exit {code}; stderr: ...{err[-2000:]}\n"
                                                        f"agent: {agent_err[-2000:]}")
    assert code == 0 and agent_code == 0, agent_err
    assert f"back in the run from step {back['step']}" in agent_err
    assert "restarted_at" not in back  # by hand: measured from its token's return
    print(f"by hand: agent {VICTIM} back at step {back['step']} ({back['detection_s']:.2f} s "
          "from its new token to its re-admission)")
