"""The monitor's Zenoh side and the phases of a run: ready, start (:mod:`agents.monitor.startup`), collect, end.

It declares its subscribers (all agents' telemetry, the liveliness tokens, control)
and its own token ``alive/monitor``; waits until all n agents are alive and READY;
publishes START (repeated until every agent's step-0 telemetry arrived); then reads
one TELEMETRY per agent and step. Each complete step gets the true G, the optimality
error and V_E; with ``control.tolerance`` > 0 the first step whose placement has both
below it ends the run: the monitor publishes STOP, the agents agree on a common last
step a little later, and the result is cut at that first step, as the reference
engine's. It then runs the all-to-all baseline in-process from the same placement.
With ``[tracking]`` and the central fusion it also runs the fusion role (the EKF,
:mod:`agents.monitor.fusion`) on a thread of its own, and the result is the tracking result
(:mod:`agents.monitor.tracking`); with ``tracking.fusion = "consensus"`` it runs no filter,
only observes, and builds the result from the agents' telemetry
(:mod:`agents.monitor.consensus_tracking`). In a run served live (``swarm run --foxglove``) it
publishes a snapshot of the latest complete step a few times a second (:mod:`agents.monitor.snapshot`).

An agent whose token disappears before its DONE fails the run (ABORT is published so
every agent ends), unless the run survives departures (:mod:`agents.monitor.faultwatch`): then the
departure is recorded and the run goes on while the survivors' graph stays connected;
a departed agent's new process that rejoins (REJOINED on ``join``) counts again from its
rejoin step (:mod:`agents.monitor.faultwatch`, :meth:`agents.monitor.collector.Collector.rejoin`).
An agent whose position or estimate stops being finite (DIVERGED, or a telemetry row
that is not finite) fails the run as diverged, once the steps before have arrived.
An agent that reports a silent neighbour (SILENT), or silence for a little over
``network.timeout_s`` (:attr:`agents.plan.RunPlan.monitor_timeout_s`), fails the run.
The process around it is :mod:`agents.monitor.run`.
"""

import os
import time

import zenoh

from agents.monitor.collector import Collector
from agents.monitor.faultwatch import FaultWatch
from agents.monitor.messages import DONE_GRACE_S, MessagesMixin, RunFailed
from agents.fingerprint import fingerprint
from agents.monitor.range_watch import RangeWatch
from agents.monitor.recovery import Recovery
from agents.monitor.startup import StartupMixin
from agents.results.ids import agent_ids
from agents.transport import wire
from agents.transport.watchdog import Watchdog

__all__ = ["DONE_GRACE_S", "Monitor", "RunFailed"]


