"""The live view's Zenoh side: an extra client of the run's router that only listens.

It opens its own client session (never the launcher's router session), declares ring
channel subscribers on what the monitor and the agents already publish --
``agent/*/telemetry``, ``agent/*/done``, ``control``, ``estimate`` (tracking runs) and the
liveliness tokens ``alive/*`` (with history) -- and one reader thread drains them every
:data:`POLL_S` into the :class:`~agents.view.model.LiveModel` and publishes the model's
events to the :class:`~agents.view.server.Hub` every :data:`TICK_S`.

It never blocks the run: no callbacks (nothing runs on zenoh's threads), ring channels
drop their oldest sample rather than hold up the session when the reader falls behind,
it declares no token and publishes nothing, and it does not subscribe to the round
messages (``agent/*/state``), the bulk of the traffic.
"""

import time

from agents.transport import wire
from agents.transport.listener import Listener
from agents.transport.departures import all_done_key
from agents.view.model import LiveModel

__all__ = ["POLL_S", "TICK_S", "ZenohFeed"]

#: How often the reader drains the subscribers, in s.
POLL_S = 0.05
#: How often the model's new events go to the page, in s (the page redraws at this rate).
TICK_S = 0.2
#: Samples each subscriber holds between two drains before the oldest are dropped.
RING = 1 << 14


class ZenohFeed(Listener):
    """Listen to one run and keep ``hub`` up to date, on a daemon thread.

    Parameters
    ----------
    scenario : scenarios.Scenario
    run_id : str
    endpoint : str
        The run's router, e.g. ``tcp/127.0.0.1:7447``.
    hub : agents.view.server.Hub
    zenoh_config : str, optional
        A Zenoh configuration file (TLS, authentication...), as for every other session.
    meta : bool
        Whether the model sends its ``meta`` event (the scenario and the all-to-all baseline).
    """

    def __init__(self, scenario, run_id, endpoint, hub, *, zenoh_config=None, meta=True):
        import zenoh

        super().__init__(scenario, endpoint, "swarm-view-feed", POLL_S, zenoh_config=zenoh_config)
        self.keys = keys = wire.Keys(run_id)
        self.hub = hub
        self.model = LiveModel(scenario, keys.run, meta=meta)
        self._put = zenoh.SampleKind.PUT
        self._last_tick = 0.0

        def ring():
            return zenoh.handlers.RingChannel(RING)

        self._subs = [
            ("telemetry", self.session.declare_subscriber(keys.all_telemetry, ring())),
            ("done", self.session.declare_subscriber(all_done_key(keys), ring())),
            ("control", self.session.declare_subscriber(keys.control, ring())),
            ("token", self.session.liveliness().declare_subscriber(keys.all_alive, ring(), history=True)),
        ]
        if self.model.spec is not None:
            self._subs.append(("estimate", self.session.declare_subscriber(keys.estimate, ring())))
        self.subscribers.extend(sub for _, sub in self._subs)
        self.start()

    def _tick(self):
        now = time.monotonic()
        if now - self._last_tick >= TICK_S:
            self._last_tick = now
            self._publish(now)

    def _drain(self):
        model, now = self.model, time.monotonic()
        for name, sub in self._subs:
            while (sample := sub.try_recv()) is not None:
                key = str(sample.key_expr)
                if name == "token":
                    model.on_token(key, sample.kind == self._put, now)
                    continue
                buf = sample.payload.to_bytes()
                if name == "telemetry":
                    model.on_telemetry(key, buf, now)
                elif name == "done":
                    model.on_done(key, buf)
                elif name == "control":
                    model.on_control(buf)
                else:
                    model.on_estimate(buf)

    def _publish(self, now):
        for kind, data in self.model.tick(now):
            self.hub.publish(kind, data)

    def ended(self):
        """Return True once the run has ended (END, ABORT, or every agent done or departed)."""
        return self.model.phase not in ("waiting", "running", "stopping")

    def close(self, status=None, reason=""):
        """Stop the reader (after a last drain and tick), record ``status``, close the session."""
        def last():
            if status is not None:
                self.model.finish(status, reason)
            self._publish(time.monotonic())

        super().close(last)
