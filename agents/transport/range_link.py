"""The transport of a sensor whose links follow the positions (``network.links = "range"``).

:class:`RangeLink` is a :class:`~agents.transport.robust_link.RobustLink` with three more
things (docs/transport.md, "Range links", is the specification):

- **The position tail.** Every round message of step k carries, after its usual payload,
  the sender's position ``s^{k+1}`` after its move of step k (d float64; the header's
  ``length`` counts them). The sender appends it to the bytes it puts (:meth:`put_counted`);
  the receiver cuts it off the raw bytes before anything else reads them and files it
  (:attr:`positions`), so every other part of the link sees the usual message.
- **Positions.** Right after its move of step k the sensor publishes POSITION (step
  k + 1, payload ``s^{k+1}``) on the key of its spatial cell and follows the cells around
  its own (:mod:`agents.transport.positions`); at the start of step k the sensor loop waits
  there for ``s^k`` of the sensors near it (:mod:`agents.agent.range_sensor`).
- **Links that come up and go down.** A link that goes down at step k: the subscription
  to the other's round messages is undeclared (:meth:`remove_neighbour`). A link that
  comes up: both ends subscribe to each other's state key and shake hands with a HELLO of
  step k (:meth:`link_up`: the start-up's two-way proof, for these links only) before
  either sends its first round message of step k, so none of them is lost.
"""

import struct
import time

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.positions import Positions
from agents.transport.robust_link import RobustLink
from agents.transport.startup import POLL_MIN_S

__all__ = ["LINK_HELLO_S", "RangeLink"]

#: A link-up HELLO repeats this often (s) until the link is proven: both ends subscribe at
#: once, so the first hellos usually go out before the other's subscription has arrived.
LINK_HELLO_S = 0.005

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

    def __init__(self, session, keys, i, n, neighbours, degree, shape, timeout_s, *, side, s0, flow=False,
                 loss=0.0, delay_s=0.0, seed=0, fresh=False):
        super().__init__(session, keys, i, n, neighbours, degree, shape, timeout_s, flow=flow, loss=loss,
                         delay_s=delay_s, seed=seed, fresh=fresh)
        self.dim = int(shape[0])
        self._tail = struct.Struct(f"<{self.dim}d")
        self._tail_bytes = 8 * self.dim
        self._prefix = self._codec.prefix
        #: This sensor's position after its last move, packed (the tail of its round messages).
        self.tail = None
        self._position = tuple(float(v) for v in s0)
        #: The positions this sensor publishes and hears (:mod:`agents.transport.positions`).
        self.positions = Positions(session, keys, i, n, side, s0, self.drops)
        #: A link-up handshake going on: (step, heard, acked, degrees), or None.
        self._linking = None

    # -- positions -----------------------------------------------------------------
    def publish_position(self, step, s):
        """Publish ``s`` = this sensor's ``s^step`` (after its move of step - 1) and make it the tail."""
        self.tail = self._tail.pack(*s)
        self.positions.publish(step, s, self._position, self.degree)
        self._position = tuple(s)

    def _note(self, j, step, s):
        self.positions.note(j, step, s)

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
            linking[3][j] = msg.degree
            if self.i in msg.payload:
                linking[2].add(j)

    def link_up(self, step, new, degree):
        """Bring up the links of ``step`` to the sensors ``new``, race-free; return ``{j: its degree}``.

        ``degree``: this sensor's degree in the links of ``step``, carried in its hellos (the
        other end admits it with it). Subscribes to each new one's round messages, then
        repeats a HELLO of ``step`` (payload: the ids heard) until each has been heard and has
        heard this sensor, and one last HELLO. Round messages of ``step`` that come meanwhile
        are kept; older ones (sent before this link existed) are not for it and are passed over.
        """
        new = sorted(new)
        for j in new:
            self._subs[j] = self._session.declare_subscriber(self._keys.state(j))
            self._state_keys[j], self._early[j] = self._keys.state(j), {}
        heard, acked, degrees = set(), set(), {}
        self._linking = (step, heard, acked, degrees)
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
                if told != len(heard) or now - last_sent >= LINK_HELLO_S:
                    self._say_hello(step, heard, degree)
                    last_sent, told = now, len(heard)
                time.sleep(nap)
                got = False
                for j in new:
                    got |= self._poll_link(j, step)
                nap = POLL_MIN_S if got else min(2.0 * nap, LINK_HELLO_S)
            self._say_hello(step, heard, degree)
        finally:
            self._linking = None
            self.watchdog.progress += 1
        for j in new:
            self.heard[j] = int(degrees[j])
        self.neighbours = sorted([*self.neighbours, *new])
        self.degree = len(self.neighbours)
        return {j: degrees[j] for j in new}

    def _say_hello(self, step, heard, degree):
        self._state.put(wire.encode(wire.HELLO, self.run, self.i, step, -1, degree, sorted(heard)))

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
        """Undeclare the cell subscribers, then close as a RobustLink."""
        self.positions.close()
        super().close()
