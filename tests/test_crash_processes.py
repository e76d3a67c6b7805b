"""Crash tolerance on the processes engine: kill -9 at any time, a monitor that dies, rejoin.

Every run goes through a router of the test's own (:class:`fault_util.Watched`), whose
progress messages tell the test how far the run is. Timed bounds come from the code's
constants (start-up allowance, timeouts) with generous slack: the machine is shared.
"""

import os
import random
import signal
import time

import pytest

from conftest import agent_processes, swarm_processes
from fault_util import Watched
from swarm_util import make_scenario, random_positions, read_summary

#: A cycle of 6 in 3D, 3 rounds a step: after one departure at step k the 5 survivors are
#: back below 1e-8 / 1e-6 by step k + 290 (the reference engine, measured for k = 0, 100,
#: 200). A kill at step < 150 takes effect up to ~100 steps later on a loaded machine
#: (telemetry batches, the launcher's reaction), hence 800 steps.
N, STEPS, ROUNDS = 6, 800, 3
#: The latest step a kill is aimed at (a kill takes effect up to ~100 steps later, see above).
LATEST_KILL = 150


def _ring(name, steps=STEPS, **network):
    return make_scenario(name, random_positions(N, 3, seed=5), [0.3, -0.2, 0.1],
                         control={"k_I": 2.0, "step": 0.1, "steps": steps},
                         network={"graph": "cycle", "rounds_per_step": ROUNDS, "timeout_s": 10.0, **network})


def agents_of(launcher_pid):
    """Return ``{sensor id: pid}`` of the agent processes a launcher started."""
    return agent_processes(launcher_pid)


def _finish(run, timeout_s=240.0):
    try:
        run.proc.wait(timeout=timeout_s)
    except Exception:  # noqa: BLE001 - reported below
        pass
    err = run.proc.stderr.read() if run.proc.poll() is not None else "(still running)"
    return run.proc.returncode, err


def _kill_one(run, rng):
    """Kill -9 one random agent at a random moment: a delay after launch, or a step reached."""
    victim = rng.randrange(N)
    if rng.random() < 0.5:
        # Any moment of the start-up (imports, handshakes, READY/START) or of the first steps;
        # the start-up may take well under a second, so never later than step LATEST_KILL.
        delay = rng.uniform(0.0, 2.5)
        end = time.monotonic() + delay
        while time.monotonic() < end and run.step < LATEST_KILL:
            time.sleep(0.005)
        when = f"{delay:.2f} s after launch" if time.monotonic() >= end else f"at step {run.step} (before {delay:.2f} s)"
    else:
        step = rng.randrange(1, LATEST_KILL)
        when = f"at step {step}"
        run.wait_step(step)
    deadline = time.monotonic() + 30.0
    while victim not in (pids := agents_of(run.proc.pid)):
        assert time.monotonic() < deadline and run.proc.poll() is None, "the agents never started"
        time.sleep(0.01)
    os.kill(pids[victim], signal.SIGKILL)
    return victim, when


@pytest.mark.slow
def test_kill_9_of_a_random_agent_at_a_random_time_is_survived(tmp_path):
    rng = random.Random(13)
    for trial in range(20):
        folder = tmp_path / f"t{trial}"
        folder.mkdir()
        run = Watched(_ring(f"kill-{trial}"), folder)
        try:
            victim, when = _kill_one(run, rng)
            code, err = _finish(run)
        finally:
            run.close()
        summary = read_summary(folder / "out")
        left = summary.get("faults", {}).get("departed")
        context = (f"trial {trial}: agent {victim} killed {when}: exit {code}, {summary['reason']!r}, "
                   f"departed {left}, final {summary['final']}\n{err[-2000:]}")
        assert code == 0 and summary["status"] == "completed", context
        departed = summary["faults"]["departed"]
        assert [d["agent"] for d in departed] == [victim], context
        assert summary["final"]["survivors"] == [i for i in range(N) if i != victim], context
        assert abs(summary["final"]["optimality_error"]) < 1e-8, context
        assert summary["final"]["consensus_error"] < 1e-6, context
        print(f"trial {trial}: agent {victim} killed {when}; left after step {departed[0]['last_step']}, "
              f"never started: {departed[0]['never_started']}, silence {departed[0]['silence_s']}")


