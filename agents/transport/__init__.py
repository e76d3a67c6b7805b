"""The Zenoh side of a run: wire format, session configs, the sensor's link, the router.

- :mod:`agents.transport.wire` — the message format and the run's key expressions;
- :mod:`agents.transport.zconfig` — every ``zenoh.Config`` (sessions, router);
- :mod:`agents.transport.watchdog` — bounded waits on a blocking ``recv()``;
- :mod:`agents.transport.link` — a sensor's rounds (:class:`SensorLink`), with
  :mod:`~agents.transport.startup` (handshake, READY/START, END) and
  :mod:`~agents.transport.telemetry` (reports to the monitor);
- :mod:`agents.transport.robust_link` — a link whose waits survive departures and loss;
- :mod:`agents.transport.departures` — who left, from the liveliness tokens;
- :mod:`agents.transport.router` — ``swarm router``;
- :mod:`agents.transport.errors` — how a wait ends without a message.
"""
