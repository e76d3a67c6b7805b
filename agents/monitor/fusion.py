"""The fusion role of a tracking run on the processes engine: the centralised EKF.

It runs inside the monitor process, on its own thread and the monitor's session (the
monitor already knows the scenario and sees every agent), and takes Steps 2-3 of
Algorithm 1 for the swarm:

1. handshake: it answers every agent's HELLO on ``agent/<i>/range`` with a HELLO on
   ``estimate`` listing the agents it has heard; an agent sends READY only once it is
   listed, so when the monitor has every READY both directions of every fusion path
   are proven (a message sent before the receiving subscription has propagated is lost
   silently; neither the ranges nor the estimate of step 0 can be);
2. for every time step ``k``: it waits for the RANGE of step ``k`` of every agent, in
   increasing id order (payload ``s_i`` then ``m_i``), each with a blocking ``recv()``
   on that agent's subscriber (a ring channel), bounded by its own
   :class:`~agents.transport.watchdog.Watchdog` (``network.timeout_s``); then
   ``(x, P) = consensus.tracking.ekf.ekf_step(x, P, s, m, sigmas, dt=dt if k else 0.0, q=q)``
   with ``(x, P)`` starting at ``(initial_estimate, initial_covariance)``, and
   publishes ESTIMATE (step ``k``, payload ``x``) on ``estimate``.

Range messages that are malformed, foreign (another run, or a sender on a key not its
own), of the wrong length or stale are dropped and counted by reason; one of a later
step is kept until its step comes. A failure (a silent agent, the estimate reaching a
sensor) is kept in :attr:`Fusion.failure` and the monitor is nudged; it then fails the
run.

When the run ends, :meth:`Fusion.finish` turns the monitor's result into a tracking
result: the moving run from the agents' telemetry and the fusion's estimates; the
stationary comparison and the all-to-all baseline run in this process with the
functions of :mod:`consensus.tracking.central`, from the same seed (the same noise draws).
"""

import threading
import time

import numpy as np
import zenoh

from agents.transport import wire
from agents.monitor.tracking import tracking_result
from agents.transport.errors import WaitTimeout
from agents.transport.link import EARLY_LIMIT
from agents.transport.watchdog import Watchdog
from consensus.tracking.ekf import ekf_step
from consensus.problem.placement import PlacementError
from scenarios.tracking_schema import tracking_spec

__all__ = ["Fusion"]

POLL_S, HELLO_GAP_S = 0.005, 0.02
#: Capacity of each range channel: a ring, so that messages arriving after the last time
#: step (or a flood) can never stall the monitor's session; it drops the oldest.
RANGE_CHANNEL = 1 << 10


class Closed(Exception):
    """The fusion was closed while it waited."""


