"""A thread that wakes the main thread out of a blocking ``Subscriber.recv()``.

zenoh-python's ``recv()`` has no timeout and is not interrupted by signals, and
polling ``try_recv()`` is slow; so the main thread blocks in ``recv()`` on the key it
waits for, and this thread, when there is reason to, puts a *wake* message on that
key with ``allowed_destination=SESSION_LOCAL``: it reaches only this session's own
subscriber, never another process. Reasons to wake:

- no progress for ``timeout_s`` (the main loop bumps :attr:`Watchdog.progress` on every
  message it uses, a plain integer increment: the fast path costs nothing else), counted
  from the last progress or from when the wait began, whichever is later;
- :meth:`Watchdog.post` (from a zenoh callback, e.g. a control message or a
  liveliness token that disappeared: callbacks must not call zenoh themselves). A
  nudge posted while the main thread is not blocked in a wait is kept and sent at
  the first tick of the next wait: the main thread may have looked at its flags
  just before the callback set one;
- a signal (Ctrl-C, SIGTERM): ``signal.set_wakeup_fd`` makes the C-level handler
  write to a pipe this thread selects on, so the Python handler can run.

A wake carries a random per-process token, its cause (timeout or nudge) and the
progress count at which it was sent, so a forged wake is dropped and a late one is
recognised as stale. The owner keeps its own flags (abort, a lost neighbour...); a
nudge only makes the main thread look at them.
"""

import os
import select
import signal
import threading
import time

import zenoh

from agents.transport import wire

__all__ = ["TICKS_PER_TIMEOUT", "Watchdog", "tick_s"]

TIMEOUT, NUDGE = 1.0, 2.0
#: The thread looks at the clock this many times per ``timeout_s`` (so a timeout wake
#: comes within ``[timeout_s, 1.2 timeout_s]``, see :func:`tick_s`), ...
TICKS_PER_TIMEOUT = 10
#: ... but never more often than every ``MIN_TICK_S`` nor less often than every ``MAX_TICK_S``.
MIN_TICK_S, MAX_TICK_S = 0.01, 1.0


def tick_s(timeout_s):
    """Return how often (s) a watchdog of ``timeout_s`` looks at the clock.

    The wait's clock starts at the first tick that sees the wait (or the last progress),
    at most one tick late, and the timeout wake is sent at the first tick at least
    ``timeout_s`` after that, at most one tick late again (a nudge may shift the ticks):
    so the wake comes ``timeout_s`` to ``timeout_s + 2 tick_s`` after the wait began,
    plus whatever the scheduler adds on a loaded machine.
    """
    return min(max(timeout_s / TICKS_PER_TIMEOUT, MIN_TICK_S), MAX_TICK_S)


class Watchdog:
    """Wake the main thread when a wait overruns or something was posted.

    Parameters
    ----------
    session : zenoh.Session
    timeout_s : float
        The longest a wait may go without progress.
    run : int
        The run's :func:`~agents.transport.wire.run_hash` (wakes are ordinary wire messages).
    sender : int
        Id written in the wakes' header.
    """

    def __init__(self, session, timeout_s, run, sender):
        self.progress = 0
        #: The key the main thread is blocked on (None: it is not blocked in recv).
        self.waiting_key = None
        self.timeout_s = float(timeout_s)
        self._session, self._run, self._sender = session, run, sender
        # A random integer below 2**52 is an exact float64.
        self._token = float(int.from_bytes(os.urandom(7), "little") >> 4)
        self._read_fd, self._write_fd = os.pipe()
        os.set_blocking(self._read_fd, False)
        os.set_blocking(self._write_fd, False)
        self._old_wakeup = None
        if threading.current_thread() is threading.main_thread():
            self._old_wakeup = signal.set_wakeup_fd(self._write_fd, warn_on_full_buffer=False)
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name="swarm-watchdog", daemon=True)
        self._thread.start()

    def post(self):
        """Ask for a nudge of the main thread (safe to call from a zenoh callback)."""
        try:
            os.write(self._write_fd, b"p")
        except (BlockingIOError, OSError):
            pass

    def classify(self, message):
        """Return what a WAKE message means: "timeout", "nudge", "stale", or None if forged.

        A timeout is stale once the main loop made progress after it was sent.
        """
        payload = message.payload
        if len(payload) != 3 or payload[0] != self._token:
            return None
        if payload[1] == NUDGE:
            return "nudge"
        return "timeout" if payload[2] == self.progress else "stale"

    def close(self):
        """Stop the thread and restore the previous signal wake-up fd."""
        self._closed = True
        try:
            os.write(self._write_fd, b"c")
        except OSError:
            pass
        self._thread.join(timeout=2.0)
        if self._old_wakeup is not None:
            self._restore_wakeup_fd()
        os.close(self._read_fd)
        os.close(self._write_fd)

    def _restore_wakeup_fd(self):
        current = signal.set_wakeup_fd(-1)
        if current != self._write_fd:  # another watchdog took it over since: leave it
            signal.set_wakeup_fd(current)
            return
        try:
            signal.set_wakeup_fd(self._old_wakeup)
        except (OSError, ValueError):  # that owner has closed its pipe
            pass

    def _loop(self):
        tick = tick_s(self.timeout_s)
        seen, seen_key, since = self.progress, None, time.monotonic()
        pending = False  # a nudge posted while no wait was going on
        while not self._closed:
            ready, _, _ = select.select([self._read_fd], [], [], tick)
            nudged = bool(ready) and self._drain()
            if self._closed:
                return
            now = time.monotonic()
            # The clock restarts on progress and when a wait begins (or moves to another
            # key): a start-up longer than timeout_s must not time out the first wait.
            if self.progress != seen or self.waiting_key != seen_key:
                seen, seen_key, since = self.progress, self.waiting_key, now
            if nudged or pending:
                pending = not self._wake(NUDGE)
            if self.waiting_key is not None and now - since >= self.timeout_s:
                self._wake(TIMEOUT)
                since = now

    def _drain(self):
        try:
            return bool(os.read(self._read_fd, 4096))
        except BlockingIOError:
            return False

    def _wake(self, cause):
        """Put a wake on the awaited key; return False if no wait is going on."""
        key = self.waiting_key
        if key is None:
            return False
        payload = (self._token, cause, float(self.progress))
        try:
            self._session.put(key, wire.encode(wire.WAKE, self._run, self._sender, -1, -1, 0, payload),
                              allowed_destination=zenoh.Locality.SESSION_LOCAL)
        except zenoh.ZError:
            pass
        return True
