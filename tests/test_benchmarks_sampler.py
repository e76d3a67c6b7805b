"""The /proc samplers of benchmarks/engine.py and agent_threads.py: roles, CPU interpolation, the launch time."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from sampler import RunSampler, _interpolate, launched_at  # noqa: E402


def test_interpolate_is_linear_between_samples_and_clamped_outside():
    series = [(10.0, 1.0), (12.0, 2.0), (13.0, 5.0)]
    assert _interpolate(series, 11.0) == pytest.approx(1.5)  # half-way from 1.0 to 2.0
    assert _interpolate(series, 12.5) == pytest.approx(3.5)  # half-way from 2.0 to 5.0
    assert _interpolate(series, 9.0) == 1.0 and _interpolate(series, 20.0) == 5.0


def test_cpu_over_a_window_sums_the_processes_of_one_role():
    sampler = RunSampler(root=1)
    sampler.role = {1: "launcher", 2: "agent", 3: "agent", 4: "monitor"}
    sampler.cpu = {1: [(0.0, 0.0), (4.0, 4.0)], 2: [(0.0, 0.0), (4.0, 2.0)],
                   3: [(1.0, 1.0), (3.0, 3.0)], 4: [(0.0, 0.0), (4.0, 8.0)]}
    # agents between t = 1 and 3: pid 2 grows 0.5/s (1.0), pid 3 grows 1/s (2.0)
    assert sampler.cpu_s("agent", 1.0, 3.0) == pytest.approx(3.0)
    assert sampler.cpu_s("monitor", 1.0, 3.0) == pytest.approx(4.0)
    assert sampler.cpu_s("agent") == pytest.approx(5.0)  # the last samples: 2.0 + 3.0


def test_roles_from_command_lines_including_fork_server_children():
    sampler = RunSampler(root=1)
    sampler.cmd = {
        1: "python swarm run s.toml",
        2: "python -m agents.monitor s.toml --run-id r --launched-at 12.5",
        3: "python -m agents.agent s.toml --id 0",
        4: "python -m agents.spawner s.toml",
        5: "python -m agents.spawner s.toml",  # forked by 4: an agent
        6: "python -m pytest",
    }
    assert sampler._classify(2, 1) == "monitor"
    assert sampler._classify(3, 1) == "agent"
    assert sampler._classify(4, 1) == "forkserver"
    assert sampler._classify(5, 4) == "agent"
    assert sampler._classify(6, 1) == "other"


def test_launched_at_reads_the_monitors_flag():
    assert launched_at("python -m agents.monitor s.toml --launched-at 1388.743561408 --x") == 1388.743561408
    assert launched_at("python -m agents.monitor s.toml") is None


def test_thread_cpu_puts_each_threads_time_in_its_group():
    import ctypes
    import threading

    from agent_threads import GROUPS, table, thread_cpu

    def spin(seconds):
        end = time.thread_time() + seconds
        while time.thread_time() < end:
            pass

    sampled, done = threading.Event(), threading.Event()

    def worker():
        ctypes.CDLL(None).prctl(15, b"rx-7", 0, 0, 0)  # PR_SET_NAME: the OS name that /proc shows
        spin(0.3)
        done.set()
        sampled.wait(10)

    before = thread_cpu(os.getpid())
    thread = threading.Thread(target=worker)
    thread.start()
    spin(0.2)
    done.wait(10)
    after = thread_cpu(os.getpid())  # while the worker lives: /proc keeps a task only that long
    sampled.set()
    thread.join()
    assert set(after) == set(GROUPS)
    assert after["rx"] - before["rx"] >= 0.25 and after["main"] - before["main"] >= 0.15  # 10 ms ticks
    row = {"kind": "x", "rounds_per_s": 100.0, "agent_us": dict.fromkeys(GROUPS, 1.0), "router_us": 2.0}
    assert table([row]).splitlines()[2] == "| x | 100 | 1.0 | 1.0 | 1.0 | 1.0 | 1.0 | 1.0 | 1.0 | 7.0 | 2.0 |"


def test_the_run_split_names_each_process_and_sums_its_rows():
    from agent_threads import ROLES, role_of, run_cpu, run_table

    assert role_of("agent 3", "python -m agents.engines.forkserver x.toml") == "agents"
    assert role_of("python3", "python bare_worker.py --id 3 --n 10") == "agents"
    assert role_of("python3", "python -m agents.monitor x.toml --run-id r") == "monitor"
    assert role_of("python3", "python -m agents.engines.forkserver x.toml") == "other"  # the fork server
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    try:
        deadline = time.monotonic() + 10
        while child.pid not in (got := run_cpu(os.getpid())) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert got[os.getpid()][0] == "router process" and got[child.pid][0] == "other"
    finally:
        child.kill()
        child.wait()
    row = {"kind": "x", "rounds_per_s": 100.0, "run_us": dict(zip(ROLES, (1000.0, 50.0, 400.0, 2.0))),
           "run_cores": 1.8}
    assert run_table([row]).splitlines()[2] == "| x | 100 | 1000 | 50 | 400 | 2 | 1452 | 1.80 |"
