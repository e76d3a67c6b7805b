"""Scheduled crashes on the processes engine: the launcher kills each victim at its step.

``faults.crashes`` entries with mode ``"kill"`` are carried out here: SIGKILL to the agent
as soon as its telemetry shows the scheduled step reached. The victim sends that telemetry at
the top of the step and then waits, sending nothing (:meth:`agents.agent.robust.RobustSensor.scheduled_fault`),
so it dies at that step however late the SIGKILL comes; ``faults.departed[].killed_at_step``
records the step its telemetry had reached.
"""

import os
import signal
import time

from agents.plan import faults_of
from agents.transport import wire

__all__ = ["Killer"]


class Killer:
    """SIGKILL each scheduled victim once its telemetry shows the scheduled step.

    Parameters
    ----------
    session : zenoh.Session
        The launcher's session.
    keys : agents.transport.wire.Keys
    scenario : scenarios.Scenario
    pid_of : callable int -> int or None
        The process id of agent ``i`` (None if it is not running).
    """

    def __init__(self, session, keys, scenario, pid_of):
        crashes = faults_of(scenario)["crashes"]
        self._at = {c["agent"]: c["step"] for c in crashes if c["mode"] == "kill"}
        self._run, self._pid_of = keys.run, pid_of
        #: Agent -> (wall time of the SIGKILL, the step its telemetry had reached).
        self.killed = {}
        self._subs = [session.declare_subscriber(keys.telemetry(i), self._on_telemetry) for i in self._at]

    def _on_telemetry(self, sample):
        # A zenoh callback: os.kill is a plain system call, nothing here blocks.
        try:
            msg = wire.decode(sample.payload.to_bytes(), self._run)
        except wire.Dropped:
            return
        i = msg.sender
        if msg.kind != wire.TELEMETRY or i not in self._at or i in self.killed:
            return
        reached = msg.step + msg.round - 1
        pid = self._pid_of(i)
        if reached >= self._at[i] and pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
                self.killed[i] = (time.time(), reached)
            except ProcessLookupError:
                pass

    def close(self):
        """Undeclare the subscribers."""
        for sub in self._subs:
            sub.undeclare()

    def annotate(self, result):
        """Add the kill times to the result's ``faults`` block (detection time of each)."""
        block = result.extra.get("faults")
        if not block:
            return
        for entry in block["departed"]:
            kill = self.killed.get(entry["agent"])
            if kill is not None:
                entry["killed_at_step"] = kill[1]
                if entry.get("token_lost_at") is not None:
                    entry["detection_s"] = max(entry["token_lost_at"] - kill[0], 0.0)
