"""Faults on the processes engine (real processes, real Zenoh): crashes, loss, delay, stalls,
external kills and Ctrl-C; the reference simulator as the yardstick and for plain dac's bias."""

import csv
import math
import os
import signal
import time
import tomllib

import numpy as np
import pytest

from agents.engines.launcher import ABORT_WAIT_S, run_processes
from agents.engines.children import TERM_GRACE_S
from agents.engines.reference import run_reference
from agents.monitor.faultwatch import FaultWatch
from agents.plan import plan_run
from conftest import swarm_processes
from consensus.faults.runs import run_with_faults
from fault_util import Watched
from scenarios import dump_toml, load_scenario, validate
from agents.transport.zconfig import LEASE_MS
from swarm_util import (LOAD_SLACK_S, load_allowance, explain, make_scenario, random_positions, read_summary, rel_error, swarm,
                        write_scenario)

#: The latest a killed agent's liveliness token goes: at once when the router sees its socket
#: close, else when its lease (zconfig.LEASE_MS) runs out, plus what load adds to the router's
#: and the launcher's (or monitor's) threads that record it. A detection by the neighbours'
#: timeout instead (network.timeout_s, 5-10 s in these runs) stays above it.
TOKEN_GONE_S = LEASE_MS / 1000.0 + load_allowance(2)


def _ring(name, n=6, steps=80, m=2, estimator="flow", faults=None, timeout_s=20.0, seed=5):
    sc = make_scenario(name, random_positions(n, 3, seed=seed), [0.3, -0.2, 0.1],
                       control={"k_I": 2.0, "step": 0.05, "steps": steps},
                       network={"graph": "cycle", "rounds_per_step": m, "timeout_s": timeout_s,
                                "estimator": estimator})
    if faults is None:
        return sc
    raw = tomllib.loads(dump_toml(sc.resolved))
    return validate({**raw, "faults": faults})


def _completed(result):
    assert result.status == "completed", explain(result)
    return result


@pytest.mark.slow
def test_flow_on_processes_reproduces_the_fault_simulator():
    sc = _ring("flow-exact")
    sim = run_with_faults(sc.law(), sc.positions, sc.graph(), 80, rounds_per_step=2, estimator="flow")
    got = _completed(run_processes(sc, quiet=True))
    assert np.array_equal(sim.positions, got.swarm.positions)              # bit for bit (docs)
    assert np.array_equal(sim.G_hat, got.swarm.G_hat)
    assert got.extra["messages"]["dropped_total"] == 0
    assert rel_error(sim.positions[0], sim.positions[-1]) > 1e-3           # it did move
    ref = run_reference(sc)                                                  # registered as "flow"
    assert np.array_equal(ref.swarm.positions, sim.positions)


@pytest.mark.slow
def test_message_loss_processes_equal_the_simulator_and_converge_dac_does_not():
    sc = load_scenario("faults-cycle8-loss")
    assert sc["faults"]["loss"] == 0.1 and sc["network"]["estimator"] == "flow"
    got = _completed(run_processes(sc, quiet=True))
    ref = run_reference(sc)
    assert np.array_equal(ref.swarm.positions, got.swarm.positions)        # lost messages included
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat)
    assert got.swarm.consensus_error[-1] < 1e-6
    assert got.swarm.optimality_error[-1] < 1e-8
    lost = got.extra["messages"]["dropped"]["lost"]
    rounds = sc["control"]["steps"] * sc["network"]["rounds_per_step"] * 2 * sc.n
    assert lost == ref.swarm.lost and 0.08 < lost / rounds < 0.12
    dac = run_reference(load_scenario("faults-cycle8-loss", ["network.estimator=dac"]))
    assert dac.swarm.consensus_error[-1] > 1e-3                              # why "flow" exists


@pytest.mark.slow
def test_a_delay_changes_the_timing_and_never_the_numbers():
    delay_s, steps, m = 0.01, 50, 2
    sc = _ring("delayed", n=4, steps=steps, m=m, faults={"loss": 0.1, "delay_s": delay_s})
    got = _completed(run_processes(sc, quiet=True))
    # Each agent sleeps a uniform [0, delay_s] before each of its steps * m round messages, in
    # its own loop, after START: the rounds take at least the sum of 100 such draws (mean
    # 0.5 s, sd 0.029 s; 5 sd below the mean is 0.36 s, and a run without delays ~0.05 s idle).
    rounds = steps * m
    assert got.timing["wall_s"] >= rounds * delay_s / 2 - 5 * delay_s * math.sqrt(rounds / 12), got.timing
    plain = _ring("delayed", n=4, steps=steps, m=m, faults={"loss": 0.1})
    ref = run_reference(plain)
    assert np.array_equal(ref.swarm.positions, got.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat)


def _run_cli(tmp_path, scenario, *extra, timeout=120):
    out = tmp_path / "out"
    t0 = time.monotonic()
    done = swarm("run", scenario, "--out", out, "--no-plots", "--quiet", *extra, timeout=timeout)
    return done, out, time.monotonic() - t0


