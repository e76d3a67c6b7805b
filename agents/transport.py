"""The Zenoh side of one sensor: its publishers, one FIFO subscriber per neighbour, the waits.

A sensor reads its neighbours' round messages in increasing id order, each with a
blocking ``recv()`` on that neighbour's own key (per-key order holds, so round k of a
neighbour always arrives before its round k + 1). Messages of a later round are kept
until needed; stale, foreign, malformed, wrong-shape and non-finite ones are dropped
and counted by reason (:data:`agents.wire.DROP_REASONS`). A :class:`~agents.watchdog.Watchdog`
ends a wait that made no progress for ``timeout_s``.
"""

import threading
import time

import numpy as np
import zenoh

from agents import wire
from agents.watchdog import Watchdog

__all__ = ["Aborted", "SensorLink", "WaitTimeout"]

#: The most messages of later rounds kept per neighbour.
EARLY_LIMIT = 64
HANDSHAKE_PERIOD_S, HELLO_REPEAT_S = 0.02, 0.25
#: Above this many neighbours the hello periods grow with the degree: every hello goes
#: to every neighbour, and n sensors of degree n - 1 would otherwise flood the router.
HELLO_FANOUT = 8
#: Telemetry goes out in batches of at most this many steps, at least this often. A batch
#: stays under 3 KB: larger messages raised every agent's RSS from 48 to 73 MB here (zenoh
#: maps its shared-memory pool for them).
TELEMETRY_BATCH, TELEMETRY_PERIOD_S = 16, 0.05


class WaitTimeout(RuntimeError):
    """A wait for a message overran ``timeout_s``."""


class Aborted(RuntimeError):
    """The run was aborted by a control message."""


