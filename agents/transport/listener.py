"""A client of a run's router that only listens, drained by one reader thread.

The live view (:class:`agents.view.feed.ZenohFeed`) and the live Foxglove server's feed
(:class:`agents.record.live.SnapshotFeed`) follow a run the same way: their own client
session (never the launcher's router session), ring-channel subscribers (a reader that
falls behind drops the oldest samples and never holds the session up), no callbacks (nothing
runs on zenoh's threads), no token and nothing published; one daemon thread drains the
subscribers every ``poll_s`` under a lock, and closing drains them a last time before the
session closes. A subclass declares its subscribers in ``__init__`` (after this class's) and
gives :meth:`Listener._drain`; :meth:`Listener._tick` runs after each drain.
"""

import threading

__all__ = ["Listener"]


class Listener:
    """Own one listening session and the thread that drains it.

    Parameters
    ----------
    scenario : scenarios.Scenario
        The run's scenario (its ``timeout_s`` bounds the session's connection).
    endpoint : str
        The run's router, e.g. ``tcp/127.0.0.1:7447``.
    thread_name : str
        The reader thread's name (what a debugger or ``py-spy`` shows).
    poll_s : float
        Seconds between two drains.
    zenoh_config : str, optional
        A Zenoh configuration file (TLS, authentication...), as for every other session.
    """

    def __init__(self, scenario, endpoint, thread_name, poll_s, *, zenoh_config=None):
        import zenoh

        from agents.transport.zconfig import client_config

        self.session = zenoh.open(client_config(endpoint, timeout_s=scenario.timeout_s, zenoh_config=zenoh_config))
        self.subscribers = []
        self.error = None
        self._poll_s = poll_s
        self._lock, self._stop = threading.Lock(), threading.Event()
        self._thread = threading.Thread(target=self._main, name=thread_name, daemon=True)

    def start(self):
        """Start the reader thread (once the subclass has declared its subscribers)."""
        self._thread.start()

    def _drain(self):
        """Take every sample waiting in the subscribers (under the lock)."""
        raise NotImplementedError

    def _tick(self):
        """Run after each drain, under the lock (nothing by default)."""

    def _main(self):
        try:
            while not self._stop.is_set():
                with self._lock:
                    self._drain()
                    self._tick()
                self._stop.wait(self._poll_s)
        except Exception as exc:  # noqa: BLE001 - a listener must never take the run down
            self.error = f"{type(exc).__name__}: {exc}"

    def close(self, last=None):
        """Stop the reader, drain a last time, call ``last()`` under the lock, close the session."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        with self._lock:
            try:
                self._drain()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
            if last is not None:
                last()
        for sub in self.subscribers:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self.session.close()