@pytest.mark.slow
def test_killing_one_agent_of_a_cycle_of_ten_the_survivors_reconverge(tmp_path):
    done, out, _ = _run_cli(tmp_path, "faults-cycle10-kill")
    assert done.returncode == 0, explain(done, out)
    s = read_summary(out)
    faults = s["faults"]
    (gone,) = faults["departed"]
    assert gone["agent"] == 4 and gone["cause"] == "kill"
    assert gone["last_step"] == gone["killed_at_step"] == 150, gone       # it waits at its step for the kill
    assert 0.0 <= gone["detection_s"] < TOKEN_GONE_S, gone       # by the token, long before timeout_s = 10 s
    assert faults["survivors"] == [0, 1, 2, 3, 5, 6, 7, 8, 9]
    final = s["final"]
    assert final["n"] == 9 and final["survivors"] == faults["survivors"] and len(final["positions"]) == 9
    assert final["lower_bound"] == pytest.approx(9 ** 2 / 3)                # the survivors' own bound
    assert final["consensus_error"] < 1e-6
    assert final["optimality_error"] < 1e-8
    assert gone["step"] < faults["recovered_step"] < s["steps"]
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["n_alive"] == "10" and rows[-1]["n_alive"] == "9"
    jump = float(rows[gone["step"] + 1]["consensus_error"])
    assert jump > 1e-2                                                       # the departure was felt
    _survivors_keep_the_sum(out, faults["survivors"])
    # Plain dac under the same crash keeps a permanent bias (reference simulator).
    dac = run_reference(load_scenario("faults-cycle10-kill", ["network.estimator=dac"]))
    assert dac.swarm.consensus_error[-1] > 1e-2
    assert dac.swarm.optimality_error[-1] > 1e-2


@pytest.mark.slow
def test_killing_the_hub_of_a_star_fails_cleanly_within_timeout(tmp_path):
    sets = ["network.estimator=flow", "network.timeout_s=5.0", "faults.crashes=[{agent=0, step=40}]"]
    done, out, elapsed = _run_cli(tmp_path, "swarm-star-ellipse-2d-n7", *[a for o in sets for a in ("--set", o)])
    assert done.returncode == 1, explain(done, out)
    s = read_summary(out)
    assert s["status"] == "failed", explain(done, out)
    assert "agent 0 left the run" in s["reason"] and "disconnected" in s["reason"]
    assert "[[1], [2], [3], [4], [5], [6]]" in s["reason"]
    assert [d["agent"] for d in s["faults"]["departed"]] == [0]
    assert s["steps"] >= 40
    # The departure fails the run at once: start-up, the steps, the clean-up, never a timeout.
    plan = plan_run(load_scenario("swarm-star-ellipse-2d-n7", sets))
    assert elapsed < plan.startup_s + TERM_GRACE_S + LOAD_SLACK_S, explain(done, out)
    assert swarm_processes() == {}


@pytest.fixture
def watched(tmp_path):
    runs = []

    def start(scenario):
        runs.append(Watched(scenario, tmp_path))
        return runs[-1]

    yield start
    for run in runs:
        run.close()


def _silence_window(sc):
    """The monitor's window for SILENT reports (two watchdog ticks and a little)."""
    return FaultWatch(sc, plan_run(sc)).silence_window()


def _long_flow(n=6, steps=200000, **faults):
    return _ring("long-flow", n=n, steps=steps, m=2, timeout_s=3.0, faults=faults or None)


def _survivors_keep_the_sum(out, alive, rtol=1e-9):
    """The invariant of "flow": the survivors' mean G_hat_i is the survivors' true G."""
    from consensus.problem.placement import local_term

    data = np.load(out / "trajectory.npz")
    s, G_hat = data["positions"][-1], data["G_hat"][-1]
    sc = load_scenario(str(out / "scenario.toml"))
    G = sum(local_term(s[i], sc.target, sc.c[i]) for i in alive)
    mean = G_hat[alive].mean(axis=0)
    assert np.abs(mean - G).max() <= rtol * np.abs(G).max()


@pytest.mark.slow
def test_an_agent_killed_from_outside_is_a_departure_of_a_flow_run(tmp_path, watched):
    run = watched(_ring("outside-kill", n=6, steps=300, m=4, timeout_s=5.0))
    os.kill(run.wait_step(60)[2], signal.SIGKILL)
    assert run.proc.wait(timeout=120) == 0, explain(run.proc, tmp_path / "out")
    s = read_summary(tmp_path / "out")
    assert s["status"] == "completed" and s["steps"] == 300
    (gone,) = s["faults"]["departed"]
    assert gone["agent"] == 2 and gone["cause"] == "external" and gone["silence_s"] < TOKEN_GONE_S
    assert gone["last_step"] >= 60
    assert s["final"]["n"] == 5 and s["final"]["survivors"] == [0, 1, 3, 4, 5]
    with open(tmp_path / "out" / "timeseries.csv") as fh:
        errors = [float(row["consensus_error"]) for row in csv.DictReader(fh)]
    assert errors[-1] < 1e-3 * max(errors[gone["step"]:])                  # it re-converged
    _survivors_keep_the_sum(tmp_path / "out", [0, 1, 3, 4, 5])


