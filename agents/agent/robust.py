"""The loop of a sensor that survives faults: estimators ``"flow"`` and ``"dac"`` over a
:class:`~agents.transport.robust_link.RobustLink`, and the ``[faults]`` events of this sensor.

The per-sensor arithmetic is exactly :func:`consensus.faults.runs.run_with_faults`'s, in
the same order, so that without faults (and with message loss alone) a processes run
reproduces that simulation:

- ``"flow"``: every round, ``flow_send`` with Metropolis weights from the degrees last
  heard, publish the running sums, gather ``A_ji``, ``flow_receive`` for the neighbours
  heard, ``x_i = flow_state(phi_i, flows)``.
- ``"dac"``: :func:`consensus.estimators.dac.first_round` then :func:`~consensus.estimators.dac.mix`, a lost
  message replaced by the last ``x_j`` that arrived (``x_i`` if none yet).

A neighbour that leaves is forgotten at once (its flow, or its term); the weights come
from the degrees in the messages. ``G_hat_i = n_alive x_i``, ``n_alive`` from the
liveliness tokens. A sensor left with no neighbour while others live fails
(the survivors' graph is disconnected).

A departed sensor's new process rejoins (:mod:`agents.transport.rejoin`): at the top of
each step the link answers JOINs and returns the rejoiners taken back at that step,
whose edges start with no flow (:func:`consensus.estimators.flow.flow_admit`); the rejoiner itself
runs from the agreed step K (:meth:`RobustSensor.run` with ``start``) at its initial
position with ``x = phi``.
"""

import sys
import time

import numpy as np

from agents.agent.exits import Isolated, ScheduledExit, check_finite
from agents.agent.sensor import Sensor
from agents.plan import faults_of
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.robust_link import GONE, LOST, pack_flow
from consensus.estimators.dac import first_round, mix, move
from consensus.estimators.flow import flow_admit, flow_receive, flow_send, flow_state, flow_weights
from consensus.network.graphs import local_weights
from consensus.problem.placement import local_term

__all__ = ["DacRounds", "FlowRounds", "RobustSensor"]


class _Rounds:
    """What both estimators share: gathering a round and forgetting neighbours that left."""

    def __init__(self, link, n_alive):
        self.link, self.n_alive = link, n_alive

    def gather(self, k, r):
        """Return ``{j: payload}`` of the neighbours heard in (k, r); forget those that left."""
        got = {}
        for j in list(self.link.neighbours):
            value = self.link.receive(j, k, r)
            if value is GONE:
                self.leave(j)
            elif value is not LOST:
                got[j] = value
        return got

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

    def _check_isolated(self, gone):
        if not self.link.neighbours and self.n_alive() > 1:
            raise Isolated(f"sensor {self.link.i}: its neighbours {gone} left the run; the survivors' "
                           "graph is disconnected")

    def forget(self, j):
        raise NotImplementedError


class FlowRounds(_Rounds):
    """Estimator "flow" of one sensor: running sums ``A_ij``, flows ``f_ij``, degrees heard."""

    def __init__(self, link, n_alive, degrees):
        super().__init__(link, n_alive)
        self.degs = {j: degrees[j] for j in link.neighbours}
        self.sent, self.flows, self._next = {}, {}, {}

    def send(self, k, r, x):
        w = flow_weights(len(self.link.neighbours), self.degs)
        self._next = flow_send(self.sent, w, x)
        self.link.send(k, r, pack_flow(self._next))

    def update(self, k, r, x, phi_new, phi_old):
        received = self.gather(k, r)
        for j in received:
            self.degs[j] = self.link.heard[j]
        self.sent = {j: a for j, a in self._next.items() if j in self.degs}
        self.flows = flow_receive(self.flows, self.sent, received)
        return flow_state(phi_new, self.flows)

    def forget(self, j):
        for table in (self.degs, self.sent, self.flows, self._next):
            table.pop(j, None)

    def admit(self, j, degree):
        """Take neighbour ``j`` in again (it rejoined): degree ``degree``, no flow on the edge yet."""
        self.degs, self.sent, self.flows = flow_admit(self.degs, self.sent, self.flows, j, degree)


