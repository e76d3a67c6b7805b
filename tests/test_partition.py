"""The manual's multi-machine recipe (docs/transport.md) across two network namespaces, and a 2 s cut between them.

Namespace A holds a router, the monitor and half the agents; namespace B a router
joined to A's and the other half. The two are linked by a veth pair with addresses
that exist only inside the namespaces this test makes (10.200.<k>.1 and .2). Mid-run the
link goes down for 2 s: the run must complete with the reference engine's numbers.
The test makes and removes the namespaces itself; it is skipped only where they
cannot be made (not root), and fails there instead in CI (``CI=true``).
"""

import json
import os
import signal
import subprocess
import time
import uuid

import numpy as np
import pytest

from agents.engines.reference import run_reference
from swarm_util import make_scenario, random_positions, read_summary, rel_error, require, swarm_script, write_scenario

N, STEPS = 6, 1500
CUT_S = 2.0


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=20)


class Namespaces:
    """Two namespaces A and B joined by a veth pair; removed on close."""

    def __init__(self):
        tag = uuid.uuid4().hex[:6]
        self.a, self.b = f"swa{tag}", f"swb{tag}"
        self.veth_a, self.veth_b = f"va{tag}", f"vb{tag}"
        k = 1 + int(tag, 16) % 250
        self.addr_a, self.addr_b = f"10.200.{k}.1", f"10.200.{k}.2"
        _ip("netns", "add", self.a)
        try:
            _ip("netns", "add", self.b)
            _ip("link", "add", self.veth_a, "type", "veth", "peer", "name", self.veth_b)
            _ip("link", "set", self.veth_a, "netns", self.a)
            _ip("link", "set", self.veth_b, "netns", self.b)
            for ns, dev, addr in ((self.a, self.veth_a, self.addr_a), (self.b, self.veth_b, self.addr_b)):
                _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
                _ip("-n", ns, "link", "set", dev, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
        except Exception:
            self.close()
            raise

    def link(self, up):
        _ip("-n", self.a, "link", "set", self.veth_a, "up" if up else "down")

    def close(self):
        for ns in (self.a, self.b):  # deleting a namespace removes its end of the veth pair
            _ip("netns", "del", ns, check=False)


NO_NAMESPACES = "network namespaces cannot be made here (not root)"


def _can_make_namespaces():
    if os.geteuid() != 0:
        return False
    try:
        Namespaces().close()
        return True
    except (OSError, subprocess.SubprocessError):
        return False


def _start(ns, *args, err):
    env = dict(os.environ)
    return subprocess.Popen(["ip", "netns", "exec", ns, swarm_script(), *map(str, args)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                            start_new_session=True, env=env)


def _stop(procs):
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _status(out):
    try:
        return json.loads((out / "status.json").read_text())
    except (OSError, ValueError):
        return {}


def _run_with_cut(tmp_path, cut_s, timeout_s):
    """Run the recipe across the namespaces, cut the link for ``cut_s``; return (scenario, monitor exit, info)."""
    sc = make_scenario("partition", random_positions(N, 3, seed=5), [0.3, -0.2, 0.1],
                       control={"k_I": 2.0, "step": 0.1, "steps": STEPS},
                       network={"graph": "cycle", "rounds_per_step": 3, "timeout_s": timeout_s})
    path, out, run_id = write_scenario(sc, tmp_path), tmp_path / "out", "partition-1"
    nets = Namespaces()
    procs = []
    err = open(tmp_path / "stderr.txt", "wb")
    try:
        router_a, router_b = f"tcp/{nets.addr_a}:7447", f"tcp/{nets.addr_b}:7447"
        procs.append(_start(nets.a, "router", "--listen", router_a, err=err))
        procs.append(_start(nets.b, "router", "--listen", router_b, "--connect", router_a, err=err))
        monitor = _start(nets.a, "monitor", path, "--run-id", run_id, "--connect", router_a, "--out", out,
                         "--no-plots", err=err)
        procs.append(monitor)
        for i in range(N):
            ns, router = (nets.a, router_a) if i < N // 2 else (nets.b, router_b)
            procs.append(_start(ns, "agent", path, "--id", i, "--run-id", run_id, "--connect", router, err=err))
        deadline = time.monotonic() + 120.0
        while _status(out).get("steps_complete", -1) < 100:
            assert monitor.poll() is None and time.monotonic() < deadline, (tmp_path / "stderr.txt").read_text()
            time.sleep(0.05)
        before = _status(out)["steps_complete"]
        nets.link(False)
        time.sleep(cut_s)
        nets.link(True)
        during = _status(out)["steps_complete"]
        monitor.wait(timeout=240)
        t_end = time.monotonic()
        _wait_all(procs[2:], 60.0)  # the agents end by themselves (END, or ABORT once the link is back)
        ended = {p.poll() for p in procs[2:]}
        lag = time.monotonic() - t_end
    finally:
        _stop(procs)
        nets.close()
        err.close()
    info = {"before": before, "during": during, "agents_ended": ended, "agents_lag_s": lag,
            "stderr": (tmp_path / "stderr.txt").read_text()[-3000:]}
    return sc, monitor.returncode, read_summary(out), info


def _wait_all(procs, timeout_s):
    deadline = time.monotonic() + timeout_s
    while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
        time.sleep(0.05)


@pytest.mark.slow
def test_a_two_second_cut_between_two_hosts_leaves_the_numbers_unchanged(tmp_path):
    require(_can_make_namespaces(), NO_NAMESPACES)
    sc, code, summary, info = _run_with_cut(tmp_path, CUT_S, 10.0)
    assert code == 0 and info["agents_ended"] == {0}, info
    before, during = info["before"], info["during"]
    assert summary["status"] == "completed" and summary["steps"] == STEPS, summary["reason"]
    assert summary["faults"]["departed"] == []
    ref = run_reference(sc)
    with np.load(tmp_path / "out" / "trajectory.npz") as data:
        assert rel_error(ref.swarm.positions, data["positions"]) <= 1e-9
        assert rel_error(ref.swarm.G_hat, data["G_hat"]) <= 1e-9
    print(f"cut for {CUT_S} s after step {before}; {during} steps complete when the link came back; "
          f"run {summary['timing']['wall_s']:.2f} s of rounds")


@pytest.mark.slow
def test_a_cut_longer_than_timeout_s_fails_cleanly_naming_the_agents_across_it(tmp_path):
    require(_can_make_namespaces(), NO_NAMESPACES)
    sc, code, summary, info = _run_with_cut(tmp_path, 8.0, 2.0)
    assert code == 1 and summary["status"] == "failed", info
    assert "is silent" in summary["reason"] and summary["faults"]["departed"] == [], summary["reason"]
    assert None not in info["agents_ended"], info
    print(f"cut for 8 s with timeout_s = 2: {summary['reason']}; every agent ended "
          f"{info['agents_lag_s']:.1f} s after the monitor")