@pytest.mark.slow
def test_a_stalled_agent_fails_the_run_within_timeout_naming_it(tmp_path):
    sc = _ring("stall", n=5, steps=100000, m=2, timeout_s=2.0, faults={"stalls": [{"agent": 2, "step": 40}]})
    done, out, elapsed = _run_cli(tmp_path, write_scenario(sc, tmp_path))
    assert done.returncode == 1, explain(done, out)
    s = read_summary(out)
    assert s["status"] == "failed" and "agent 2 is silent" in s["reason"], explain(done, out)
    assert 0 < s["steps"] <= 40    # complete steps: telemetry still queued in blocked agents is not counted
    # From START: the steps up to 40, then the neighbours' timeout (at most 1.2 timeout_s, see
    # watchdog.tick_s) and the monitor's window for their reports.
    assert s["timing"]["wall_s"] < 1.2 * sc.timeout_s + _silence_window(sc) + LOAD_SLACK_S, explain(done, out)


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["flow", "dac"])
def test_a_frozen_agent_sigstop_fails_the_run_naming_it(tmp_path, watched, estimator):
    # "dac" without [faults] runs the plain loop: its timeouts name the silent neighbour too.
    sc = _ring("frozen", n=5, steps=200000, m=2, timeout_s=3.0, estimator=estimator)
    run = watched(sc)
    os.kill(run.wait_step(50)[3], signal.SIGSTOP)
    t0 = time.monotonic()
    assert run.proc.wait(timeout=60) == 1, explain(run.proc, tmp_path / "out")
    s = read_summary(tmp_path / "out")
    assert s["status"] == "failed" and "agent 3 is silent" in s["reason"], explain(run.proc, tmp_path / "out")
    # The monitor aborts the run after the neighbours' timeout (at most 1.2 timeout_s, see
    # watchdog.tick_s) and its window for their reports. (What follows, the processes' exits
    # and the results folder, is CPU work that a loaded machine stretches: 2.4-30 s seen.)
    limit = 1.2 * sc.timeout_s + _silence_window(sc) + LOAD_SLACK_S
    assert run.aborted_at is not None and run.aborted_at - t0 < limit, (run.aborted_at - t0, limit)


@pytest.mark.slow
@pytest.mark.parametrize("target, sig", [("group", signal.SIGINT), ("launcher", signal.SIGINT),
                                         ("launcher", signal.SIGTERM)])
def test_ctrl_c_stops_every_child_in_time_and_writes_an_interrupted_folder(tmp_path, watched, target, sig):
    # SIGTERM to the launcher is handled like Ctrl-C: no child is left behind. At the latest the
    # launcher waits ABORT_WAIT_S for the monitor, then SIGTERM and TERM_GRACE_S before SIGKILL;
    # the signal's delivery, the launcher's and the kernel's reaping wait for a core under load.
    limit = ABORT_WAIT_S + TERM_GRACE_S + load_allowance(3)
    run = watched(_long_flow(n=4, loss=0.05))
    run.wait_step(50)
    t0 = time.monotonic()
    if target == "group":
        os.killpg(run.proc.pid, sig)
    else:
        run.proc.send_signal(sig)
    children = {pid for pid, cmd in swarm_processes().items() if pid != run.proc.pid}
    assert children
    while set(swarm_processes()) & children and time.monotonic() - t0 < 2 * limit:
        time.sleep(0.02)
    assert not set(swarm_processes()) & children
    assert time.monotonic() - t0 < limit, (time.monotonic() - t0, limit)   # every child is gone
    assert run.proc.wait(timeout=30) == 130, explain(run.proc, tmp_path / "out")
    s = read_summary(tmp_path / "out")
    assert s["status"] == "interrupted" and s["steps"] >= 50, explain(folder=tmp_path / "out")
    assert s["faults"]["dropped"]["lost"] > 0


@pytest.mark.slow
def test_an_agent_that_exits_as_scheduled_and_plain_dac_keeps_its_bias(tmp_path):
    # Plain dac under [faults] runs the fault-surviving loop too: it goes on, biased.
    sc = _ring("exit-dac", n=6, steps=200, m=3, estimator="dac", faults={"crashes": [{"agent": 1, "step": 30, "mode": "exit"}]})
    done, out, _ = _run_cli(tmp_path, write_scenario(sc, tmp_path))
    assert done.returncode == 0, explain(done, out)
    s = read_summary(out)
    (gone,) = s["faults"]["departed"]
    assert gone["agent"] == 1 and gone["cause"] == "exit" and gone["last_step"] == 30
    assert s["final"]["n"] == 5 and s["steps"] == 200
    assert s["final"]["consensus_error"] > 1e-2                             # the bias of first-order dac
    flow = run_reference(_ring("exit-flow", n=6, steps=200, m=3, faults=sc["faults"]))
    assert flow.swarm.consensus_error[-1] < 1e-2 * s["final"]["consensus_error"]
