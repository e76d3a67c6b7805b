"""Helpers of the fault tests: a run through the test's own router, watched step by step."""

import os
import signal
import subprocess
import time

import zenoh

from agents.transport import wire
from agents.transport.zconfig import client_config, open_router
from conftest import agent_processes
from swarm_util import start_swarm, write_scenario

__all__ = ["Watched"]

#: How long a launcher gets to remove its children after SIGINT (ABORT, then its 2 s TERM
#: grace, plus a loaded machine) before the test kills it.
CLOSE_GRACE_S = 15.0


class Watched:
    """A run through a router of the test's own, whose progress messages the test reads."""

    def __init__(self, scenario, tmp_path):
        self.router, self.endpoint = open_router()
        self.session = zenoh.open(client_config(self.endpoint))
        self.step, self.run_id = -1, None
        #: When (time.monotonic) the monitor's first ABORT was seen, or None.
        self.aborted_at = None
        self._sub = self.session.declare_subscriber("swarm/*/progress", self._on_progress)
        self._control = self.session.declare_subscriber("swarm/*/control", self._on_control)
        time.sleep(0.2)
        self.proc = start_swarm("run", write_scenario(scenario, tmp_path), "--connect", self.endpoint,
                                "--out", tmp_path / "out", "--no-plots", "--quiet")

    def _on_progress(self, sample):
        self.run_id = str(sample.key_expr).split("/")[1]
        msg = wire.decode(sample.payload.to_bytes(), wire.run_hash(self.run_id))
        self.step = max(self.step, msg.step)

    def _on_control(self, sample):
        run_id = str(sample.key_expr).split("/")[1]
        try:
            msg = wire.decode(sample.payload.to_bytes(), wire.run_hash(run_id))
        except wire.Dropped:
            return
        if msg.kind == wire.ABORT and msg.sender == wire.MONITOR and self.aborted_at is None:
            self.aborted_at = time.monotonic()

    def wait_step(self, k, timeout_s=90.0):
        """Wait until every agent has reported step ``k``; return the agents' pids by id."""
        deadline = time.monotonic() + timeout_s
        while self.step < k:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"the run never reached step {k}: {self.proc.stderr.read()[-1500:]}")
            time.sleep(0.02)
        return agent_processes()

    def close(self):
        """End the run if it still goes: SIGINT first, so the launcher removes its children
        (each in a process group of its own), SIGKILL after its clean-up time."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=CLOSE_GRACE_S)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._sub.undeclare()
        self._control.undeclare()
        self.session.close()
        self.router.close()
