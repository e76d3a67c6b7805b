"""Shared fixtures: a guard that fails any test leaving a swarm process behind.

Every process a test starts inherits ``SWARM_TEST_SESSION`` (set here, once per pytest
session), so the guard finds this session's leftovers by scanning ``/proc`` for that
marker and a swarm command line, and never confuses them with another session's.
Under pytest-xdist (``-n 2``) each worker is a session of its own: the worker's id is
appended to the marker, so one worker's guard never sees, nor kills, another's processes.
"""

import os
import signal
import time
import uuid

import pytest

MARKER = "SWARM_TEST_SESSION"
os.environ.setdefault(MARKER, uuid.uuid4().hex)
_WORKER = os.environ.get("PYTEST_XDIST_WORKER")
if _WORKER and not os.environ[MARKER].endswith(f"-{_WORKER}"):
    os.environ[MARKER] = f"{os.environ[MARKER]}-{_WORKER}"
_TAG = f"{MARKER}={os.environ[MARKER]}".encode()
_PATTERNS = (b"agents.agent", b"agents.monitor", b"agents.cli", b"bin/swarm", b"bare_worker", b"forkserver")
GRACE_S = 5.0


def swarm_processes():
    """Return ``{pid: command line}`` of live swarm processes started by this test session."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as fh:
                cmdline = fh.read()
            if not any(p in cmdline for p in _PATTERNS):
                continue
            with open(f"/proc/{entry}/environ", "rb") as fh:
                if _TAG not in fh.read().split(b"\0"):
                    continue
        except OSError:  # gone meanwhile, or not ours to read
            continue
        found[int(entry)] = cmdline.replace(b"\0", b" ").decode(errors="replace").strip()
    return found


def _parent(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return int(fh.read().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def _agent_id(pid, cmd):
    """Return the sensor id of an agent process, or None if ``pid`` is no agent.

    A ``python -m agents.agent ... --id I`` names it on its command line; an agent forked
    by the fork server (agents.engines.forkserver) keeps the server's command line and is
    named ``agent I`` in /proc/PID/comm.
    """
    if "agents.agent" in cmd and "--id " in cmd:
        return int(cmd.split("--id ")[1].split()[0])
    if "forkserver" in cmd:
        try:
            with open(f"/proc/{pid}/comm") as fh:
                comm = fh.read().split()
        except OSError:
            return None
        if len(comm) == 2 and comm[0] == "agent" and comm[1].isdigit():
            return int(comm[1])
    return None


def agent_processes(launcher_pid=None):
    """Return ``{sensor id: pid}`` of this session's live agent processes.

    With ``launcher_pid``, only the agents that launcher started: its children, or the
    children of its fork server.
    """
    out = {}
    for pid, cmd in swarm_processes().items():
        i = _agent_id(pid, cmd)
        if i is None:
            continue
        if launcher_pid is not None:
            parent = _parent(pid)
            if parent != launcher_pid and (parent is None or _parent(parent) != launcher_pid):
                continue
        out[i] = pid
    return out


@pytest.fixture(autouse=True)
def no_swarm_process_left():
    """Fail the test if a swarm process it started is still running after it."""
    yield
    deadline = time.monotonic() + GRACE_S
    left = swarm_processes()
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = swarm_processes()
    if left:
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        pytest.fail(f"{len(left)} swarm process(es) left running: " + "; ".join(list(left.values())[:3]))