class SensorLink:
    """Publishers and subscribers of sensor ``i`` in one run.

    Parameters
    ----------
    session : zenoh.Session
    keys : agents.wire.Keys
    i, n : int
        This sensor and the number of sensors.
    neighbours : sequence of int
        Sorted ids whose round messages this sensor uses.
    degree : int
        This sensor's degree, sent in every header.
    shape : tuple of int
        Shape of a round message, (d, d).
    timeout_s : float
    """

    def __init__(self, session, keys, i, n, neighbours, degree, shape, timeout_s):
        self.i, self.n, self.degree = i, n, degree
        self.shape, self.size = tuple(shape), int(np.prod(shape))
        self.neighbours = list(neighbours)
        self.run = keys.run
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)
        self.started = self.stop_requested = self.aborted = self.ended = False
        #: Set by the control callback on START, ABORT and END (the flags say which).
        self._news = threading.Event()
        #: The step after which this sensor stops (agreed through the headers), or None.
        self.stop_at = None
        self._keys = keys
        self._session = session
        self._state_keys = {j: keys.state(j) for j in self.neighbours}
        self._subs = {j: session.declare_subscriber(self._state_keys[j]) for j in self.neighbours}
        #: Messages of later rounds per neighbour: (step, round) -> payload (a tuple).
        self._early = {j: {} for j in self.neighbours}
        self._codec = wire.StateCodec(self.run, self.size)
        block = zenoh.CongestionControl.BLOCK
        self._state = session.declare_publisher(keys.state(i), congestion_control=block)
        self._telemetry = session.declare_publisher(keys.telemetry(i), congestion_control=block)
        self._control = session.declare_subscriber(keys.control, self._on_control)
        self._rows = []
        self._batched, self._batch_step, self._batch_t = 0, 0, 0.0
        self.watchdog = Watchdog(session, timeout_s, self.run, i)
        self._token = None

    # -- sending -------------------------------------------------------------------
    def send(self, step, rnd, x):
        """Publish this sensor's round message ``x`` of (step, round).

        ``x`` is a flat tuple or list of d * d floats (the fast path) or any float array.
        """
        stop = -1 if self.stop_at is None else self.stop_at
        if type(x) in (tuple, list) and len(x) == self.size:
            self._state.put(self._codec.pack(self.i, step, rnd, self.degree, x, stop))
        else:
            self._state.put(wire.encode(wire.STATE, self.run, self.i, step, rnd, self.degree, x, stop))

    def report(self, step, s_i, G_hat_i):
        """Queue the telemetry of a step (position, estimate, drop counts); send a batch when due.

        ``s_i`` (d floats) and ``G_hat_i`` (d * d floats, row-major) are flat tuples or
        lists, or arrays. A TELEMETRY message carries consecutive steps: ``step`` is the
        first, ``round`` the count, the payload one row per step. Step 0 goes out at once
        (it acknowledges START); later ones in batches of up to :data:`TELEMETRY_BATCH`
        steps or every :data:`TELEMETRY_PERIOD_S`, whichever comes first.
        """
        if self._batched == 0:
            self._batch_step, self._batch_t = step, time.monotonic()
        rows = self._rows
        rows.extend(s_i)
        rows.extend(G_hat_i if type(G_hat_i) in (tuple, list) else np.ravel(G_hat_i).tolist())
        self._batched += 1
        if (step == 0 or self._batched == TELEMETRY_BATCH
                or time.monotonic() - self._batch_t >= TELEMETRY_PERIOD_S):
            self.flush()

    def flush(self):
        """Send the queued telemetry now."""
        k = self._batched
        if k:
            batch = np.empty((k, self.shape[0] + self.size + len(wire.DROP_REASONS)))
            batch[:, :self.shape[0] + self.size] = np.reshape(np.array(self._rows, dtype=float), (k, -1))
            # The counts only grow: the batch's last row is what the monitor keeps.
            batch[:, self.shape[0] + self.size:] = tuple(self.drops.values())
            stop = -1 if self.stop_at is None else self.stop_at
            self._telemetry.put(wire.encode(wire.TELEMETRY, self.run, self.i, self._batch_step, k,
                                            self.degree, batch, stop))
            self._rows.clear()
            self._batched = 0

    def done(self, last_step):
        """Send the queued telemetry, then DONE with the last step."""
        self.flush()
        self._telemetry.put(wire.encode(wire.DONE, self.run, self.i, last_step, -1, self.degree))

    # -- receiving -----------------------------------------------------------------
    def gather(self, step, rnd):
        """Return the neighbours' payloads of (step, round), in :attr:`neighbours` order."""
        return [self.receive(j, step, rnd) for j in self.neighbours]

    def receive(self, j, step, rnd):
        """Return neighbour ``j``'s payload of (step, round), a tuple of d * d floats.

        Waits for it if needed. A well-formed STATE message takes one ``struct`` call
        (:class:`agents.wire.StateCodec`); anything else goes through :func:`agents.wire.decode`.

        Raises
        ------
        WaitTimeout
            No usable message arrived for ``timeout_s``.
        Aborted
            The monitor aborted the run while this sensor waited.
        """
        early = self._early[j]
        if early:
            hit = early.pop((step, rnd), None)
            if hit is not None:
                return hit
        sub, watchdog, unpack = self._subs[j], self.watchdog, self._codec.unpack
        watchdog.waiting_key = self._state_keys[j]
        while True:
            raw = sub.recv().payload.to_bytes()
            fast = unpack(raw)
            if fast is None:
                fast = self._slow(j, raw, step, rnd)
                if fast is None:
                    continue
            sender, m_step, m_rnd, stop, x = fast
            if sender != j:
                self._other_sender(sender)
            elif m_step == step and m_rnd == rnd:
                watchdog.progress += 1
                if stop >= 0 and (self.stop_at is None or stop < self.stop_at):
                    self.stop_at = stop
                return x
            else:
                self._keep_early(j, m_step, m_rnd, x, step, rnd)

    def _slow(self, j, raw, step, rnd):
        """Decode a message the fast path refused; return it as the fast path would, or None."""
        msg = wire.decode_counted(raw, self.run, self.drops)
        if msg is None:
            return None
        if msg.kind == wire.STATE and msg.sender == j:
            if len(msg.payload) != self.size:
                self.drops["wrong_shape"] += 1
                return None
            return msg.sender, msg.step, msg.round, msg.stop, tuple(msg.payload.tolist())
        self._other(j, msg, step, rnd)
        return None

    def _other_sender(self, sender):
        # A well-formed STATE message of this run on neighbour j's key from someone else.
        self.drops["unknown_sender" if not 0 <= sender < self.n else
                   "non_neighbour" if sender not in self._subs else "foreign"] += 1

    def _keep_early(self, j, m_step, m_rnd, x, step, rnd):
        """Keep a message of a later round for when it is needed; count a stale one."""
        if (m_step, m_rnd) < (step, rnd):
            self.drops["stale"] += 1
        elif len(self._early[j]) >= EARLY_LIMIT:
            self.drops["overflow"] += 1
        else:
            self._early[j][(m_step, m_rnd)] = x

    def _file(self, j, msg, step, rnd):
        if len(msg.payload) != self.size:
            self.drops["wrong_shape"] += 1
        else:
            self._keep_early(j, msg.step, msg.round, tuple(msg.payload.tolist()), step, rnd)

    def _other(self, j, msg, step, rnd):
        if msg.kind == wire.WAKE:
            self._on_wake(j, msg, step, rnd)
        elif msg.kind == wire.HELLO and msg.sender == j:
            pass  # a neighbour's last handshake messages
        elif not 0 <= msg.sender < self.n:
            self.drops["unknown_sender"] += 1
        elif msg.sender not in self._subs:
            self.drops["non_neighbour"] += 1
        else:
            self.drops["foreign"] += 1

    def _on_wake(self, j, msg, step, rnd):
        self.check_wake(msg, f"no message from neighbour {j} for step {step} round {rnd}")

    def check_wake(self, msg, waiting_for):
        """Act on a WAKE met in a wait: count a foreign one, raise on abort or time-out.

        ``waiting_for`` says what the wait was for, in the :class:`WaitTimeout` message.
        """
        cause = self.watchdog.classify(msg)
        if cause is None:
            self.drops["foreign"] += 1
        elif self.aborted:
            raise Aborted(f"sensor {self.i}: the run was aborted")
        elif cause == "timeout":
            raise WaitTimeout(f"sensor {self.i}: {waiting_for} within "
                              f"network.timeout_s = {self.watchdog.timeout_s:g} s")

    def remove_neighbour(self, j):
        """Stop waiting for neighbour ``j`` (it left the run): the neighbour set can shrink.

        What the remaining sensors then compute (new weights, a robust estimator) is the
        estimator's business; "dac" as specified assumes a fixed graph.
        """
        if j in self._subs:
            self.neighbours.remove(j)
            self._subs.pop(j).undeclare()
            self._early.pop(j, None)
            self._state_keys.pop(j, None)

    # -- control -------------------------------------------------------------------
    def _on_control(self, sample):
        # A zenoh callback: set flags and nudge, never block or call zenoh here.
        msg = wire.decode_counted(sample.payload.to_bytes(), self.run, self.drops)
        if msg is None:
            return
        self._control_message(msg)

    def _control_message(self, msg):
        """Act on one decoded control message (from the zenoh callback)."""
        if msg.sender != wire.MONITOR and msg.sender != wire.LAUNCHER:
            self.drops["unknown_sender"] += 1
        elif msg.kind == wire.START:
            self.started = True
            self._news.set()
        elif msg.kind == wire.STOP:
            self.stop_requested = True
        elif msg.kind == wire.ABORT:
            self.aborted = True
            self.watchdog.post()
            self._news.set()
        elif msg.kind == wire.END:
            self.ended = True
            self._news.set()

    def agree_stop(self, step):
        """At a step boundary: turn a stop request into a proposed last step.

        The proposal ``step + 2 n + 1`` is carried in every header and each sensor keeps
        the smallest it has seen; sensors differ by at most n - 1 rounds, so every one
        learns the agreed step before reaching it and all stop after the same step.
        """
        if self.stop_requested and self.stop_at is None:
            self.stop_at = step + 2 * self.n + 1
        return self.stop_at is not None and step >= self.stop_at

    # -- start-up ------------------------------------------------------------------
    def handshake(self, deadline):
        """Exchange hellos until every neighbour is heard and has heard us; return their degrees.

        A hello lists the neighbours its sender has heard. Messages published before a
        subscription has propagated are lost silently, so hellos repeat (at once when there
        is news, else every :data:`HELLO_REPEAT_S`) until both directions of every link are
        proven; one last hello then tells the neighbours. Both periods grow with the degree
        above :data:`HELLO_FANOUT` neighbours.
        """
        heard, acked, degrees = set(), set(), {}
        wanted = set(self.neighbours)
        last_sent, told = 0.0, None
        news_s = HANDSHAKE_PERIOD_S * max(1.0, len(wanted) / HELLO_FANOUT)
        repeat_s = max(HELLO_REPEAT_S, 4.0 * news_s)
        while heard != wanted or acked != wanted:
            now = time.monotonic()
            if now > deadline:
                missing = sorted(wanted - (heard & acked))
                raise WaitTimeout(f"sensor {self.i}: no handshake with neighbours {missing} within the start-up time")
            if (told != len(heard) and now - last_sent >= news_s) or now - last_sent >= repeat_s:
                self._hello(heard)
                last_sent, told = now, len(heard)
            time.sleep(HANDSHAKE_PERIOD_S / 2)
            for j in self.neighbours:
                self._poll(j, heard, acked, degrees)
        self._hello(heard)
        return degrees

    def _hello(self, heard):
        self._state.put(wire.encode(wire.HELLO, self.run, self.i, -1, -1, self.degree, sorted(heard)))

    def _poll(self, j, heard=None, acked=None, degrees=None):
        """Empty neighbour ``j``'s channel without waiting (a full channel stalls the session).

        Hellos update ``heard``/``acked``/``degrees`` when given; round messages are kept
        for round 0 on.
        """
        while (sample := self._subs[j].try_recv()) is not None:
            msg = wire.decode_counted(sample.payload.to_bytes(), self.run, self.drops)
            if msg is None:
                continue
            if msg.kind == wire.HELLO and msg.sender == j:
                if heard is not None:
                    heard.add(j)
                    degrees[j] = msg.degree
                    if self.i in msg.payload:
                        acked.add(j)
            elif msg.kind == wire.STATE and msg.sender == j:
                self._file(j, msg, 0, 0)
            else:
                self._other(j, msg, -1, -1)

    def drain(self):
        """Empty every neighbour's channel without waiting (in any wait before START)."""
        for j in self.neighbours:
            self._poll(j)

    def announce(self, deadline, period_s=0.1):
        """Declare the liveliness token and repeat READY until the monitor's START.

        The neighbours' channels are emptied meanwhile: late hellos of neighbours still
        shaking hands would otherwise fill them.

        Raises
        ------
        WaitTimeout
            If no START comes before ``deadline``.
        """
        self._token = self._session.liveliness().declare_token(self._keys.alive(self.i))
        ready = wire.encode(wire.READY, self.run, self.i, -1, -1, self.degree)
        self.repeat_until(lambda: self.started, lambda: self._telemetry.put(ready), period_s, deadline,
                          "no start from the monitor")

    def repeat_until(self, done, send, period_s, deadline, waiting_for):
        """Call ``send()`` every ``period_s`` until ``done()``; empty the neighbours' channels meanwhile.

        A control message (START, ABORT, END) ends the pause between two looks at once.

        Raises
        ------
        WaitTimeout
            ``"sensor i: <waiting_for> within the start-up time"``, past ``deadline``.
        Aborted
            If the run is aborted meanwhile.
        """
        last = 0.0
        while not done():
            if self.aborted:
                raise Aborted(f"sensor {self.i}: the run was aborted before it started")
            now = time.monotonic()
            if now > deadline:
                raise WaitTimeout(f"sensor {self.i}: {waiting_for} within the start-up time")
            if now - last >= period_s:
                send()
                last = now
            self._news.wait(HANDSHAKE_PERIOD_S)
            self._news.clear()
            self.drain()

    def linger(self, timeout_s):
        """After DONE: wait for the monitor's END, ABORT or ``timeout_s``; return True on END.

        A sensor that is done closes only once every sensor is: closing a session and
        leaving the interpreter take CPU that the sensors still running need.
        """
        deadline = time.monotonic() + timeout_s
        while not (self.ended or self.aborted):
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self._news.wait(left)
            self._news.clear()
        return self.ended

    def close(self):
        """Stop the watchdog and withdraw the liveliness token."""
        self.watchdog.waiting_key = None
        self.watchdog.close()
        if self._token is not None:
            self._token.undeclare()