class Fusion:
    """The EKF of a tracking run, fed by the agents' ranges over Zenoh.

    Parameters
    ----------
    session : zenoh.Session
    scenario : scenarios.Scenario
        With a ``[tracking]`` table.
    keys : agents.transport.wire.Keys
    nudge : callable
        Called (from the fusion's thread) when :attr:`failure` is set.

    Attributes
    ----------
    positions, ranges, estimates, covariances : list
        Per completed time step: the measuring placement (n, d), the ranges (n,), and
        the EKF's ``x`` (d,) and ``P`` (d, d) after the update.
    failure : str
        Why the fusion stopped ("" while it runs or when it completed).
    stopped : str
        ``"time step k: ..."`` when the estimate reached a sensor (the record's failure).
    drops : dict
        Dropped range messages by reason.
    """

    def __init__(self, session, scenario, keys, nudge):
        self.spec = spec = tracking_spec(scenario)
        self.n, self.d, self.keys, self.run = scenario.n, scenario.dim, keys, keys.run
        self.sigmas = np.array(scenario["sensors"]["sigmas"], dtype=float)
        self.timeout_s = scenario.timeout_s
        self.positions, self.ranges, self.estimates, self.covariances = [], [], [], []
        self.failure = self.stopped = ""
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)
        self.closed = False
        self.watchdog = None
        self.heard = set()
        self._x, self._P = (v.copy() for v in spec.filter_start())
        self._session, self._nudge = session, nudge
        self._keys = [keys.range(i) for i in range(self.n)]
        self._subs = [session.declare_subscriber(key, zenoh.handlers.RingChannel(RANGE_CHANNEL))
                      for key in self._keys]
        self._early = [{} for _ in range(self.n)]
        self._estimate = session.declare_publisher(keys.estimate,
                                                   congestion_control=zenoh.CongestionControl.BLOCK)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._main, name="swarm-fusion", daemon=True)
        self._thread.start()

    # -- the thread ------------------------------------------------------------------
    def _main(self):
        # Made here, off the main thread, the watchdog leaves the signal wake-up fd alone.
        self.watchdog = Watchdog(self._session, self.timeout_s, self.run, wire.MONITOR)
        try:
            self._handshake()
            for k in range(self.spec.steps):
                self._step(k)
        except Closed:
            pass
        except WaitTimeout as exc:
            self._fail(str(exc))
        except PlacementError as exc:
            self.stopped = f"time step {len(self.estimates)}: {exc}"
            self._fail(f"the moving run stopped at {self.stopped}")
        except Exception as exc:  # noqa: BLE001 - anything else must still end the run, not hang it
            self._fail(f"fusion: time step {len(self.estimates)}: {exc!r}")
        finally:
            with self._lock:  # close() must never post to a closed watchdog
                watchdog, self.watchdog = self.watchdog, None
                watchdog.waiting_key = None
                watchdog.close()

    def _fail(self, reason):
        self.failure = reason
        self._nudge()

    def _handshake(self):
        """Answer hellos until the first range of step 0 arrives (all agents are past READY)."""
        answered, last = True, 0.0
        while True:
            if self.closed:
                raise Closed
            started = False
            for i in range(self.n):
                while (sample := self._subs[i].try_recv()) is not None:
                    msg = self._decode(sample)
                    if msg is None:
                        continue
                    if msg.kind == wire.HELLO and msg.sender == i:
                        self.heard.add(i)
                        answered = False
                    elif self._sort(i, msg, 0) is not None:
                        self._early[i].setdefault(msg.step, msg.payload)
                    started = started or 0 in self._early[i]
            now = time.monotonic()
            if not answered and now - last >= HELLO_GAP_S:
                self._estimate.put(wire.encode(wire.HELLO, self.run, wire.MONITOR, -1, -1, 0, sorted(self.heard)))
                answered, last = True, now
            if started:
                return
            time.sleep(POLL_S)

    def _step(self, k):
        rows = [self._receive(i, k) for i in range(self.n)]
        s = np.array([row[:self.d] for row in rows])
        m = [float(row[self.d]) for row in rows]
        self._x, self._P = ekf_step(self._x, self._P, s, m, self.sigmas, dt=self.spec.dt if k else 0.0,
                                    q=self.spec.process_noise, model=self.spec.process_model,
                                    update=self.spec.update)
        if not np.isfinite(self._x).all():
            raise ValueError(f"the estimate is not finite: {self._x}")
        d = self.d
        self.positions.append(s)
        self.ranges.append(m)
        self.estimates.append(self._x[:d])
        self.covariances.append(self._P[:d, :d])
        self._estimate.put(wire.encode(wire.ESTIMATE, self.run, wire.MONITOR, k, -1, 0, self._x[:d]))

    def _receive(self, i, k):
        """Return agent ``i``'s RANGE payload of time step ``k``, waiting for it."""
        hit = self._early[i].pop(k, None)
        if hit is not None:
            return hit
        watchdog = self.watchdog
        watchdog.waiting_key = self._keys[i]
        if self.closed:
            raise Closed
        while True:
            msg = self._decode(self._subs[i].recv())
            if msg is None:
                continue
            if msg.kind == wire.WAKE:
                self._on_wake(msg, i, k)
                continue
            if self._sort(i, msg, k) is None:
                continue
            if msg.step == k:
                watchdog.progress += 1
                return msg.payload
            if len(self._early[i]) >= EARLY_LIMIT:
                self.drops["overflow"] += 1
            else:
                self._early[i].setdefault(msg.step, msg.payload)

    def _decode(self, sample):
        return wire.decode_counted(sample.payload.to_bytes(), self.run, self.drops)

    def _sort(self, i, msg, k):
        """Return ``msg`` if it is a usable range of step ``k`` or later, else None (counted)."""
        if msg.kind == wire.HELLO and msg.sender == i:
            return None  # an agent's last handshake messages
        reason = None
        if msg.kind != wire.RANGE or msg.sender != i:
            reason = "unknown_sender" if not 0 <= msg.sender < self.n else "foreign"
        elif len(msg.payload) != self.d + 1:
            reason = "wrong_shape"
        elif msg.step < k:
            reason = "stale"
        if reason is not None:
            self.drops[reason] += 1
            return None
        return msg

    def _on_wake(self, msg, i, k):
        cause = self.watchdog.classify(msg)
        if cause is None:
            self.drops["foreign"] += 1
        elif self.closed:
            raise Closed
        elif cause == "timeout":
            raise WaitTimeout(f"fusion: no range from sensor {i} for time step {k} within "
                              f"network.timeout_s = {self.timeout_s:g} s")

    # -- the monitor's side ----------------------------------------------------------
    def close(self):
        """Stop the thread (at once if it waits) and wait for it."""
        self.closed = True
        with self._lock:
            if self.watchdog is not None:
                self.watchdog.post()
        self._thread.join(timeout=5.0)

    def finish(self, result, collector):
        """Return the tracking result of a run from the monitor's plain result."""
        self.close()
        return tracking_result(self, result, collector)
