"""The start and the end of a sensor's link: the neighbour handshake, READY until START, END.

:class:`StartupMixin` is part of :class:`agents.transport.link.SensorLink`; it uses the
link's subscribers, publishers and flags.

A message published before the receiving subscription has propagated is lost
silently, so round 0 only starts once both directions of every link are proven by the
hello handshake, and nobody computes before the monitor's START.
"""

import gc
import time

from agents import timeline
from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout

__all__ = ["DRAIN_S", "HANDSHAKE_PERIOD_S", "HELLO_FANOUT", "HELLO_FAST", "HELLO_REPEAT_S", "HELLO_SLOW_S",
           "POLL_MAX_S", "POLL_MIN_S", "READY_SLOW_S", "StartupMixin"]

HANDSHAKE_PERIOD_S, HELLO_REPEAT_S = 0.02, 0.25
#: Hellos repeat every HELLO_REPEAT_S for the first HELLO_FAST, then ever more slowly, down
#: to one every HELLO_SLOW_S (a link whose subscription takes long to propagate).
HELLO_FAST, HELLO_SLOW_S = 4, 1.0
#: The handshake's pause between two looks at the channels: from POLL_MIN_S, doubling
#: while nothing comes, up to POLL_MAX_S.
POLL_MIN_S, POLL_MAX_S = 0.001, 0.05
#: READY repeats ever more slowly, down to once every READY_SLOW_S (a READY is lost only if
#: sent before the monitor's subscription reached the router: early in a start-up).
READY_SLOW_S = 2.0
#: The longest pause of a wait before START without a look at the neighbours' channels (the
#: late hellos of a neighbour still shaking hands: a few a second at most). Every pause is
#: a wake-up of each of the n agents waiting: at n = 500, with 0.5 s, the wait before START
#: took a fifth of their start-up CPU.
DRAIN_S = 1.0
#: Above this many neighbours the hello periods grow with the degree: every hello goes
#: to every neighbour, and n sensors of degree n - 1 would otherwise flood the router.
HELLO_FANOUT = 8


