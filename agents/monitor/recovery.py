"""A monitor that replaces one that died: it asks the agents to replay their telemetry.

The launcher starts a new monitor (``--recover``) when the monitor process dies. The
new one publishes REPLAY on ``control`` with a nonce of its own, every
:data:`REPLAY_PERIOD_S` until every agent is accounted for; each agent then publishes
again, once per nonce, every report it has sent (step 0 first,
:meth:`agents.transport.telemetry.TelemetryMixin.replay`) and goes on. The new monitor
so gets every step, including those it missed, and builds the same result as an
uninterrupted run. A replayed batch that arrives after the same steps came live is
ignored (it is not a drop).

An agent that sends nothing and holds no token for :data:`RECOVER_GRACE_S` left the run
while no monitor watched: its reports left with it, and it counts as a departure after
the last step the new monitor has of it.
"""

import secrets
import time

from agents.transport import wire

__all__ = ["RECOVER_GRACE_S", "REPLAY_PERIOD_S", "Recovery"]

REPLAY_PERIOD_S, RECOVER_GRACE_S = 0.5, 2.0


class Recovery:
    """The replay requests of a replacement monitor and its view of who is still there.

    Parameters
    ----------
    monitor : agents.monitor.monitor.Monitor
    """

    def __init__(self, monitor):
        self.monitor = monitor
        self.nonce = secrets.randbelow(2 ** 31 - 1)
        self._t0, self._last = time.monotonic(), 0.0
        self.heard = set()

    def new(self, msg):
        """Note a TELEMETRY message; return False if it only repeats steps already stored."""
        self.heard.add(msg.sender)
        self.monitor.alive.add(msg.sender)  # it reports: it is alive, whatever the token history says
        collector = self.monitor.collector
        first, count = msg.step, msg.round
        if 0 <= first and count >= 1 and first + count <= collector.steps + 1:
            if collector.seen[first:first + count, msg.sender].all():
                return False
            if first == 0:
                self.monitor.ready.add(msg.sender)  # it started before this monitor came
        return True

    def tick(self):
        """Ask for the replay again if due; count as gone the agents nobody has heard of."""
        monitor, now = self.monitor, time.monotonic()
        if now - self._last >= REPLAY_PERIOD_S:
            self._last = now
            monitor._send(wire.REPLAY, step=self.nonce)
        if now - self._t0 < RECOVER_GRACE_S:
            return
        for i in range(monitor.n):
            if i not in monitor.alive | monitor.left | monitor.done | monitor.ready | self.heard:
                monitor.faults.token_lost(i)
                monitor.left.add(i)
