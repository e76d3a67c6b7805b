"""The transport of a sensor that survives faults: departures, lost and late messages.

:class:`RobustLink` is a :class:`~agents.transport.link.SensorLink` whose waits also end
when the awaited neighbour has left the run (its liveliness token went away, see
:mod:`agents.transport.departures`), that applies the ``[faults]`` injections of the scenario,
and whose round messages may have any length (estimator ``"flow"`` sends one block
per neighbour).

Fault injections (stateless and seeded, so every engine decides alike):

- ``faults.loss``: the receiver of the message of (step, round) from ``j`` discards
  it when ``consensus.faults.loss.loss_draw(seed, i, j, step, round) < loss`` and counts it
  as ``lost``. The message did arrive, so a loss costs no timeout; its payload and the
  degree in its header are not used (the stop proposal in its header still is).
- ``faults.delay_s``: the sender sleeps a uniform ``[0, delay_s]`` s, drawn from its
  own seeded stream, before it publishes each round message. Rounds are synchronous,
  so a delay changes the timing and never the numbers.

The flow payload: for each neighbour ``j`` in increasing order, the number ``j``
followed by the running sum ``A_ij`` (d x d; in a consensus-fusion tracking run the
stacked ``2 d*d + d`` numbers of :mod:`consensus.tracking.info_rounds`); the header's degree is the
number of blocks. The receiver uses the block labelled with its own id
(:mod:`agents.transport.flowcodec` packs and reads the usual ones with one ``struct`` call).
"""

import time

import numpy as np

from agents.transport import wire
from agents.transport.departures import Departures
from agents.transport.errors import WaitTimeout
from agents.transport.flowcodec import FlowCodec, pick_flow, take_state
from agents.transport.link import EARLY_LIMIT, SensorLink
from agents.transport.rejoin import Rejoin, RejoinMixin
from consensus.faults.loss import loss_draw
from consensus.network.compress import Packed

__all__ = ["GONE", "LOST", "RobustLink", "SilentNeighbour"]

#: What :meth:`RobustLink.receive` returns for a neighbour that left, and for a lost message.
GONE, LOST = "gone", "lost"
_DELAY_STREAM = 0x44454C41


class SilentNeighbour(WaitTimeout):
    """A live neighbour sent nothing usable for ``timeout_s``."""

    def __init__(self, message, neighbour, step, rnd):
        super().__init__(message)
        self.neighbour, self.step, self.round = neighbour, step, rnd


