"""The loop of a sensor that survives faults: its estimator over a
:class:`~agents.transport.robust_link.RobustLink`, and the ``[faults]`` events of this sensor.

The loop is :class:`agents.agent.sensor.Sensor`'s; what differs is the network side,
:class:`HeardRounds`, which does what :mod:`consensus.estimators.swarm` does with
``robust=True``, for this sensor: Metropolis weights from the degrees last heard (in the
messages' headers), a lost message handed to the estimator as None, a neighbour that
leaves forgotten at once (its block, its flow, its term: ``node.forget``), and a payload of
one block per neighbour (``{j: A_ij}``, sent as a flow payload by the link,
:class:`agents.transport.flowcodec.FlowCodec`) for an estimator that sends one. ``G_hat_i = n_alive x_i``, ``n_alive`` from the liveliness
tokens. A lost message is None to the node, or
:data:`~consensus.estimators.base.MISSED` for one that tells it from a skip.
A sensor left with no neighbour while others live fails (the survivors' graph
is disconnected). So without faults, and with message loss alone, a processes run
reproduces the reference engine's bits.

A departed sensor's new process rejoins (:mod:`agents.transport.rejoin`): at the top of
each step the link answers JOINs and returns the rejoiners taken back at that step, whose
edges start afresh (``node.admit``); the rejoiner itself runs from the agreed step K
(:meth:`RobustSensor.run` with ``start``) at its initial position with a fresh node.

A sensor due for a scheduled kill (``faults.crashes`` mode ``"kill"``) stops at the top of its
step, sends its telemetry and waits, still and silent, for the launcher's SIGKILL
(:class:`agents.engines.killer.Killer`), so the kill lands at that step however loaded the
machine; with no launcher to send it (an agent started by hand) it sends SIGKILL to itself
after :data:`KILL_WAIT` x ``network.timeout_s``.
"""

import os
import signal
import sys
import time

import numpy as np

from agents.agent.exits import Isolated, ScheduledExit
from agents.agent.sensor import Sensor
from agents.plan import faults_of
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.robust_link import GONE, LOST
from consensus.estimators.base import MISSED, Hood
from consensus.network.compress import Packed

__all__ = ["KILL_WAIT", "HeardRounds", "RobustSensor"]

#: A sensor due for a scheduled kill waits this fraction of ``network.timeout_s`` for the
#: launcher's SIGKILL before it sends it itself: well inside the neighbours' wait for its
#: next round message (``timeout_s``), so they see a departure, never a silence.
KILL_WAIT = 0.5


class HeardRounds:
    """The network side of one sensor under faults: weights from the degrees heard, losses, departures."""

    def __init__(self, link, n_alive, degrees, per_neighbour, skips=False, missed=None):
        self.link, self.n_alive, self.per_neighbour = link, n_alive, per_neighbour
        #: What a lost message is handed to the node as (None, or MISSED for one that hears losses).
        self.missed = missed
        link.header_only = skips  # a None payload goes out as a skip, comes back as None
        self.degs = {j: degrees[j] for j in link.neighbours}
        self.node, self._hood = None, None

    def hood(self):
        """Return the :class:`~consensus.estimators.base.Hood` of the degrees heard so far."""
        if self._hood is None:
            self._hood = Hood.heard(self.link.i, self.degs)
        return self._hood

    def send(self, k, r, payload):
        if payload is None:
            self.link.skip(k, r)
            return
        self.link.send(k, r, payload)  # {j: A_ij} for an estimator with one block per neighbour

    def gather(self, k, r):
        """Return the payloads of (k, r), aligned with the hood's ids after it (None: lost)."""
        got, link = {}, self.link
        for j in list(link.neighbours):
            value = link.receive(j, k, r)
            if value is GONE:
                self.leave(j)
            elif value is LOST:
                got[j] = self.missed
            else:
                got[j] = (list(value) if type(value) is tuple else value.ravel().tolist()
                          if isinstance(value, np.ndarray) else value if isinstance(value, Packed) else list(value))
                if self.degs.get(j) != link.heard[j]:
                    self.degs[j], self._hood = link.heard[j], None
        return [got.get(j) or None for j in self.hood().ids]  # a header alone: None

    def sync(self):
        """Forget the neighbours the link no longer has (the run started without them)."""
        for j in [j for j in self.degs if j not in self.link.neighbours]:
            self.forget(j)
        self._check_isolated(sorted(self.degs))

    def leave(self, j):
        gone = list(self.link.neighbours)
        self.link.remove_neighbour(j)
        self.forget(j)
        self._check_isolated(gone)

    def forget(self, j):
        self.degs.pop(j, None)
        self._hood = None
        if self.node is not None:
            self.node.forget(j)

    def admit(self, j, degree):
        """Take neighbour ``j`` in again (it rejoined): degree ``degree``, its edge afresh."""
        self.degs[j], self._hood = int(degree), None
        self.node.admit(j)

    def _check_isolated(self, gone):
        if not self.link.neighbours and self.n_alive() > 1:
            raise Isolated(f"sensor {self.link.i}: its neighbours {gone} left the run; the survivors' "
                           "graph is disconnected")


