"""The transport of a sensor whose links follow the positions (``network.links = "range"``).

:class:`RangeLink` is a :class:`~agents.transport.robust_link.RobustLink` with three more
things (docs/transport.md, "Range links", is the specification):

- **The position tail.** Every round message of step k carries, after its usual payload,
  the sender's position ``s^{k+1}`` after its move of step k (d float64; the header's
  ``length`` counts them). The sender appends it to the bytes it puts (:meth:`put_counted`);
  the receiver cuts it off the raw bytes before anything else reads them and files it
  (:attr:`heard_positions`), so every other part of the link sees the usual message.
- **Positions.** Right after its move of step k the sensor publishes POSITION (step
  k + 1, payload ``s^{k+1}``) on ``pos/<i>``; every sensor follows ``pos/*`` with one FIFO
  subscriber and, at the start of step k, waits until it holds ``s^k`` of every sensor
  still in the run (:meth:`positions_at`): the links of step k are then decided from the
  same numbers by every sensor, as the reference engine does.
- **Links that come up and go down.** A link that goes down at step k: the subscription
  to the other's round messages is undeclared (:meth:`remove_neighbour`). A link that
  comes up: both ends subscribe to each other's state key and shake hands with a HELLO of
  step k (:meth:`link_up`: the start-up's two-way proof, for these links only) before
  either sends its first round message of step k, so none of them is lost.
"""

import struct
import time
from math import isfinite

import zenoh

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.robust_link import RobustLink
from agents.transport.startup import HANDSHAKE_PERIOD_S, POLL_MIN_S

__all__ = ["RangeLink"]

_HEAD = struct.Struct("<iii")  # sender, step, round (bytes 16-27 of the header)
_LENGTH = struct.Struct("<I")  # bytes 36-39


