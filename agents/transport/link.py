"""The Zenoh side of one sensor: its publishers, one FIFO subscriber per neighbour, the waits.

A sensor reads its neighbours' round messages in increasing id order, each with a
blocking ``recv()`` on that neighbour's own key (per-key order holds, so round k of a
neighbour always arrives before its round k + 1). Messages of a later round are kept
until needed; stale, foreign, malformed, wrong-shape and non-finite ones are dropped
and counted by reason (:data:`agents.transport.wire.DROP_REASONS`). A :class:`~agents.transport.watchdog.Watchdog`
ends a wait that made no progress for ``timeout_s``.

The start-up (handshake, READY until START, END) is :mod:`agents.transport.startup`,
the reports to the monitor :mod:`agents.transport.telemetry`, the round messages out
(counted) :mod:`agents.transport.sending`.
"""

import threading
from math import isfinite

import numpy as np
import zenoh

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.sending import SendMixin
from agents.transport.startup import StartupMixin
from agents.transport.statecodec import StateCodec
from agents.transport.telemetry import TelemetryMixin, telemetry_batch
from agents.transport.watchdog import Watchdog
from consensus.network.compress import Packed

__all__ = ["EARLY_LIMIT", "SensorLink"]

#: The most messages of later rounds kept per neighbour.
EARLY_LIMIT = 64