class StartupMixin:
    """Handshake, announcement and the waits around the rounds of a :class:`SensorLink`.

    Attributes
    ----------
    hello_tag : tuple of float
        Sent after the heard ids in every hello (negative floats, never an id): the
        fingerprint of the agent's consensus weights (:mod:`agents.agent.fingerprint`).
    heard_tags : dict int -> tuple of float
        Each neighbour's ``hello_tag``, filled in by :meth:`handshake`.
    """

    hello_tag = ()

    def handshake(self, deadline):
        """Exchange hellos until every neighbour is heard and has heard us; return their degrees.

        A hello lists the neighbours its sender has heard. Messages published before a
        subscription has propagated are lost silently, so hellos repeat (at once when there
        is news -- a neighbour newly heard, or a hello from one that has not heard us yet --,
        else every :data:`HELLO_REPEAT_S`, that period doubling after :data:`HELLO_FAST`
        hellos up to :data:`HELLO_SLOW_S`) until both directions of every link are proven;
        one last hello then tells the neighbours. An agent started long before its
        neighbour thus answers the neighbour's first hellos at once rather than at its
        slowest period (at n = 500 the last links of the start-up took up to a second each). Both periods grow with
        the degree above :data:`HELLO_FANOUT` neighbours. Between two looks at the
        neighbours' channels the agent sleeps :data:`POLL_MIN_S`, doubling while nothing
        comes up to :data:`POLL_MAX_S`: n agents polling every 10 ms took the CPU that the
        agents still starting needed.
        """
        heard, acked, degrees = set(), set(), {}
        self.heard_tags = {}
        wanted = set(self.neighbours)
        last_sent, told, sent, nap, asked = 0.0, None, 0, POLL_MIN_S, False
        news_s = HANDSHAKE_PERIOD_S * max(1.0, len(wanted) / HELLO_FANOUT)
        repeat_s = max(HELLO_REPEAT_S, 4.0 * news_s)
        while not wanted <= (heard & acked):
            wanted = set(self.neighbours) - self.absent_neighbours()
            now = time.monotonic()
            if now > deadline:
                missing = sorted(wanted - (heard & acked))
                raise WaitTimeout(f"sensor {self.i}: no handshake with neighbours {missing} within the start-up time")
            every = max(repeat_s, min(HELLO_REPEAT_S * 2.0 ** max(sent - HELLO_FAST, 0), HELLO_SLOW_S))
            if ((told != len(heard) or asked) and now - last_sent >= news_s) or now - last_sent >= every:
                if not sent:
                    timeline.mark("hello")
                self._hello(heard)
                last_sent, told, sent, asked = now, len(heard), sent + 1, False
            time.sleep(nap)
            got = False
            for j in self.neighbours:
                if self._poll(j, heard, acked, degrees):
                    got = True
                    asked |= j not in acked  # j is listening and has not heard us: answer at once
            nap = POLL_MIN_S if got else min(2.0 * nap, POLL_MAX_S)
            if got and wanted <= heard:
                timeline.mark("heard")
        self._hello(heard)
        timeline.mark("handshake")
        return degrees

    def absent_neighbours(self):
        """Return the neighbours known to have died before the start (none on a fixed graph)."""
        return set()

    def _hello(self, heard):
        self._state.put(wire.encode(wire.HELLO, self.run, self.i, -1, -1, self.degree,
                                    [*sorted(heard), *self.hello_tag]))

    def _poll(self, j, heard=None, acked=None, degrees=None):
        """Empty neighbour ``j``'s channel without waiting (a full channel stalls the session).

        Hellos update ``heard``/``acked``/``degrees`` when given; round messages are kept
        for round 0 on. Return True if anything came.
        """
        got = False
        while (sample := self._subs[j].try_recv()) is not None:
            got = True
            msg = wire.decode_counted(sample.payload.to_bytes(), self.run, self.drops)
            if msg is None:
                continue
            if msg.kind == wire.HELLO and msg.sender == j:
                if heard is not None:
                    heard.add(j)
                    degrees[j] = msg.degree
                    self.heard_tags[j] = tuple(float(v) for v in msg.payload if v < 0)
                    if self.i in msg.payload:
                        acked.add(j)
            elif msg.kind in (wire.STATE, wire.PACKED) and msg.sender == j:
                self._file(j, msg, 0, 0)
            else:
                self._other(j, msg, -1, -1)
        return got

    def drain(self):
        """Empty every neighbour's channel without waiting (in any wait before START)."""
        for j in self.neighbours:
            self._poll(j)

    def announce(self, deadline, period_s=0.1):
        """Declare the liveliness token and repeat READY until the monitor's START.

        READY repeats every ``period_s`` at first, the period doubling up to
        :data:`READY_SLOW_S` (a READY sent before the monitor's subscription reached this
        session is lost; 500 agents repeating it every 0.1 s sent the monitor 5,000 a second).
        The neighbours' channels are emptied meanwhile: late hellos of neighbours still
        shaking hands would otherwise fill them. The objects made so far are then left out
        of every later garbage collection (:func:`gc.freeze`): a full collection during the
        rounds would otherwise walk all of them.

        Raises
        ------
        WaitTimeout
            If no START comes before ``deadline``.
        """
        if self._token is None:
            self._token = self._session.liveliness().declare_token(self._keys.alive(self.i))
        timeline.mark("token")
        # The payload: the fingerprint of this agent's scenario (agents.fingerprint), if set.
        ready = wire.encode(wire.READY, self.run, self.i, -1, -1, self.degree, getattr(self, "fingerprint", ()))
        self.repeat_until(lambda: self.started, lambda: self._telemetry.put(ready), period_s, deadline,
                          "no start from the monitor", slowest_s=READY_SLOW_S)
        gc.freeze()

    def repeat_until(self, done, send, period_s, deadline, waiting_for, *, slowest_s=None):
        """Call ``send()`` until ``done()``; empty the neighbours' channels meanwhile.

        The first call is at once, the next after ``period_s``; with ``slowest_s`` the
        period doubles after each call up to ``slowest_s``. Between calls the agent sleeps
        until a control message (START, ABORT, END) ends the pause, or at most
        :data:`DRAIN_S` (it then empties the channels and looks at ``done()`` again).

        Raises
        ------
        WaitTimeout
            ``"sensor i: <waiting_for> within the start-up time"``, past ``deadline``.
        Aborted
            If the run is aborted meanwhile.
        """
        due, period = 0.0, period_s
        while not done():
            if self.aborted:
                raise Aborted(f"sensor {self.i}: the run was aborted before it started")
            now = time.monotonic()
            if now > deadline:
                raise WaitTimeout(f"sensor {self.i}: {waiting_for} within the start-up time")
            if now >= due:
                send()
                due = now + period
                if slowest_s is not None:
                    period = min(2.0 * period, slowest_s)
            self._news.wait(min(max(due - now, 0.001), DRAIN_S))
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
            if self.replay_nonce != self._replayed:
                self.replay()
        return self.ended
