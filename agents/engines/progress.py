"""A one-line progress bar on stderr (off when stderr is not a terminal)."""

import sys
import threading
import time

__all__ = ["ProgressBar", "follow_progress"]

WIDTH = 30
PERIOD_S = 0.1


class ProgressBar:
    """Draw ``[#####.....] k/total steps  t s, about N s left`` on one updating stderr line.

    :meth:`phase` shows the phases around the steps on the same line.

    Parameters
    ----------
    total : int
    enabled : bool
    unit : str
        What is counted ("steps", "runs").
    """

    def __init__(self, total, *, enabled, stream=None, unit="steps"):
        self.total, self.enabled, self.unit = max(int(total), 1), enabled, unit
        self.stream = stream or sys.stderr
        self._t0 = time.monotonic()
        self._last = 0.0
        self._drawn = False
        self._width = 0
        #: (time, steps) of the first update: the rate of the steps, for the time left.
        self._first = None
        self._lock = threading.Lock()

    def update(self, step):
        """Show ``step`` steps done, with an estimate of the time left (at most ten redraws a second)."""
        now = time.monotonic()
        if not self.enabled or (now - self._last < PERIOD_S and step < self.total):
            return
        with self._lock:
            self._last = now
            done = min(max(step, 0), self.total)
            if self._first is None:
                self._first = (now, done)
            fill = int(WIDTH * done / self.total)
            self._write(f"swarm: [{'#' * fill}{'.' * (WIDTH - fill)}] {done}/{self.total} {self.unit}"
                        f"  {now - self._t0:5.1f} s{self._eta(now, done)}")

    def phase(self, text):
        """Show what happens before or after the steps (``starting 100 agents: 63 ready``)."""
        if not self.enabled:
            return
        with self._lock:
            self._write(f"swarm: {text}  {time.monotonic() - self._t0:5.1f} s")

    def _eta(self, now, done):
        t_first, k_first = self._first
        if done >= self.total or done <= k_first or now <= t_first:
            return ""
        left = (now - t_first) / (done - k_first) * (self.total - done)
        return f", about {left:.0f} s left"

    def _write(self, line):
        # Pad over a longer previous line; the caller holds the lock.
        self.stream.write("\r" + line.ljust(self._width))
        self.stream.flush()
        self._width, self._drawn = len(line), True

    def close(self):
        """End the line if anything was drawn."""
        with self._lock:
            if self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False


def follow_progress(session, keys, bar, on_step=None):
    """Draw the monitor's progress messages of the run ``keys`` on ``bar``; return the subscriber.

    A start-up message shows how many agents are ready; a step message the steps done, then
    goes to ``on_step(step)`` (the launcher's supervisor). Undeclare the subscriber when done.
    """
    from agents.transport import wire

    def on_sample(sample):
        try:
            msg = wire.decode(sample.payload.to_bytes(), keys.run)
        except wire.Dropped:
            return
        if msg.kind == wire.PROGRESS and msg.step < 0:  # the start-up: how many agents are ready
            bar.phase(f"starting {msg.degree} agents: {msg.round} ready")
        elif msg.kind == wire.PROGRESS:
            bar.update(msg.step)
            if on_step is not None:
                on_step(msg.step)

    return session.declare_subscriber(keys.progress, on_sample)
