"""A one-line progress bar on stderr (off when stderr is not a terminal)."""

import sys
import threading
import time

__all__ = ["ProgressBar"]

WIDTH = 30
PERIOD_S = 0.1


class ProgressBar:
    """Draw ``[#####.....] k/total steps`` on one updating stderr line.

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
        self._lock = threading.Lock()

    def update(self, step):
        """Show ``step`` steps done (at most ten redraws a second)."""
        now = time.monotonic()
        if not self.enabled or (now - self._last < PERIOD_S and step < self.total):
            return
        with self._lock:
            self._last = now
            done = min(max(step, 0), self.total)
            fill = int(WIDTH * done / self.total)
            self.stream.write(f"\rswarm: [{'#' * fill}{'.' * (WIDTH - fill)}] {done}/{self.total} {self.unit}"
                              f"  {now - self._t0:5.1f} s")
            self.stream.flush()
            self._drawn = True

    def close(self):
        """End the line if anything was drawn."""
        with self._lock:
            if self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False