class SensorLink(SendMixin, StartupMixin, TelemetryMixin):
    """Publishers and subscribers of sensor ``i`` in one run.

    Parameters
    ----------
    session : zenoh.Session
    keys : agents.transport.wire.Keys
    i, n : int
        This sensor and the number of sensors.
    neighbours : sequence of int
        Sorted ids whose round messages this sensor uses.
    degree : int
        This sensor's degree, sent in every header.
    shape : tuple of int
        Shape of G_hat_i, (d, d): a round message by default.
    timeout_s : float
    size : int, optional
        Numbers in a round message when it is not one d x d matrix (``2 d*d + d`` for the
        stacked state of a consensus-fusion tracking run).
    row_extra : int
        Numbers a telemetry row carries after ``s_i`` and ``G_hat_i`` (0, or ``d + d*d``:
        a consensus-fusion sensor's ``x_i`` and ``P_i``).
    """

    def __init__(self, session, keys, i, n, neighbours, degree, shape, timeout_s, *, size=None, row_extra=0):
        self.i, self.n, self.degree = i, n, degree
        self.shape, self.size = tuple(shape), int(np.prod(shape)) if size is None else int(size)
        #: Numbers of a telemetry row before the drop counts; the batch size that keeps a batch small.
        self.row_numbers = self.shape[0] + int(np.prod(shape)) + row_extra
        self.batch_steps = telemetry_batch(self.row_numbers + len(wire.DROP_REASONS) + len(wire.TRAFFIC))
        self.neighbours = list(neighbours)
        self.run = keys.run
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)
        #: Round messages put on the wire and their bytes (:data:`agents.transport.wire.TRAFFIC`).
        self.traffic = [0, 0]
        #: A round message may be a header alone (nothing new: an estimator that skips rounds)
        #: or a PACKED one (its compressed change); both only for an estimator that skips rounds.
        self.header_only = False
        self.started = self.stop_requested = self.aborted = self.ended = False
        #: Set by the control callback on START, ABORT and END (the flags say which).
        self._news = threading.Event()
        #: The step after which this sensor stops (agreed through the headers), or None.
        self.stop_at = None
        #: The agents the run starts without (START's payload), and those the launcher saw
        #: die before they could hold a token (GONE notices).
        self.absent, self.gone_notices = set(), set()
        self._keys = keys
        self._session = session
        self._state_keys = {j: keys.state(j) for j in self.neighbours}
        self._subs = {j: session.declare_subscriber(self._state_keys[j]) for j in self.neighbours}
        #: Messages of later rounds per neighbour: (step, round) -> payload (a tuple).
        self._early = {j: {} for j in self.neighbours}
        self._codec = StateCodec(self.run, self.size)
        #: What :meth:`gather` checks the awaited message against; a message it took from a
        #: channel and left to :meth:`receive`; whether a subclass receives its own way.
        self._fast = (self._codec.nbytes, self._codec.prefix, self._codec.body.unpack_from, 8 * self.size)
        self._unread = None
        self._own_receive = type(self).receive is not SensorLink.receive
        block = zenoh.CongestionControl.BLOCK
        self._state = session.declare_publisher(keys.state(i), congestion_control=block)
        self._telemetry = session.declare_publisher(keys.telemetry(i), congestion_control=block)
        self._control = session.declare_subscriber(keys.control, self._on_control)
        self._rows = []
        self._batched, self._batch_step, self._batch_t = 0, 0, 0.0
        #: Every report sent, for a monitor that replaces a dead one; the last REPLAY nonce
        #: asked for and the last one served.
        self._kept, self.replay_nonce, self._replayed = [], None, None
        self.watchdog = Watchdog(session, timeout_s, self.run, i)
        self._token = None

    # -- receiving -----------------------------------------------------------------
    def gather(self, step, rnd):
        """Return the neighbours' payloads of (step, round), in :attr:`neighbours` order.

        The usual case is taken here: nothing of a later round kept for a neighbour, and
        its next message is the awaited one -- this run's STATE of (step, round) from it,
        the right length, finite -- recognised by a 16-byte prefix compare and one
        ``struct`` call (:attr:`agents.transport.statecodec.StateCodec.body`). Anything else is
        :meth:`receive`'s, with that message. A subclass with its own :meth:`receive`
        (losses, departures) gets it for every neighbour.
        """
        if self._own_receive:
            return [self.receive(j, step, rnd) for j in self.neighbours]
        nbytes, prefix, body, length = self._fast
        watchdog, early, out = self.watchdog, self._early, []
        for j in self.neighbours:
            if not early[j]:
                watchdog.waiting_key = self._state_keys[j]
                raw = self._subs[j].recv().payload.to_bytes()
                if len(raw) == nbytes and raw.startswith(prefix):
                    f = body(raw, 16)  # sender, step, round, degree, stop, length, *x
                    x = f[6:]
                    if f[0] == j and f[1] == step and f[2] == rnd and f[5] == length and isfinite(sum(x)):
                        watchdog.progress += 1
                        if f[4] >= 0 and (self.stop_at is None or f[4] < self.stop_at):
                            self.stop_at = f[4]
                        out.append(x)
                        continue
                self._unread = raw
            out.append(self.receive(j, step, rnd))
        return out

    def receive(self, j, step, rnd):
        """Return neighbour ``j``'s payload of (step, round), a tuple of d * d floats.

        Waits for it if needed (a message :meth:`gather` already took from the channel
        comes first). A well-formed STATE message takes one ``struct`` call
        (:class:`agents.transport.statecodec.StateCodec`); anything else goes through
        :func:`agents.transport.wire.decode`.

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
            raw, self._unread = self._unread, None
            if raw is None:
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
        if not raw and self.header_only:  # j skips the awaited round (:meth:`skip`)
            return j, step, rnd, -1, ()
        msg = wire.decode_counted(raw, self.run, self.drops)
        if msg is None:
            return None
        if msg.kind == wire.PACKED and msg.sender == j and self.header_only:
            return msg.sender, msg.step, msg.round, msg.stop, Packed(msg.payload.tobytes())
        if msg.kind == wire.STATE and msg.sender == j:
            if len(msg.payload) != self.size and not (self.header_only and not len(msg.payload)):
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
        if msg.kind == wire.PACKED:  # a compressed round 0 that came during the start-up
            self._keep_early(j, msg.step, msg.round, Packed(msg.payload.tobytes()), step, rnd)
        elif len(msg.payload) != self.size:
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

    def departed_notice(self, ids):
        """The monitor's GONE: the run goes on without ``ids`` (a zenoh callback; a run without departures ignores it)."""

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
            if not self.started:
                self.absent = {int(v) for v in msg.payload if 0 <= v < self.n}
            self.started = True
            self._news.set()
        elif msg.kind == wire.REPLAY and msg.sender == wire.MONITOR:
            self.replay_nonce = msg.step
            self._news.set()
        elif msg.kind == wire.GONE and msg.sender == wire.LAUNCHER:
            self.gone_notices.update(int(v) for v in msg.payload if 0 <= v < self.n)
        elif msg.kind == wire.GONE:     # the monitor: agents the run goes on without
            self.departed_notice({int(v) for v in msg.payload if 0 <= v < self.n} - {self.i})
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

    def close(self):
        """Stop the watchdog and withdraw the liveliness token."""
        self.watchdog.waiting_key = None
        self.watchdog.close()
        if self._token is not None:
            self._token.undeclare()
