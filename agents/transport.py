"""The Zenoh side of one sensor: its publishers, one FIFO subscriber per neighbour, the waits.

A sensor reads its neighbours' round messages in increasing id order, each with a
blocking ``recv()`` on that neighbour's own key (per-key order holds, so round k of a
neighbour always arrives before its round k + 1). Messages of a later round are kept
until needed; stale, foreign, malformed, wrong-shape and non-finite ones are dropped
and counted by reason (:data:`agents.wire.DROP_REASONS`). A :class:`~agents.watchdog.Watchdog`
ends a wait that made no progress for ``timeout_s``.
"""

import time

import numpy as np
import zenoh

from agents import wire
from agents.watchdog import Watchdog

__all__ = ["Aborted", "SensorLink", "WaitTimeout"]

#: The most messages of later rounds kept per neighbour.
EARLY_LIMIT = 64
HANDSHAKE_PERIOD_S, HELLO_REPEAT_S = 0.02, 0.25
#: Telemetry goes out in batches of at most this many steps, at least this often.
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
        self.started = self.stop_requested = self.aborted = False
        #: The step after which this sensor stops (agreed through the headers), or None.
        self.stop_at = None
        self._keys = keys
        self._session = session
        self._state_keys = {j: keys.state(j) for j in self.neighbours}
        self._subs = {j: session.declare_subscriber(self._state_keys[j]) for j in self.neighbours}
        self._early = {j: {} for j in self.neighbours}
        block = zenoh.CongestionControl.BLOCK
        self._state = session.declare_publisher(keys.state(i), congestion_control=block)
        self._telemetry = session.declare_publisher(keys.telemetry(i), congestion_control=block)
        self._control = session.declare_subscriber(keys.control, self._on_control)
        d = self.shape[0]
        self._row = d + self.size + len(wire.DROP_REASONS)
        self._batch = np.zeros((TELEMETRY_BATCH, self._row))
        self._batched, self._batch_step, self._batch_t = 0, 0, 0.0
        self.watchdog = Watchdog(session, timeout_s, self.run, i)
        self._token = None

    # -- sending -------------------------------------------------------------------
    def send(self, step, rnd, x):
        """Publish this sensor's round message ``x`` (any float array) of (step, round)."""
        stop = -1 if self.stop_at is None else self.stop_at
        self._state.put(wire.encode(wire.STATE, self.run, self.i, step, rnd, self.degree, x, stop))

    def report(self, step, s_i, G_hat_i):
        """Queue the telemetry of a step (position, estimate, drop counts); send a batch when due.

        A TELEMETRY message carries consecutive steps: ``step`` is the first, ``round`` the
        count, the payload one row per step. Step 0 goes out at once (it acknowledges START);
        later ones in batches of up to :data:`TELEMETRY_BATCH` steps or every
        :data:`TELEMETRY_PERIOD_S`, whichever comes first.
        """
        d, k = self.shape[0], self._batched
        if k == 0:
            self._batch_step, self._batch_t = step, time.monotonic()
        row = self._batch[k]
        row[:d] = s_i
        row[d:d + self.size] = np.ravel(G_hat_i)
        self._batched = k + 1
        if (step == 0 or self._batched == TELEMETRY_BATCH
                or time.monotonic() - self._batch_t >= TELEMETRY_PERIOD_S):
            self.flush()

    def flush(self):
        """Send the queued telemetry now."""
        if self._batched:
            # The counts only grow: the batch's last row is what the monitor keeps.
            self._batch[:self._batched, self.shape[0] + self.size:] = tuple(self.drops.values())
            stop = -1 if self.stop_at is None else self.stop_at
            self._telemetry.put(wire.encode(wire.TELEMETRY, self.run, self.i, self._batch_step, self._batched,
                                            self.degree, self._batch[:self._batched], stop))
            self._batched = 0

    def done(self, last_step):
        """Send the queued telemetry, then DONE with the last step."""
        self.flush()
        self._telemetry.put(wire.encode(wire.DONE, self.run, self.i, last_step, -1, self.degree))

    # -- receiving -----------------------------------------------------------------
    def gather(self, step, rnd):
        """Return ``{j: x_j}`` of every neighbour for (step, round), each of :attr:`shape`."""
        return {j: self.receive(j, step, rnd) for j in self.neighbours}

    def receive(self, j, step, rnd):
        """Return neighbour ``j``'s payload of (step, round), waiting for it if needed.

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
        sub, watchdog = self._subs[j], self.watchdog
        watchdog.waiting_key = self._state_keys[j]
        while True:
            try:
                msg = wire.decode(sub.recv().payload.to_bytes(), self.run)
            except wire.Dropped as exc:
                self.drops[exc.reason] += 1
                continue
            if msg.kind == wire.STATE and msg.sender == j:
                if msg.step == step and msg.round == rnd and len(msg.payload) == self.size:
                    watchdog.progress += 1
                    if msg.stop >= 0 and (self.stop_at is None or msg.stop < self.stop_at):
                        self.stop_at = msg.stop
                    return msg.payload.reshape(self.shape)
                self._file(j, msg, step, rnd)
            else:
                self._other(j, msg, step, rnd)

    def _file(self, j, msg, step, rnd):
        if len(msg.payload) != self.size:
            self.drops["wrong_shape"] += 1
        elif (msg.step, msg.round) < (step, rnd):
            self.drops["stale"] += 1
        elif len(self._early[j]) >= EARLY_LIMIT:
            self.drops["overflow"] += 1
        else:
            self._early[j][(msg.step, msg.round)] = msg.payload.reshape(self.shape)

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
        try:
            msg = wire.decode(sample.payload.to_bytes(), self.run)
        except wire.Dropped as exc:
            self.drops[exc.reason] += 1
            return
        self._control_message(msg)

    def _control_message(self, msg):
        """Act on one decoded control message (from the zenoh callback)."""
        if msg.sender != wire.MONITOR and msg.sender != wire.LAUNCHER:
            self.drops["unknown_sender"] += 1
        elif msg.kind == wire.START:
            self.started = True
        elif msg.kind == wire.STOP:
            self.stop_requested = True
        elif msg.kind == wire.ABORT:
            self.aborted = True
            self.watchdog.post()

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
        proven; one last hello then tells the neighbours.
        """
        heard, acked, degrees = set(), set(), {}
        wanted = set(self.neighbours)
        last_sent, told = 0.0, None
        while heard != wanted or acked != wanted:
            now = time.monotonic()
            if now > deadline:
                missing = sorted(wanted - (heard & acked))
                raise WaitTimeout(f"sensor {self.i}: no handshake with neighbours {missing} within the start-up time")
            if (told != len(heard) and now - last_sent >= HANDSHAKE_PERIOD_S) or now - last_sent >= HELLO_REPEAT_S:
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
            try:
                msg = wire.decode(sample.payload.to_bytes(), self.run)
            except wire.Dropped as exc:
                self.drops[exc.reason] += 1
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
        last_ready = 0.0
        while not self.started:
            if self.aborted:
                raise Aborted(f"sensor {self.i}: the run was aborted before it started")
            now = time.monotonic()
            if now > deadline:
                raise WaitTimeout(f"sensor {self.i}: no start from the monitor within the start-up time")
            if now - last_ready >= period_s:
                self._telemetry.put(wire.encode(wire.READY, self.run, self.i, -1, -1, self.degree))
                last_ready = now
            time.sleep(HANDSHAKE_PERIOD_S)
            for j in self.neighbours:
                self._poll(j)

    def close(self):
        """Stop the watchdog and withdraw the liveliness token."""
        self.watchdog.waiting_key = None
        self.watchdog.close()
        if self._token is not None:
            self._token.undeclare()
