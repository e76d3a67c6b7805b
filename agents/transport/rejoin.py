"""A departed sensor's new process re-enters the running swarm: JOIN, ADMIT, REJOINED.

:class:`RejoinMixin` is part of :class:`agents.transport.robust_link.RobustLink`. All three
messages go on ``swarm/<run>/join`` (:data:`agents.transport.wire.JOIN` and the next two).

1. The new process starts as any agent. In its handshake it gets round messages of its
   neighbours that have no block for it (or of a step >= 1): the swarm runs without it,
   so it rejoins instead (:class:`Rejoin`).
2. It takes a snapshot of the liveliness tokens (a query, not the subscriber's
   asynchronous history): a sensor without a token has left (it counts it out of
   ``n_alive``); the neighbours it waits for are its graph neighbours that hold a token.
   It publishes JOIN (payload: those neighbours) every :data:`JOIN_PERIOD_S`. A neighbour
   whose own JOIN it hears rejoins too: it stops waiting for it (that edge stays down).
3. A running neighbour listed in the JOIN, once it has dropped the old process from its
   neighbour set and sees the new token, subscribes to the rejoiner's round messages and
   answers ADMIT with ``K_j`` = its next step boundary + :data:`AHEAD_STEPS` (from the top
   of a step, or from inside a wait: the JOIN's callback nudges a blocked wait). At the
   top of step ``K_j`` it holds until REJOINED comes (at most ``timeout_s / 2``, so that its
   own neighbours do not time out on it; if the new process dies meanwhile, or REJOINED does
   not come, it forgets it and goes on).
4. With an ADMIT from every neighbour it waits for (those that left meanwhile are
   dropped), the rejoiner publishes REJOINED with ``K = max K_j``: every neighbour is
   then at or before the top of step K, and takes the rejoiner in at exactly step K,
   round 0 (its subscription is already there). The rejoiner runs from step K with
   exactly those neighbours, ``x = phi`` at its initial position and no flow; each
   neighbour starts the shared edge with no flow too (:meth:`consensus.estimators.flow.FlowNode.admit`),
   so ``sum x = sum phi`` holds over the sensors in the run. Every other agent counts it
   in ``n_alive`` again from the first step >= K it reaches; the monitor from step K.

The neighbour set and the header degree of the rejoiner at step K are exactly the
neighbours that admitted it for K, and every neighbour's round messages carry a block
for it from step K on: the two sides cannot disagree (the earlier prototype took the
rejoiner's neighbour set from the liveliness history, which may not have arrived, and
its header degree from another count than its blocks: its first round messages were then
dropped as ``wrong_shape``).
"""

import time

import zenoh

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout

__all__ = ["AHEAD_STEPS", "HOLD_FRACTION", "JOIN_PERIOD_S", "Rejoin", "RejoinMixin", "TOKEN_FREE_S"]

#: A neighbour takes a rejoiner back this many steps after its next step boundary.
AHEAD_STEPS = 2
JOIN_PERIOD_S = 0.1
#: A neighbour holds at most this fraction of ``network.timeout_s`` for a REJOINED.
HOLD_FRACTION = 0.5
#: How long a new process waits for the key ``alive/<i>`` to be free (the old process's token).
TOKEN_FREE_S = 3.0
#: How long one liveliness query may take before it is asked again.
QUERY_S = 2.0
_POLL_S = 0.002


def _token_holders(session, key, n, deadline):
    """Return the ids holding a liveliness token on ``key``, from a query answered in full.

    A query that times out (a loaded machine) yields an error reply, and its answer may be
    incomplete: it is asked again, until ``deadline`` (then the last answer is taken).
    """
    while True:
        replies = list(session.liveliness().get(key, timeout=QUERY_S))
        held = {wire.token_owner(r.ok.key_expr, n) for r in replies if r.ok is not None}
        if all(r.err is None for r in replies) or time.monotonic() > deadline:
            return held


class Rejoin(Exception):
    """The swarm already runs without this sensor: it re-enters it instead of shaking hands."""


