"""The launcher's side of the fork server (:mod:`agents.engines.forkserver`).

:class:`ForkServer` starts the server as a fresh interpreter, sends it one request per
agent (pipelined: no round trip per agent) and reads its replies on a thread of its own;
each agent it forks is a :class:`ForkedChild`, which looks like the ``subprocess.Popen``
of the agent to the rest of the launcher (``pid``, ``returncode``, ``poll``, ``wait``,
``kill``), so the children's clean-up, the scheduled kills and the supervisor work alike.

``SWARM_FORK_SERVER=0`` in the environment turns it off: every agent is then its own
``python -m agents.agent`` (as a ``swarm agent`` started by hand always is).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

__all__ = ["ForkServer", "ForkedChild", "fork_server_wanted", "process_running"]

#: How long the launcher waits for the server's imports (a loaded machine is slow).
READY_TIMEOUT_S = 60.0
#: How long closing the server waits for it to fork the requests it has already read.
CLOSE_TIMEOUT_S = 5.0


def fork_server_wanted():
    """Return True unless ``SWARM_FORK_SERVER=0`` asks for one interpreter per agent."""
    return os.environ.get("SWARM_FORK_SERVER", "1") != "0"


class ForkedChild:
    """An agent forked by the fork server, with the face of a ``subprocess.Popen``.

    ``pid`` is None until the server has forked it; ``returncode`` is set when the server
    has reaped it (negative: killed by that signal). If the server itself dies, a child
    still running is watched through ``/proc``; its exit code is then unknown, and 1.
    """

    def __init__(self, name):
        self.args = name
        self.pid, self.returncode = None, None
        self._forked, self._ended = threading.Event(), threading.Event()
        self._orphaned = False

    def _set_pid(self, pid):
        self.pid = pid
        self._forked.set()

    def _set_exit(self, code):
        self.returncode = code
        self._forked.set()
        self._ended.set()

    def poll(self):
        """Return the exit code, or None while the agent runs."""
        if self.returncode is None and self._orphaned and not process_running(self.pid):
            self._set_exit(1)
        return self.returncode

    def wait(self, timeout=None):
        """Wait for the agent to end; return its exit code (``subprocess.TimeoutExpired`` past ``timeout``)."""
        if not self._ended.wait(timeout):
            raise subprocess.TimeoutExpired(self.args, timeout)
        if self.returncode is None:  # the server died before it could report this child
            return self._wait_orphan(timeout)
        return self.returncode

    def _wait_orphan(self, timeout):
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(0.05)
        return self.returncode

    def send_signal(self, sig):
        """Send ``sig`` to the agent (nothing if it has ended or is not forked yet)."""
        if self.pid is not None and self.returncode is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def kill(self):
        """SIGKILL the agent."""
        self.send_signal(signal.SIGKILL)

    def terminate(self):
        """SIGTERM the agent."""
        self.send_signal(signal.SIGTERM)


def process_running(pid):
    """Return True if process ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


class ForkServer:
    """A running fork server and the agents it forked.

    Parameters
    ----------
    scenario_path : str
        The run's scenario file: loaded once, in the server.
    log_path : str
        The server's own stderr.

    Raises
    ------
    RuntimeError
        If the server does not come up (its log says why).
    """

    def __init__(self, scenario_path, log_path):
        self.log_path = log_path
        self.children = {}
        self._closed = threading.Event()
        with open(log_path, "wb") as err:
            self._proc = subprocess.Popen([sys.executable, "-m", "agents.engines.forkserver", scenario_path],
                                          stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err,
                                          start_new_session=True)
        ready = threading.Event()  # set on "ready", or when the server's stdout ends
        self._up = False
        self._reader = threading.Thread(target=self._read, args=(ready,), name="fork-server", daemon=True)
        self._reader.start()
        try:
            up = ready.wait(READY_TIMEOUT_S) and self._up
        except BaseException:  # Ctrl-C meanwhile: no server left behind
            self.stop()
            raise
        if not up:
            self.stop()
            raise RuntimeError(f"the fork server did not start (see {log_path})")

    def start(self, name, log_path, **agent):
        """Ask for agent ``name`` (``agent``: scenario, id, run_id, connect, zenoh_config); return its ForkedChild."""
        child = ForkedChild(name)
        self.children[name] = child
        line = json.dumps({"name": name, "log": log_path, **agent}) + "\n"
        try:
            self._proc.stdin.write(line.encode())
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            child._set_exit(1)  # the server is gone: this agent never started
        return child

    def _read(self, ready):
        for raw in self._proc.stdout:
            what, _, rest = raw.decode(errors="replace").rstrip("\n").partition(" ")
            if what == "ready":
                self._up = True
                ready.set()
            elif what == "closed":
                self._closed.set()
            elif what in ("pid", "exit"):
                value, _, name = rest.partition(" ")
                child = self.children.get(name)
                if child is not None:
                    (child._set_pid if what == "pid" else child._set_exit)(int(value))
        ready.set()  # the server is gone (before "ready": it did not come up)
        # A child it forked and did not report ended may still run.
        for child in self.children.values():
            if child.returncode is None:
                if child.pid is None:
                    child._set_exit(1)
                else:
                    child._orphaned = True
                    child._ended.set()
        self._closed.set()

    def close(self):
        """Tell the server that no more agents come; return once every request read is forked."""
        try:
            self._proc.stdin.close()
        except OSError:
            pass
        self._closed.wait(CLOSE_TIMEOUT_S)

    def stop(self):
        """Wait for the server to end (it does once its children are reaped); kill it past a grace period."""
        self.close()
        self._stop()

    def _stop(self):
        try:
            self._proc.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(self._proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            self._proc.wait()
        self._reader.join(CLOSE_TIMEOUT_S)