class DacRounds(_Rounds):
    """Estimator "dac" of one sensor, with the last ``x_j`` standing in for a lost message."""

    def __init__(self, link, n_alive, degrees):
        super().__init__(link, n_alive)
        self.degs = {j: degrees[j] for j in link.neighbours}
        self.last = {}
        self._key, self._weights = None, None

    def send(self, k, r, x):
        self.link.send(k, r, x)

    def update(self, k, r, x, phi_new, phi_old):
        got = self.gather(k, r)
        self.last.update(got)
        self.degs.update((j, self.link.heard[j]) for j in got)
        received = {j: self.last.get(j, x) for j in self.link.neighbours}
        w_ii, w = self.weights()
        if r == 0:
            return first_round(x, w_ii, w, received, phi_new, phi_old)
        return mix(x, w_ii, w, received)

    def weights(self):
        key = tuple(sorted(self.degs.items()))
        if key != self._key:
            i = self.link.i
            self._key = key
            self._weights = local_weights(i, {i: len(self.degs), **self.degs}, self.degs)
        return self._weights

    def forget(self, j):
        self.degs.pop(j, None)
        self.last.pop(j, None)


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
        self.exit_at = next((c["step"] for c in faults["crashes"]
                             if c["agent"] == i and c["mode"] == "exit"), None)
        self.stall_at = next((s["step"] for s in faults["stalls"] if s["agent"] == i), None)
        self.timeout_s = plan.timeout_s
        kind = FlowRounds if plan.estimator == "flow" else DacRounds
        self.rounds_of = kind(link, self.n_alive, heard_degrees)

    def n_alive(self):
        """Return how many sensors are in the run, as this sensor knows it."""
        return self.n - len(self.link.departures.departed())

    def run(self, start=0, degrees=None):
        """Run every step from ``start`` on; return the last step reported.

        A rejoiner (``start`` > 0) starts there from its initial position with ``x = phi``
        and no flow; ``degrees``: its neighbours' degrees from their ADMITs.
        """
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected, not warned about
            return self._run(start, degrees or {})

    def _run(self, start, degrees):
        link, i, est = self.link, self.i, self.rounds_of
        est.sync()
        for j in sorted(degrees):
            est.admit(j, degrees[j])
        law = self.wait_for_law(start)
        s = np.array(self.s0, dtype=float)
        phi = local_term(s, law.p, law.c[i])
        x = flow_state(phi, {}) if start else phi
        link.report(start, s, self.n_alive() * x)
        k = start
        while k < self.steps and not link.agree_stop(k):
            for j, degree in link.rejoin_step(k):
                est.admit(j, degree)
            self.scheduled_fault(k)
            law, n_alive = self.wait_for_law(k, s), self.n_alive()
            est.send(k, 0, x)
            s = move(law, i, s, n_alive * x)
            check_finite(i, k + 1, s)
            phi_new = local_term(s, law.p, law.c[i])
            x = est.update(k, 0, x, phi_new, phi)
            phi = phi_new
            for r in range(1, self.rounds):
                est.send(k, r, x)
                x = est.update(k, r, x, phi, phi)
            k += 1
            G_hat = n_alive * x
            check_finite(i, k, s, G_hat.ravel())   # x is a (d, d) array here: check its d * d floats
            link.report(k, s, G_hat)
        return k

    def scheduled_fault(self, k):
        """Leave (mode "exit") or fall silent (a stall) at step ``k`` if ``[faults]`` says so."""
        if k == self.exit_at:
            self.link.flush()
            raise ScheduledExit(f"sensor {self.i}: leaving the run at step {k} (faults.crashes)")
        if k == self.stall_at:
            self.link.flush()
            self._stall(k)

    def _stall(self, k):
        """Stay alive and connected but send nothing, until ABORT (or a generous bound)."""
        print(f"swarm agent {self.i}: silent from step {k} on (faults.stalls)", file=sys.stderr, flush=True)
        end = time.monotonic() + 3.0 * self.timeout_s + 10.0
        while not self.link.aborted:
            if time.monotonic() > end:
                raise WaitTimeout(f"sensor {self.i}: stalled at step {k} and nobody ended the run")
            time.sleep(0.02)
        raise Aborted(f"sensor {self.i}: the run was aborted while it stalled")