class RejoinMixin:
    """The rejoiner's side and its neighbours' side of a rejoin, for a RobustLink."""

    def _init_rejoin(self, session, keys, graph_neighbours):
        self.graph_neighbours = frozenset(graph_neighbours)
        #: The swarm was seen running without this sensor (during its handshake).
        self.running_without_me = False
        #: Neighbours whose round messages of a running swarm came during the handshake.
        self.heard_running = set()
        #: Callbacks' records: JOINs (rejoiner -> its degree), ADMITs for this sensor
        #: (neighbour -> (K_j, degree)), REJOINEDs (rejoiner -> (K, degree, neighbours)).
        self._joins, self._admits, self._rejoined = {}, {}, {}
        #: Rejoiners this sensor admitted: id -> (K_j, subscriber to its round messages, degree).
        self._admitting = {}
        #: A rejoiner's neighbours -> the step its edge came back at (their older messages
        #: have no block for it).
        self.edge_from = {}
        self._join_pub = self._join_sub = None
        if self.graph_neighbours:
            self._join_pub = session.declare_publisher(keys.join, congestion_control=zenoh.CongestionControl.BLOCK)
            self._join_sub = session.declare_subscriber(keys.join, self._on_join)

    def _wait_token_free(self, session, keys):
        """Wait until no other process holds ``alive/<i>`` (the process this one replaces)."""
        end = time.monotonic() + TOKEN_FREE_S
        while self.i in _token_holders(session, keys.alive(self.i), self.n, end + QUERY_S):
            if time.monotonic() > end:
                raise WaitTimeout(f"sensor {self.i}: another process holds {keys.alive(self.i)}: "
                                  "this sensor is still in the run")
            time.sleep(0.05)

    # -- callbacks (record and nudge only) -----------------------------------------
    def _on_join(self, sample):
        msg = wire.decode_counted(sample.payload.to_bytes(), self.run, self.drops)
        if msg is None:
            return
        j = msg.sender
        if not 0 <= j < self.n:
            self.drops["unknown_sender"] += 1
        elif j == self.i:
            return
        elif msg.kind == wire.JOIN:
            if j in self.graph_neighbours and self.i in msg.payload:
                self._joins[j] = msg.degree
                self.watchdog.post()
        elif msg.kind == wire.ADMIT:
            if len(msg.payload) == 1 and msg.payload[0] == self.i:
                self._admits[j] = (msg.step, msg.degree)
        elif msg.kind == wire.REJOINED:
            if msg.step >= 0:
                self._rejoined[j] = (msg.step, msg.degree, {int(v) for v in msg.payload})
                self.watchdog.post()
        else:
            self.drops["unexpected"] += 1

    # -- the rejoiner --------------------------------------------------------------
    def rejoin(self, deadline, steps):
        """Re-enter the running swarm; return ``(K, {neighbour: its degree})``.

        Raises
        ------
        WaitTimeout
            No neighbour is in the run, a neighbour did not admit it before ``deadline``,
            or the run ends before step K.
        """
        self.departures.watch_all()
        waited = self._snapshot(deadline)
        last = 0.0
        while not waited <= set(self._admits):
            for j in waited & set(self._joins):  # a neighbour that rejoins too: no edge between us for now
                self.departures.mark_rejoining(j)
            waited = {j for j in waited if not self.departures.gone(j)}
            if not waited:
                raise WaitTimeout(f"sensor {self.i}: none of its neighbours is in the run; it cannot rejoin")
            if self.aborted:
                raise Aborted(f"sensor {self.i}: the run was aborted while it rejoined")
            now = time.monotonic()
            if now > deadline:
                raise WaitTimeout(f"sensor {self.i}: neighbours {sorted(waited - set(self._admits))} did not "
                                  "admit it back within the start-up time")
            if now - last >= JOIN_PERIOD_S:
                self._join_pub.put(wire.encode(wire.JOIN, self.run, self.i, -1, -1, len(waited),
                                               [float(j) for j in sorted(waited)]))
                last = now
            time.sleep(_POLL_S)
            self._drain_for_rejoin()
        if not waited:
            raise WaitTimeout(f"sensor {self.i}: none of its neighbours is in the run; it cannot rejoin")
        for j in [j for j in self.neighbours if j not in waited]:
            self.remove_neighbour(j)
        K = max(self._admits[j][0] for j in waited)
        self.degree = len(self.neighbours)
        # What the neighbours sent before step K has no block for this sensor: not a drop.
        self.edge_from = dict.fromkeys(self.neighbours, K)
        # Its round field: the milliseconds from this process's token to now (its own measure).
        took_ms = int(1000 * (time.monotonic() - self.token_declared_at))
        self._join_pub.put(wire.encode(wire.REJOINED, self.run, self.i, K, took_ms, self.degree,
                                       [float(j) for j in self.neighbours]))
        if K >= steps:
            raise WaitTimeout(f"sensor {self.i}: the run ends (step {steps}) before it could rejoin (step {K})")
        return K, {j: self._admits[j][1] for j in self.neighbours}

    def _snapshot(self, deadline):
        """Count the sensors without a token out of the run; return the neighbours that hold one.

        A liveliness query may answer in part on a loaded machine, so a sensor counts as
        holding a token if the query, the token subscriber's history or its round messages
        (heard during the handshake) say so; asked again until some neighbour is found.
        """
        while True:
            holders = _token_holders(self._session, self._keys.all_alive, self.n, time.monotonic() + 5 * QUERY_S)
            holders |= self.departures.alive_seen | self.heard_running
            waited = {j for j in self.neighbours if j in holders and not self.departures.gone(j)}
            if waited or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        for j in range(self.n):
            if j != self.i and j not in holders:
                self.departures.mark(j)
        return waited

    def _drain_for_rejoin(self):
        """Empty the neighbours' channels while waiting: nothing in them is for the new process yet."""
        for j in self.neighbours:
            while self._subs[j].try_recv() is not None:
                pass

    # -- the neighbours (every running sensor) -------------------------------------
    def answer_joins(self, boundary):
        """Answer the JOINs of departed neighbours alive again: ADMIT for ``boundary + AHEAD_STEPS``.

        ``boundary``: the next step whose top this sensor has not passed yet.
        """
        for j in list(self._joins):
            degree = self._joins.pop(j)
            if j in self.neighbours or not self.departures.alive_again(j):
                continue  # the old process is not dropped yet, or the new token not seen yet: its next JOIN
            if j not in self._admitting:
                sub = self._session.declare_subscriber(self._keys.state(j))
                self._admitting[j] = (boundary + AHEAD_STEPS, sub, degree)
            K_j = self._admitting[j][0]
            self._join_pub.put(wire.encode(wire.ADMIT, self.run, self.i, K_j, -1, self.degree + 1, [float(j)]))

    def rejoin_step(self, k):
        """At the top of step ``k``: answer JOINs, hold for REJOINED, take rejoiners in.

        Returns the ``(j, degree)`` that are neighbours again from this step on (the
        estimator starts their edges with no flow).
        """
        if not (self._joins or self._admitting or self._rejoined):
            return ()
        if self._joins:
            self.answer_joins(k)
        taken = []
        for j in list(self._admitting):
            K_j, sub, _ = self._admitting[j]
            if k < K_j and j not in self._rejoined:
                continue
            news = self._rejoined.get(j) if j in self._rejoined or self._hold(j, k) else None
            if news is not None and news[0] > k:
                continue  # its edges come back at a later step
            del self._admitting[j]
            if news is not None and news[0] == k and self.i in news[2] and self.departures.rejoin(j):
                self._add_neighbour(j, sub, news[1])
                taken.append((j, news[1]))
            else:
                sub.undeclare()  # it died again, never confirmed, or did not take this sensor
        for j, (K, _, _) in list(self._rejoined.items()):
            if k >= K and (j in self.neighbours or self.departures.rejoin(j) or not self.departures.alive_again(j)):
                del self._rejoined[j]  # a non-neighbour counts it in n_alive again from here
        return taken

    def _hold(self, j, k):
        """Wait at the top of step ``k`` for ``j``'s REJOINED; return False if it did not come in time.

        Also True when ``j``'s new process died meanwhile (then there is no news). The bound,
        half of ``timeout_s``, keeps this sensor's own neighbours from timing out on it.
        """
        end = time.monotonic() + HOLD_FRACTION * self.watchdog.timeout_s
        try:
            while j not in self._rejoined and self.departures.alive_again(j):
                if self.aborted:
                    raise Aborted(f"sensor {self.i}: the run was aborted")
                if time.monotonic() > end:
                    return False
                if self._joins:
                    self.answer_joins(k + 1)
                time.sleep(_POLL_S)
            return True
        finally:
            self.watchdog.progress += 1

    def _add_neighbour(self, j, sub, degree):
        self._subs[j], self._state_keys[j], self._early[j] = sub, self._keys.state(j), {}
        self.neighbours = sorted([*self.neighbours, j])
        self.degree = len(self.neighbours)
        self.heard[j] = degree

    def close_rejoin(self):
        """Undeclare the join key's subscriber and publisher and any pending subscription."""
        entities = [self._join_sub, self._join_pub, *(sub for _, sub, _ in self._admitting.values())]
        for entity in [e for e in entities if e is not None]:
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
