"""How the monitor reads the run's telemetry key: TELEMETRY, READY, DONE, SILENT, DIVERGED and wakes.

:class:`MessagesMixin` is part of :class:`agents.monitor.monitor.Monitor`; it uses the
monitor's collector, fault watch, watchdog and counters.
"""

import time

from agents.fingerprint import mismatch_reason
from agents.transport import wire
from agents.transport.errors import WaitTimeout
from consensus.problem.divergence import divergence_reason

__all__ = ["DONE_GRACE_S", "MessagesMixin", "PROGRESS_PERIOD_S", "RunFailed", "unheard_reason"]

PROGRESS_PERIOD_S = 0.1
#: How long a vanished token may wait for its agent's DONE before it counts as a departure;
#: also how long a diverging run waits for the steps the other agents flush.
DONE_GRACE_S = 2.0


def unheard_reason(msg):
    """Return the failure reason of an UNHEARD report (range links that could not be decided alike)."""
    j, what = int(msg.payload[0]), int(msg.payload[1])
    return (f"the range links of step {msg.step} could not be decided alike: sensor {j} "
            f"{wire.UNHEARD_WHAT[what].format(receiver=msg.sender)} (a sensor moved more than "
            "(radius + hysteresis) / 2 in one step; lower control.step)")


class RunFailed(RuntimeError):
    """The run cannot complete (an agent left, the launcher aborted)."""


class MessagesMixin:
    """The monitor's handling of what arrives on ``agent/*/telemetry``."""

    def _poll(self, period_s):
        end = time.monotonic() + period_s
        while True:
            sample = self._telemetry.try_recv()
            if sample is not None:
                self._handle(sample)
            elif time.monotonic() >= end:
                return
            else:
                time.sleep(0.002)

    def _handle(self, sample):
        if self._rejoin_news:
            self._take_rejoins()  # before any telemetry of the rejoined agent
        msg = wire.decode_counted(sample.payload.to_bytes(), self.keys.run, self.drops)
        if msg is None:
            return
        if msg.kind == wire.WAKE:
            return self._on_wake(msg)
        if not 0 <= msg.sender < self.n:
            self.drops["unknown_sender"] += 1
        elif not str(sample.key_expr).endswith(f"/{msg.sender}/telemetry"):
            self.drops["foreign"] += 1  # a sender on a key not its own
        elif msg.kind == wire.TELEMETRY:
            self.faults.heard(msg.sender)
            if self.recovery is None or self.recovery.new(msg):
                self._on_telemetry(msg)
        elif msg.kind == wire.READY and not self.collector.seen[0, msg.sender]:
            self._check_scenario(msg)
            self.ready.add(msg.sender)
        elif msg.kind == wire.DONE:
            self.done.add(msg.sender)
            self.watchdog.progress += 1
        elif msg.kind == wire.SILENT and self.faults.note_silent(msg):
            self._on_silent()
        elif msg.kind == wire.UNHEARD and len(msg.payload) == 2 and msg.payload[1] in (0.0, 1.0):
            raise RunFailed(unheard_reason(msg))
        elif msg.kind == wire.DIVERGED and len(msg.payload) == 1 and msg.payload[0] in (0.0, 1.0):
            self.collector.note_diverged(msg.step, wire.DIVERGED_WHAT[int(msg.payload[0])])
            self._on_diverged()
        else:
            self.drops["unexpected"] += 1

    def _check_scenario(self, msg):
        """Fail the start-up when an agent's READY carries another scenario's fingerprint."""
        if msg.sender in self.ready or not len(msg.payload) or list(msg.payload) == self._fingerprint:
            return
        raise RunFailed(mismatch_reason(self.scenario.resolved, msg.sender, msg.payload))

    def _on_silent(self):
        """Collect the SILENT reports that follow the first one, then fail naming the silent agent."""
        if self._silence_started:
            return
        self._silence_started = True
        self._poll(self.faults.silence_window())
        raise RunFailed(self.faults.silence_reason())

    def _on_diverged(self):
        """An agent's step is not finite: abort, keep the steps the agents flush, fail the run."""
        if self._diverging:
            return
        self._diverging = True
        self._send(wire.ABORT)  # every agent flushes its telemetry as it ends
        wanted = self.collector.diverged[0] - 1
        # The steps before are what judges the run (an energy that rose earlier is the reason):
        # wait for them within the run's own timeout (a loaded machine can take longer than
        # DONE_GRACE_S to flush them). An agent's token can go before the telemetry it flushed
        # as it ended has arrived (they travel apart): once every agent has ended, what is still
        # on its way gets DONE_GRACE_S more.
        end, settling = time.monotonic() + max(DONE_GRACE_S, self.watchdog.timeout_s), False
        while self.collector.complete < wanted and time.monotonic() < end:
            if not settling and len(self.done | self.left) >= self.n:
                settling, end = True, min(end, time.monotonic() + DONE_GRACE_S)
            self._poll(0.02)
        k, what = self.collector.diverged
        raise RunFailed(divergence_reason(k, what, self.scenario["control"]["step"]))

    def _on_telemetry(self, msg):
        dropped = self.collector.add(msg)
        if self.collector.diverged is not None:
            self._on_diverged()
        if dropped is not None:
            self.drops[dropped] += 1
            return
        self.watchdog.progress += 1
        complete = self.collector.update()
        if complete is None:
            return
        if self.range_watch is not None:
            self.follow_links()
        now = time.monotonic()
        # The first complete step always goes out: the launcher stops its GONE notices on it.
        if now - self._last_progress > PROGRESS_PERIOD_S or complete == self.collector.steps or not self._run_told:
            self._last_progress, self._run_told = now, True
            self._progress.put(wire.encode(wire.PROGRESS, self.keys.run, wire.MONITOR, complete, -1, 0))
            self._check_launcher()
        if self.live is not None:
            self.live.update(force=complete == self.collector.steps)
        if self.snapshots is not None:
            self.snapshots.update(force=complete == self.collector.steps)
        if self.collector.converged_at is not None and not self.stop_sent:
            self.stop_sent = True
            self._send(wire.STOP)

    def _on_wake(self, msg):
        cause = self.watchdog.classify(msg)
        if cause is None:
            self.drops["foreign"] += 1
        elif cause == "timeout":
            raise WaitTimeout(f"monitor: no telemetry for {self.watchdog.timeout_s:g} s "
                              f"(steps complete: {max(self.collector.complete, 0)}{self.faults.laggards(self.collector, self.done)})")
        else:
            self._check_flags()