class RobustSensor(Sensor):
    """A :class:`~agents.agent.sensor.Sensor` over a RobustLink that survives faults.

    Parameters
    ----------
    scenario, plan, i, link, heard_degrees
        As for :class:`~agents.agent.sensor.Sensor`; ``link`` is a RobustLink.
    """

    def __init__(self, scenario, plan, i, link, heard_degrees):
        super().__init__(scenario, plan, i, link, heard_degrees)
        faults = faults_of(scenario)
        self.exit_at, self.kill_at = (next((c["step"] for c in faults["crashes"]
                                            if c["agent"] == i and c["mode"] == mode), None)
                                      for mode in ("exit", "kill"))
        self.stall_at = next((s["step"] for s in faults["stalls"] if s["agent"] == i), None)
        self.timeout_s = plan.timeout_s
        self._admitted = {}
        if plan.survives_departures:
            est = self.estimator
            self.io = HeardRounds(link, self.n_alive, heard_degrees, est.per_neighbour, est.skips_rounds,
                                  MISSED if est.hears_losses else None)

    def n_alive(self):
        """Return how many sensors are in the run, as this sensor knows it."""
        return self.n - len(self.link.departures.departed())

    def run(self, start=0, degrees=None):
        """Run every step from ``start`` on; return the last step reported.

        A rejoiner (``start`` > 0) starts there from its initial position with a fresh
        node; ``degrees``: its neighbours' degrees from their ADMITs.
        """
        self._admitted = degrees or {}
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
            return self.run_estimator(start)

    def start_node(self, phi):
        node = super().start_node(phi)
        if not isinstance(self.io, HeardRounds):  # a fixed graph (a consensus-tracking run without faults)
            return node
        self.io.node = node
        self.io.sync()
        for j in sorted(self._admitted):
            self.io.admit(j, self._admitted[j])
        return node

    def top_of_step(self, k):
        for j, degree in self.link.rejoin_step(k):
            self.io.admit(j, degree)
        self.scheduled_fault(k)

    def scheduled_fault(self, k):
        """Leave (mode "exit"), wait for SIGKILL (mode "kill") or fall silent (a stall) at step
        ``k`` if ``[faults]`` says so."""
        if k == self.exit_at:
            self.link.flush()
            raise ScheduledExit(f"sensor {self.i}: leaving the run at step {k} (faults.crashes)")
        if k == self.kill_at:
            self.link.flush()
            self._await_kill(k)
        if k == self.stall_at:
            self.link.flush()
            self._stall(k)

    def _await_kill(self, k, kill=os.kill):
        """Send nothing until SIGKILL ends this process; raise Aborted on ABORT; after
        :data:`KILL_WAIT` x ``timeout_s`` with neither, ``kill`` this process itself."""
        wait_s = KILL_WAIT * self.timeout_s
        if _aborted_within(self.link, wait_s, 0.005):
            raise Aborted(f"sensor {self.i}: the run was aborted while it waited for its kill at step {k}")
        print(f"swarm agent {self.i}: no SIGKILL came within {wait_s:g} s of step {k} (faults.crashes); "
              "it sends it itself", file=sys.stderr, flush=True)
        kill(os.getpid(), signal.SIGKILL)

    def _stall(self, k):
        """Stay alive and connected but send nothing, until ABORT (or a generous bound)."""
        print(f"swarm agent {self.i}: silent from step {k} on (faults.stalls)", file=sys.stderr, flush=True)
        if not _aborted_within(self.link, 3.0 * self.timeout_s + 10.0, 0.02):
            raise WaitTimeout(f"sensor {self.i}: stalled at step {k} and nobody ended the run")
        raise Aborted(f"sensor {self.i}: the run was aborted while it stalled")


def _aborted_within(link, wait_s, period_s):
    """Send nothing, looking every ``period_s`` for the monitor's ABORT, for at most ``wait_s``;
    return whether it came."""
    end = time.monotonic() + wait_s
    while not link.aborted and time.monotonic() < end:
        time.sleep(period_s)
    return link.aborted