class RangeLink(RobustLink):
    """A :class:`~agents.transport.robust_link.RobustLink` whose neighbour set follows the positions.

    Parameters
    ----------
    session, keys, i, n, neighbours, degree, shape, timeout_s
        As for :class:`~agents.transport.link.SensorLink` (``neighbours``: the links of step 0).
    flow, loss, delay_s, seed
        As for :class:`~agents.transport.robust_link.RobustLink`.
    """

    def __init__(self, session, keys, i, n, neighbours, degree, shape, timeout_s, *, flow=False, loss=0.0,
                 delay_s=0.0, seed=0):
        super().__init__(session, keys, i, n, neighbours, degree, shape, timeout_s, flow=flow, loss=loss,
                         delay_s=delay_s, seed=seed)
        self.dim = int(shape[0])
        self._tail = struct.Struct(f"<{self.dim}d")
        self._tail_bytes = 8 * self.dim
        self._prefix = self._codec.prefix
        #: This sensor's position after its last move, packed (the tail of its round messages).
        self.tail = None
        #: Positions heard: step k -> {sensor: s^k as a tuple}.
        self.heard_positions = {}
        block = zenoh.CongestionControl.BLOCK
        self._position_pub = session.declare_publisher(keys.position(i), congestion_control=block)
        self._position_sub = session.declare_subscriber(keys.all_positions)
        self._position_key = keys.position(i)
        #: A link-up handshake going on: (step, heard, acked), or None.
        self._linking = None

    # -- positions -----------------------------------------------------------------
    def publish_position(self, step, s):
        """Publish ``s`` = this sensor's ``s^step`` (after its move of step - 1) and make it the tail."""
        self.tail = self._tail.pack(*s)
        self._position_pub.put(wire.encode(wire.POSITION, self.run, self.i, step, -1, self.degree, s))

    def _note(self, j, step, s):
        if all(isfinite(v) for v in s):
            self.heard_positions.setdefault(step, {}).setdefault(j, tuple(s))

    def positions_at(self, step, wanted, gone):
        """Return ``{j: s_j^step}`` of every sensor in ``wanted``, waiting for those not heard yet.

        ``gone(j)`` is asked of a missing sensor when a wait is nudged (a liveliness token
        went): True drops it from the wait (it left the run). Older steps are forgotten.

        Raises
        ------
        WaitTimeout
            A position did not come within ``timeout_s`` (the watchdog's wake).
        Aborted
            The run was aborted meanwhile.
        """
        for k in [k for k in self.heard_positions if k < step]:
            del self.heard_positions[k]
        have = self.heard_positions.setdefault(step, {})
        missing = [j for j in wanted if j not in have]
        sub, watchdog = self._position_sub, self.watchdog
        while missing:
            watchdog.waiting_key = self._position_key
            msg = wire.decode_counted(sub.recv().payload.to_bytes(), self.run, self.drops)
            if msg is None:
                continue
            if msg.kind == wire.POSITION and 0 <= msg.sender < self.n and len(msg.payload) == self.dim:
                if msg.sender != self.i:
                    self._note(msg.sender, msg.step, msg.payload.tolist())
                    watchdog.progress += 1
            elif msg.kind == wire.WAKE:
                self.check_wake(msg, f"no position of sensors {missing} for step {step}")
                missing = [j for j in missing if not gone(j)]
            else:
                self.drops["unexpected"] += 1
            missing = [j for j in missing if j not in have]
        watchdog.waiting_key = None
        return {j: have[j] for j in wanted if j in have}

    # -- the position tail ---------------------------------------------------------
    def put_counted(self, message):
        """Publish a round message with this sensor's position appended (its tail)."""
        if self.tail is not None and message.startswith(self._prefix):
            length = _LENGTH.unpack_from(message, 36)[0] + self._tail_bytes
            message = message[:36] + _LENGTH.pack(length) + message[40:] + self.tail
        super().put_counted(message)

    def _take(self, j, raw, step, rnd):
        return super()._take(j, self._cut(j, raw), step, rnd)

    def _cut(self, j, raw):
        """File the position tail of ``j``'s STATE message and return the message without it."""
        if len(raw) < wire.HEADER.size + self._tail_bytes or not raw.startswith(self._prefix):
            return raw
        sender, m_step, _ = _HEAD.unpack_from(raw, 16)
        if sender == j:
            self._note(j, m_step + 1, self._tail.unpack_from(raw, len(raw) - self._tail_bytes))
        length = _LENGTH.unpack_from(raw, 36)[0] - self._tail_bytes
        return raw[:36] + _LENGTH.pack(length & 0xFFFFFFFF) + raw[40:len(raw) - self._tail_bytes]

    def _file(self, j, msg, step, rnd):
        # A round message that came during the start-up (decoded, tail included).
        if msg.kind == wire.STATE and msg.sender == j and len(msg.payload) >= self.dim:
            self._note(j, msg.step + 1, msg.payload[-self.dim:].tolist())
            msg = msg._replace(payload=msg.payload[:-self.dim])
        super()._file(j, msg, step, rnd)

    def _other(self, j, msg, step, rnd):
        if msg.kind == wire.HELLO and msg.sender == j:
            self._linkup_hello(j, msg)  # a link-up handshake (its or another link's): no drop
        else:
            super()._other(j, msg, step, rnd)

    # -- links that come up --------------------------------------------------------
    def _linkup_hello(self, j, msg):
        linking = self._linking
        if linking is not None and msg.step == linking[0]:
            linking[1].add(j)
            if self.i in msg.payload:
                linking[2].add(j)

    def link_up(self, step, degrees):
        """Bring up the links of ``step`` to the sensors ``degrees`` (``{j: its degree}``), race-free.

        Subscribes to each one's round messages, then repeats a HELLO of ``step`` (payload:
        the ids heard) until each has been heard and has heard this sensor, and one last
        HELLO. Round messages of ``step`` that come meanwhile are kept; older ones (sent
        before this link existed) are not for it and are passed over.
        """
        new = sorted(j for j in degrees if j not in self._subs)
        for j in new:
            self._subs[j] = self._session.declare_subscriber(self._keys.state(j))
            self._state_keys[j], self._early[j] = self._keys.state(j), {}
        heard, acked = set(), set()
        self._linking = (step, heard, acked)
        wanted = set(new)
        end = time.monotonic() + self.watchdog.timeout_s
        last_sent, told, nap = 0.0, None, POLL_MIN_S
        try:
            while not wanted <= (heard & acked):
                if self.aborted:
                    raise Aborted(f"sensor {self.i}: the run was aborted")
                now = time.monotonic()
                if now > end:
                    raise WaitTimeout(f"sensor {self.i}: no handshake with sensors {sorted(wanted - (heard & acked))} "
                                      f"for the links of step {step} within network.timeout_s = "
                                      f"{self.watchdog.timeout_s:g} s")
                if told != len(heard) or now - last_sent >= HANDSHAKE_PERIOD_S:
                    self._say_hello(step, heard)
                    last_sent, told = now, len(heard)
                time.sleep(nap)
                got = False
                for j in new:
                    got |= self._poll_link(j, step)
                nap = POLL_MIN_S if got else min(2.0 * nap, HANDSHAKE_PERIOD_S)
            self._say_hello(step, heard)
        finally:
            self._linking = None
            self.watchdog.progress += 1
        for j in new:
            self.heard[j] = int(degrees[j])
        self.neighbours = sorted([*self.neighbours, *new])
        self.degree = len(self.neighbours)

    def _say_hello(self, step, heard):
        self._state.put(wire.encode(wire.HELLO, self.run, self.i, step, -1, self.degree, sorted(heard)))

    def _poll_link(self, j, step):
        """Empty ``j``'s new channel: its hellos, its round messages of ``step`` on (kept)."""
        got = False
        while (sample := self._subs[j].try_recv()) is not None:
            got = True
            raw = sample.payload.to_bytes()
            if len(raw) >= wire.HEADER.size and raw[5] == wire.STATE and _HEAD.unpack_from(raw, 16)[1] < step:
                continue  # sent before this link came up
            if len(raw) >= wire.HEADER.size and raw[5] == wire.HELLO:
                msg = wire.decode_counted(raw, self.run, self.drops)
                if msg is not None and msg.sender == j:
                    self._linkup_hello(j, msg)
                continue
            self._take(j, raw, step, -1)  # a round message of this step: kept for its round
        return got

    def close(self):
        """Undeclare the position subscriber and publisher, then close as a RobustLink."""
        for entity in (self._position_sub, self._position_pub):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
        super().close()
