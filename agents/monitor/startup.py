"""The monitor's start-up: every agent READY (or gone), then START; why a start-up failed, in one line.

:class:`StartupMixin` holds the two phases of :class:`agents.monitor.monitor.Monitor` before
the run (its state and callbacks are the monitor's); :func:`startup_failure` says who never
came up and who never became ready.
"""

import time

from agents.monitor.messages import PROGRESS_PERIOD_S, RunFailed
from agents.results.ids import agent_ids
from agents.transport import wire
from agents.transport.errors import WaitTimeout

__all__ = ["START_PERIOD_S", "StartupMixin", "startup_failure"]

#: How often START is published until every starter's step-0 telemetry has arrived.
START_PERIOD_S = 0.05


def startup_failure(n, alive, ready, hello):
    """Return the reason of a start-up that ran out of time.

    Parameters
    ----------
    n : int
    alive, ready, hello : set of int
        The agents whose liveliness token, READY and handshake HELLO the monitor saw.
        An agent with none of the three never came up (it did not start, or cannot reach
        the router); one with a HELLO but no READY is stuck in the neighbour handshake.
    """
    everyone = set(range(n))
    never = everyone - alive - ready - hello
    stuck = everyone - ready - never
    parts = []
    if never:
        parts.append(f"{agent_ids(never)} never came up (no liveliness token, no READY)")
    if stuck:
        cause = " waiting for the first" if never else ""
        parts.append(f"{agent_ids(stuck)} did not finish the neighbour handshake{cause}")
    return "monitor: " + "; ".join(parts) + " within the start-up time"


class StartupMixin:
    """The monitor's phases before the run: :meth:`wait_ready`, then :meth:`start`."""

    def wait_ready(self, deadline):
        """Wait until every agent is alive and READY, or gone; decide the set of starters.

        In a run that survives departures an agent that died during the start-up (its
        token went, or the launcher saw it die before it had one) is a departure before
        step 0: the run starts without it if the others stay connected, and START names it.
        """
        everyone = set(range(self.n))
        while not (self.ready & self.alive) | (self.left - self.done) >= everyone:
            if self.recovery is not None:
                self.recovery.tick()
            self._check_flags()
            if time.monotonic() > deadline:
                gone = self.left - self.done  # those that died are no part of the start-up's failure
                raise WaitTimeout(startup_failure(self.n, self.alive | gone, self.ready | gone, self.hello))
            self._poll(0.02)
            self._startup_progress()
        absent = sorted(self.left - self.done)
        failure = self.faults.depart(absent, self.collector) if absent else None
        if failure:
            raise RunFailed(failure)
        self.absent = absent

    def _startup_progress(self):
        """Publish how many agents are ready (PROGRESS with step -1; round: ready, degree: n)."""
        now = time.monotonic()
        if now - self._last_progress > 2 * PROGRESS_PERIOD_S:
            self._last_progress = now
            ready = len(self.ready & self.alive)
            self._progress.put(wire.encode(wire.PROGRESS, self.keys.run, wire.MONITOR, -1, ready, self.n))

    def start(self, deadline):
        """Publish START until every starter's step-0 telemetry arrived; return the START time.

        START's payload lists the agents the run starts without.
        """
        self._stop_watching_hellos()
        t_start = time.monotonic()
        self.started = True
        while self.collector.complete < 0:
            self._check_flags()
            if time.monotonic() > deadline:
                raise WaitTimeout("monitor: not every agent acknowledged START within the start-up time")
            self._send(wire.START, [float(j) for j in self.absent])
            self._poll(START_PERIOD_S)
        return t_start