class RobustLink(RejoinMixin, SensorLink):
    """A :class:`~agents.transport.link.SensorLink` that survives departures and injects faults.

    Parameters
    ----------
    session, keys, i, n, neighbours, degree, shape, timeout_s
        As for :class:`~agents.transport.link.SensorLink`.
    flow : bool
        Round messages are flow payloads (:func:`agents.transport.flowcodec.pack_flow`) rather than d x d matrices.
    size, row_extra : int, optional
        As for :class:`~agents.transport.link.SensorLink` (a round state of ``size`` numbers).
    loss, delay_s : float
        ``faults.loss`` and ``faults.delay_s``.
    seed : int
        The scenario's seed (loss draws and delay streams).
    rejoins : bool
        Departed neighbours may rejoin (:mod:`agents.transport.rejoin`; the RobustSensor loop
        with estimator "flow").
    fresh : bool
        This is the first process of sensor ``i`` in the run (started with it): no earlier
        one can hold its liveliness token.
    """

    def __init__(self, session, keys, i, n, neighbours, degree, shape, timeout_s, *,
                 flow=False, loss=0.0, delay_s=0.0, seed=0, size=None, row_extra=0, rejoins=False, fresh=False):
        super().__init__(session, keys, i, n, neighbours, degree, shape, timeout_s, size=size,
                         row_extra=row_extra)
        self.flow, self.loss, self.delay_s, self.seed = flow, float(loss), float(delay_s), seed
        #: The degree in the header of the last message used from each neighbour.
        self.heard = {}
        self._flow_codec = FlowCodec(self.run, self.size) if flow else None
        self._delays = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_DELAY_STREAM, i)))
        self.departures = Departures(session, keys, i, n, self.drops, self.watchdog.post, watch=neighbours)
        self._init_rejoin(session, keys, neighbours if rejoins else ())
        # A new process for a departed id declares its token once the old one's is gone
        # (zenoh merges tokens of one key: the old one's removal would never be seen). The
        # first process of an id, started with the run, has no predecessor: it skips the
        # query (a round trip to a router that is busy with every other agent's start).
        if not fresh:
            self._wait_token_free(session, keys)
        # The token comes before the handshake: a death during the start-up is then a
        # departure that the neighbours' handshakes and the monitor see.
        self._token = session.liveliness().declare_token(keys.alive(i))
        self.token_declared_at = time.monotonic()

    # -- the start-up --------------------------------------------------------------
    def absent_neighbours(self):
        """Return the neighbours that died during the start-up (token gone, or the launcher's notice).

        The handshake asks at every turn: once round messages showed that the swarm runs
        without this sensor, it raises :class:`~agents.transport.rejoin.Rejoin` instead.
        """
        if self.running_without_me:
            raise Rejoin(f"sensor {self.i}: the swarm runs without it; rejoining")
        return {j for j in self.neighbours if self.departures.gone(j) or j in self.gone_notices}

    def handshake(self, deadline):
        """Shake hands with every neighbour still alive; forget those that died meanwhile."""
        degrees = super().handshake(deadline)
        for j in sorted(self.absent_neighbours()):
            self.departures.mark(j)
            self.remove_neighbour(j)
        return degrees

    def announce(self, deadline, period_s=0.1):
        """READY until START; then forget the agents the run starts without (START's payload)."""
        super().announce(deadline, period_s)
        self.departures.watch_all()
        for j in sorted(self.absent | self.gone_notices):
            self.departures.mark(j)
            if j in self._subs:
                self.remove_neighbour(j)

    def departed_notice(self, ids):
        """Count ``ids`` out of the run (the monitor's GONE; a zenoh callback: it only records).

        The tokens of non-neighbours are followed only from START on: one that went between
        the READY that START waited for and that subscription is known from this notice.
        """
        for j in ids:
            self.departures.mark(j)

    # -- sending -------------------------------------------------------------------
    def send(self, step, rnd, x):
        """Publish a round message, after the injected delay if any; ``{j: A_ij}`` as a flow payload."""
        if self.delay_s > 0:
            time.sleep(self._delays.uniform(0.0, self.delay_s))
        if type(x) is dict:
            self.put_counted(self._flow_codec.pack(self.i, step, rnd, self.degree, x,
                                                   -1 if self.stop_at is None else self.stop_at))
        else:
            super().send(step, rnd, x)

    def done(self, last_step):
        """Send the queued telemetry and DONE, then announce the end to the other agents."""
        super().done(last_step)
        self.departures.finish(last_step)

    # -- receiving -----------------------------------------------------------------
    def receive(self, j, step, rnd):
        """Return ``j``'s payload of (step, round) (``A_ji`` for flow), :data:`LOST` or :data:`GONE`.

        Raises
        ------
        SilentNeighbour
            ``j`` is alive but sent nothing usable for ``timeout_s``.
        Aborted
            The monitor aborted the run while this sensor waited.
        """
        early = self._early[j]
        hit = early.pop((step, rnd), None) if early else None
        if hit is None:
            if self._joins or self.departures.gone(j):
                hit = self._wait(j, step, rnd)
            else:  # the usual case: the next message on j's key is the awaited one
                watchdog = self.watchdog
                watchdog.waiting_key = self._state_keys[j]
                raw = self._subs[j].recv().payload.to_bytes()
                fast = self._flow_codec.unpack(raw, j, step, rnd, self.i) if self.flow else None
                if fast is not None:  # what _take does with it, inline
                    payload, degree, stop = fast
                    watchdog.progress += 1
                    if stop >= 0 and (self.stop_at is None or stop < self.stop_at):
                        self.stop_at = stop
                    hit = payload, degree
                else:
                    hit = self._take(j, raw, step, rnd) or self._wait(j, step, rnd)
            if hit is GONE:
                return GONE
        payload, degree = hit
        if self.loss > 0 and loss_draw(self.seed, self.i, j, step, rnd) < self.loss:
            self.drops["lost"] += 1
            return LOST
        self.heard[j] = degree
        return payload

    def _wait(self, j, step, rnd):
        sub, watchdog = self._subs[j], self.watchdog
        watchdog.waiting_key = self._state_keys[j]
        while True:
            if self.departures.gone(j):
                return self._last_call(j, step, rnd)
            if self._joins:
                self.answer_joins(step + 1)
            got = self._take(j, sub.recv().payload.to_bytes(), step, rnd)
            if got is not None:
                return got

    def _last_call(self, j, step, rnd):
        """``j``'s token is gone: use its message if it is already here, else it left."""
        self.departures.settle(j)
        while (sample := self._subs[j].try_recv()) is not None:
            got = self._take(j, sample.payload.to_bytes(), step, rnd)
            if got is not None:
                return got
        return GONE

    def _take(self, j, raw, step, rnd):
        """Handle one message on ``j``'s key; return ``(payload, degree)`` if it is the awaited one."""
        if not raw and self.header_only:  # j skips the awaited round (SensorLink.skip)
            self.watchdog.progress += 1
            return np.empty(0), self.heard[j]
        fast = self._flow_codec.unpack(raw, j, step, rnd, self.i) if self.flow else take_state(self._fast, raw, j,
                                                                                               step, rnd)
        if fast is not None:
            payload, degree, stop = fast
            self.watchdog.progress += 1
            if stop >= 0 and (self.stop_at is None or stop < self.stop_at):
                self.stop_at = stop
            return payload, degree
        msg = wire.decode_counted(raw, self.run, self.drops)
        if msg is None:
            return None
        packed = msg.kind == wire.PACKED and self.header_only
        if (msg.kind != wire.STATE and not packed) or msg.sender != j:
            self._other(j, msg, step, rnd)
            return None
        payload = self._unpack(msg)
        if payload is None and msg.step < self.edge_from.get(j, 0):
            return None  # sent before this rejoiner's edge came back: no block for it, no drop
        if payload is not None and msg.step == step and msg.round == rnd:
            self.watchdog.progress += 1
            if msg.stop >= 0 and (self.stop_at is None or msg.stop < self.stop_at):
                self.stop_at = msg.stop
            return payload, msg.degree
        self._keep(j, msg, payload, step, rnd)
        return None

    def _unpack(self, msg):
        if msg.kind == wire.PACKED:
            return Packed(msg.payload.tobytes())  # the sender's compressed change
        if self.header_only and not len(msg.payload):
            return msg.payload  # a header alone: nothing new from the sender
        if self.flow:
            return pick_flow(msg.payload, msg.degree, self.i, self.shape[0], self.size)
        if len(msg.payload) != self.size:
            return None
        return msg.payload.reshape(self.shape) if self.size == np.prod(self.shape) else msg.payload

    def _keep(self, j, msg, payload, step, rnd):
        if payload is None:
            self.drops["wrong_shape"] += 1
        elif (msg.step, msg.round) < (step, rnd):
            self.drops["stale"] += 1
        elif len(self._early[j]) >= EARLY_LIMIT:
            self.drops["overflow"] += 1
        else:
            self._early[j][(msg.step, msg.round)] = (payload, msg.degree)

    def _file(self, j, msg, step, rnd):
        # Round messages that arrive while the run starts (SensorLink._poll). One of a step
        # >= 1 comes from a swarm that runs without this sensor: no neighbour gets past
        # step 0 without its round-0 message.
        if msg.step >= 1:
            self.running_without_me = True
            self.heard_running.add(j)
        else:
            self._keep(j, msg, self._unpack(msg), step, rnd)

    def _other(self, j, msg, step, rnd):
        if msg.kind == wire.HELLO and msg.sender == j and (step, rnd) > (0, 0):
            self.drops["unexpected"] += 1  # j's hellos all came before its round 0
        else:
            super()._other(j, msg, step, rnd)

    def _on_wake(self, j, msg, step, rnd):
        if self.watchdog.classify(msg) == "timeout" and not self.aborted:
            raise SilentNeighbour(f"sensor {self.i}: no message from neighbour {j} for step {step} "
                                  f"round {rnd} within network.timeout_s = {self.watchdog.timeout_s:g} s",
                                  j, step, rnd)
        super()._on_wake(j, msg, step, rnd)

    # -- control -------------------------------------------------------------------
    def _control_message(self, msg):
        # From the zenoh callback: count what the base class ignores, then let it act.
        if ((msg.sender == wire.MONITOR and msg.kind not in (wire.START, wire.STOP, wire.ABORT, wire.END,
                                                             wire.REPLAY, wire.GONE))
                or (msg.sender == wire.LAUNCHER and msg.kind not in (wire.ABORT, wire.GONE))):
            self.drops["unexpected"] += 1
            return
        super()._control_message(msg)

    # -- the neighbour set ---------------------------------------------------------
    def remove_neighbour(self, j):
        """Forget neighbour ``j`` (it left): no more waits for it; the header degree drops."""
        super().remove_neighbour(j)
        self.heard.pop(j, None)
        self.degree = len(self.neighbours)

    def report_silence(self, exc):
        """Tell the monitor which neighbour fell silent (before this agent gives up)."""
        self._telemetry.put(wire.encode(wire.SILENT, self.run, self.i, exc.step, exc.round, self.degree,
                                        [float(exc.neighbour)]))

    def close(self):
        """Undeclare the departure subscriptions, then close as a SensorLink."""
        self.departures.close()
        self.close_rejoin()
        super().close()