def _child(launcher_pid, word):
    for pid, cmd in swarm_processes().items():
        try:
            with open(f"/proc/{pid}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid == launcher_pid and word in cmd:
            return pid
    return None


def _trajectory(folder):
    import numpy as np

    with np.load(folder / "trajectory.npz") as data:
        return data["positions"], data["G_hat"]


@pytest.mark.slow
def test_kill_9_of_the_monitor_mid_run_gives_the_results_of_an_uninterrupted_run(tmp_path):
    import numpy as np

    sc = _ring("monitor-kill", steps=2000)
    runs = {}
    for label in ("whole", "monitor-killed"):
        folder = tmp_path / label
        folder.mkdir()
        run = Watched(sc, folder)
        try:
            if label != "whole":
                run.wait_step(100)
                os.kill(_child(run.proc.pid, "agents.monitor"), signal.SIGKILL)
                killed_at, t_kill = run.step, time.monotonic()
                while run.step <= killed_at + 1 and run.proc.poll() is None:
                    time.sleep(0.01)
                caught_up_s = time.monotonic() - t_kill
            code, err = _finish(run)
        finally:
            run.close()
        summary = read_summary(folder / "out")
        assert code == 0 and summary["status"] == "completed", f"{label}: {summary['reason']}\n{err[-2000:]}"
        runs[label] = (summary, *_trajectory(folder / "out"))
    summary, positions, G_hat = runs["monitor-killed"]
    assert summary["faults"]["monitor_restarts"] == 1 and summary["faults"]["departed"] == []
    assert summary["steps"] == runs["whole"][0]["steps"] == 2000
    assert np.array_equal(positions, runs["whole"][1]) and np.array_equal(G_hat, runs["whole"][2])
    for key in ("final", "initial", "steps_to_1e-6"):
        assert summary[key] == runs["whole"][0][key], key
    print(f"monitor killed at step {killed_at}; the new one reported step {run.step} after {caught_up_s:.2f} s; "
          f"{summary['steps']} steps, "
          f"wall {summary['timing']['wall_s']:.2f} s against {runs['whole'][0]['timing']['wall_s']:.2f} s")


def _wait_gone(pids, timeout_s):
    deadline = time.monotonic() + timeout_s
    while any(os.path.exists(f"/proc/{pid}") and _state(pid) != "Z" for pid in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _state(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


@pytest.mark.slow
def test_a_launcher_killed_with_kill_9_leaves_a_readable_folder_marked_interrupted(tmp_path):
    import csv
    import json

    sc = _ring("launcher-kill", steps=100000)
    run = Watched(sc, tmp_path)
    try:
        run.wait_step(200)
        time.sleep(0.6)  # one live period
        live_status = json.loads((tmp_path / "out" / "status.json").read_text())
        with open(tmp_path / "out" / "timeseries.csv") as fh:
            live = list(csv.DictReader(fh))
        children = [pid for pid, _ in swarm_processes().items() if pid != run.proc.pid]
        os.kill(run.proc.pid, signal.SIGKILL)
        run.proc.wait()
        # The monitor notices within a progress period, aborts, writes the folder; the agents end on ABORT.
        assert _wait_gone(children, 30.0), swarm_processes()
    finally:
        run.close()
    out = tmp_path / "out"
    status = json.loads((out / "status.json").read_text())
    summary = read_summary(out)
    assert status["status"] == summary["status"] == "interrupted", status
    assert summary["reason"] == "the launcher died"
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == summary["steps"] + 1 >= 201
    assert [int(r["step"]) for r in rows] == list(range(len(rows)))
    # While it ran: "running", and the rows written so far are those of the final file (the
    # CSV, read after status.json, holds at least the steps status.json counted then).
    assert live_status["status"] == "running" and live_status["steps_complete"] >= 200
    assert len(live) >= live_status["steps_complete"] + 1
    for got, final in zip(live, rows):
        assert {k: v for k, v in got.items() if k != "baseline_optimality_error"} == \
            {k: v for k, v in final.items() if k != "baseline_optimality_error"}
    print(f"launcher killed after step {run.step}; the folder has {len(rows) - 1} steps")