class Monitor(StartupMixin, MessagesMixin):
    """The monitor's zenoh side and the run's bookkeeping.

    Parameters
    ----------
    session : zenoh.Session
    scenario : scenarios.Scenario
    plan : agents.plan.RunPlan
    keys : agents.transport.wire.Keys
    """

    def __init__(self, session, scenario, plan, keys, *, recover=False, launcher_pid=None, snapshots=False):
        self.scenario, self.plan, self.keys, self.n = scenario, plan, keys, plan.n
        #: This monitor replaces one that died (:mod:`agents.monitor.recovery`).
        self.recovery = Recovery(self) if recover else None
        self._put = zenoh.SampleKind.PUT
        self.collector = Collector(scenario, plan)
        self.faults = FaultWatch(scenario, plan)
        #: The links of every step of a range run, recomputed from the positions (None: fixed links).
        self.range_watch = RangeWatch(plan) if plan.moving_links else None
        self.collector.links = self.range_watch
        self._silence_started = self._diverging = False
        #: True while _check_flags waits out DONE_GRACE_S for the DONE of agents whose token went.
        self._in_grace = False
        self._fingerprint = fingerprint(scenario.resolved)
        self.ready, self.alive, self.left, self.done = set(), set(), set(), set()
        #: Agents whose handshake HELLO was seen (start-up only: who came up at all).
        self.hello = set()
        self.interrupted = False
        self.drops = dict.fromkeys(wire.DROP_REASONS, 0)
        self.stop_sent = False
        #: The launcher that started this monitor (None: started by hand); set when it died.
        self.launcher_pid, self.launcher_gone = launcher_pid, False
        #: The results folder written as steps complete (:mod:`agents.results.live`), or None.
        self.live = None
        #: START was sent; the agents the run started without.
        self.started, self.absent = False, []
        block = zenoh.CongestionControl.BLOCK
        self._telemetry = session.declare_subscriber(keys.all_telemetry, zenoh.handlers.FifoChannel(1 << 16))
        self._alive_sub = session.liveliness().declare_subscriber(keys.all_alive, self._on_alive, history=True)
        self._control_sub = session.declare_subscriber(keys.control, self._on_control)
        self._hello_sub = session.declare_subscriber(f"{keys.root}/agent/*/state", self._on_hello)
        #: REJOINED news not yet applied: agent -> (its rejoin step, Unix time heard).
        self._rejoin_news = {}
        self._join_sub = session.declare_subscriber(keys.join, self._on_join) if plan.rejoins else None
        self._control = session.declare_publisher(keys.control, congestion_control=block)
        self._progress = session.declare_publisher(keys.progress)
        self.watchdog = Watchdog(session, plan.monitor_timeout_s, keys.run, wire.MONITOR)
        self._wake_key = keys.telemetry("monitor")
        self._token = session.liveliness().declare_token(keys.monitor_alive)
        self._last_progress = 0.0
        #: Whether a PROGRESS of a complete step (the run has started) went out yet.
        self._run_told = False
        #: The EKF of a central-fusion tracking run (its own thread on this session), or None.
        self.fusion = None
        if plan.tracking and not plan.consensus_fusion:
            from agents.monitor.fusion import Fusion  # filterpy's EKF: only for a tracking run

            self.fusion = Fusion(session, scenario, keys, self.watchdog.post)
        #: The snapshots of a run served live (:mod:`agents.monitor.snapshot`), or None.
        self.snapshots = None
        if snapshots:
            from agents.monitor.snapshot import Snapshots

            self.snapshots = Snapshots(session, scenario, keys, self.collector, self.fusion)

    # -- callbacks (set flags, nudge; never call zenoh) ----------------------------
    def _on_alive(self, sample):
        i = wire.token_owner(sample.key_expr, self.n)
        if i == wire.MONITOR_TOKEN:
            return
        if i is None:
            self.drops["unknown_sender"] += 1  # a token of an id outside the run
            return
        if sample.kind == self._put:
            self.alive.add(i)
            if i in self.left:
                self.faults.token_back(i)  # a new process for a departed agent, or a session that reconnected
            if i not in self.faults.departed:
                self.left.discard(i)  # its token is back before it counted as departed (a session that reconnected)
        elif i not in self.done:
            self.faults.token_lost(i)
            self.left.add(i)
            self.watchdog.post()

    def _on_hello(self, sample):
        try:
            msg = wire.decode(sample.payload.to_bytes(), self.keys.run)
        except wire.Dropped:
            return
        if msg.kind == wire.HELLO and 0 <= msg.sender < self.n:
            self.hello.add(msg.sender)

    def _on_join(self, sample):
        msg = wire.decode_counted(sample.payload.to_bytes(), self.keys.run, self.drops)
        if msg is not None and msg.kind == wire.REJOINED and 0 <= msg.sender < self.n and msg.step >= 0:
            self._rejoin_news.setdefault(msg.sender, (msg.step, time.time(), max(msg.round, 0) / 1000.0))
            self.watchdog.post()

    def _take_rejoins(self):
        """Count again the departed agents whose new process rejoined (REJOINED heard)."""
        for i in list(self._rejoin_news):
            step, heard_at, took_s = self._rejoin_news.pop(i)
            if i not in self.faults.departed:  # in the DONE grace, or its new token came first: the old process is gone
                failure = self.faults.depart([i], self.collector)
                if failure:
                    raise RunFailed(failure)
            self.collector.rejoin(i, step)
            self.faults.rejoined(i, step, heard_at, took_s)
            self.left.discard(i)

    def _on_control(self, sample):
        msg = wire.decode_counted(sample.payload.to_bytes(), self.keys.run, self.drops)
        if msg is None:
            return
        if msg.kind == wire.ABORT and msg.sender == wire.LAUNCHER:
            self.interrupted = True
            self.watchdog.post()
        elif msg.kind == wire.GONE and msg.sender == wire.LAUNCHER:
            for j in {int(v) for v in msg.payload if 0 <= v < self.n} - self.left:
                self.faults.token_lost(j)  # died before it could hold a token
                self.left.add(j)
            self.watchdog.post()
        elif msg.sender not in (wire.MONITOR, wire.LAUNCHER):
            self.drops["unknown_sender"] += 1
        elif msg.sender == wire.LAUNCHER or msg.kind not in (wire.START, wire.STOP, wire.ABORT, wire.END, wire.GONE):
            self.drops["unexpected"] += 1  # not one of this monitor's own messages

    # -- phases (the start-up's: agents.monitor.startup.StartupMixin) ----------------
    def collect(self):
        """Read telemetry until every agent sent DONE (or the run fails)."""
        watchdog = self.watchdog
        self._check_flags()  # a token that went after start()'s last look
        while len(self.done) + len(self.faults.departed) < self.n:
            watchdog.waiting_key = self._wake_key
            self._handle(self._telemetry.recv())
        watchdog.waiting_key = None
        if self.range_watch is not None:
            self.follow_links(final=True)

    def follow_links(self, final=False):
        """Decide the links of the steps now known (range links); a split fails the run at its step."""
        reason = self.range_watch.follow(self.collector, final)
        if reason:
            self.collector.failed_at = self.range_watch.decided
            raise RunFailed(reason)

    def _check_launcher(self):
        """A launcher killed outright (kill -9) cannot stop the run: end it here, as interrupted."""
        if self.launcher_pid is not None and os.getppid() != self.launcher_pid:
            self.launcher_gone = True
            raise KeyboardInterrupt

    def _check_flags(self):
        self._check_launcher()
        if self._rejoin_news:
            self._take_rejoins()
        if self.interrupted:
            raise KeyboardInterrupt
        if self.fusion is not None and self.fusion.failure:
            raise RunFailed(self.fusion.failure)
        if self.left - self.done - set(self.faults.departed) and not self._silence_started and not self._in_grace:
            if self.collector.complete < 0 and self.faults.tolerant:
                if self.started:  # after START, before step 0: nobody is done yet
                    gone = sorted(self.left - set(self.faults.departed))
                    failure = self.faults.depart(gone, self.collector)
                    if failure:
                        raise RunFailed(failure)
                    self._tell_departed(gone)
                return  # before START: wait_ready decides the set of starters
            # A DONE may trail the token's removal, by more on a crowded machine. A nudge
            # handled in this wait (a GONE notice every NOTICE_PERIOD_S, another token) looks
            # at the flags again but must not start a grace of its own inside this one: that
            # wait would never end while the nudges keep coming.
            end = time.monotonic() + DONE_GRACE_S
            self._in_grace = True
            try:
                while self.left - self.done - set(self.faults.departed) and time.monotonic() < end:
                    self._poll(0.02)
            finally:
                self._in_grace = False
            gone = sorted(self.left - self.done - set(self.faults.departed))
            if gone and self.collector.complete < 0:
                raise RunFailed(f"{agent_ids(gone)} left the run before it started")
            failure = self.faults.depart(gone, self.collector) if gone else None
            if failure:
                raise RunFailed(failure)

    def _tell_departed(self, gone):
        """Publish GONE naming the agents that left after START, before step 0 was complete.

        An agent follows the tokens of its non-neighbours only from START on, so a death
        between the READY that START waited for and that subscription reaches no one but the
        neighbours and this monitor (whose token subscriber is older than every token): the
        notice makes every agent count it out of ``n_alive``. Only then: a later departure
        reaches every agent's own subscriber, and a notice of it could come after a new
        process of that agent had rejoined.
        """
        if gone:
            self._send(wire.GONE, [float(j) for j in gone])

    def _send(self, kind, payload=(), step=-1):
        self._control.put(wire.encode(kind, self.keys.run, wire.MONITOR, step, -1, 0, payload))

    def abort(self):
        """Tell every agent to end now."""
        self._send(wire.ABORT)

    def end(self):
        """Tell the agents, all done, that they may close (they wait so as not to slow the last ones)."""
        self._send(wire.END)

    def _stop_watching_hellos(self):
        if self._hello_sub is not None:
            self._hello_sub.undeclare()
            self._hello_sub = None

    def close(self):
        """Stop the fusion and the watchdog and withdraw the token."""
        self._stop_watching_hellos()
        if self._join_sub is not None:
            self._join_sub.undeclare()
        if self.fusion is not None:
            self.fusion.close()
        if self.snapshots is not None:
            self.snapshots.close()
        self.watchdog.close()
        self._token.undeclare()
