"""The monitor's snapshots of a run served live (``swarm run --foxglove``), on the key ``snapshot``.

With ``python -m agents.monitor --snapshots`` (what the launcher passes when the run has
``--foxglove``) the monitor publishes, as steps complete and at most every :data:`PERIOD_S`,
one SNAPSHOT (:mod:`agents.transport.snapshotcodec`) of the latest complete step (cut at the
step the result is cut at, when the tolerance was met): the agents' positions and the step's
figures, measured as the live view measures them (:func:`agents.view.measures.run_step_measures`),
from the collector the monitor fills anyway. The live Foxglove server (:mod:`agents.record.live`)
follows only this key. Without the flag nothing is declared or published. A range run's
snapshot is of the latest step whose links the monitor has decided, and carries them.
"""

import time

import numpy as np

from agents.transport.snapshotcodec import encode_snapshot
from agents.view.measures import run_step_measures
from scenarios.tracking_schema import tracking_spec

__all__ = ["PERIOD_S", "Snapshots"]

#: The least time between two snapshots, in s (the live view's tick, :data:`agents.view.feed.TICK_S`).
PERIOD_S = 0.2


class Snapshots:
    """Publish the SNAPSHOT of the latest complete step, at most every :data:`PERIOD_S`.

    Parameters
    ----------
    session : zenoh.Session
    scenario : scenarios.Scenario
    keys : agents.transport.wire.Keys
    collector : agents.monitor.collector.Collector
    fusion : agents.monitor.fusion.Fusion, optional
        A central-fusion tracking run's filter: the estimates the sensors used.
    """

    def __init__(self, session, scenario, keys, collector, fusion=None):
        import zenoh

        self.scenario, self.collector, self.fusion, self.run = scenario, collector, fusion, keys.run
        self.law = scenario.law()
        self.spec = tracking_spec(scenario)
        # Dropped rather than waited for: a slow server never holds the monitor up.
        self._pub = session.declare_publisher(keys.snapshot, congestion_control=zenoh.CongestionControl.DROP)
        self._bounds = {}
        self._last = -np.inf
        #: The last step sent (-1: none yet), how many were sent, and the CPU seconds spent here.
        self.sent, self.count, self.cpu_s = -1, 0, 0.0
        self._bytes, self._bytes_upto = 0, 0

    def update(self, *, force=False):
        """Send the latest complete step if it is new and :data:`PERIOD_S` has passed (or ``force``)."""
        started = time.thread_time()
        c = self.collector
        k = c.complete if c.converged_at is None else min(c.complete, c.converged_at)
        if c.links is not None:  # a range run: the latest step whose links are decided
            k = min(k, c.links.decided)
        now = time.monotonic()
        if k > self.sent and (force or now - self._last >= PERIOD_S):
            self._last = now
            self._pub.put(self.encode(k))
            self.sent, self.count = k, self.count + 1
        self.cpu_s += time.thread_time() - started

    def estimate_at(self, j):
        """Return the fusion's estimate of time step ``j``, or None (none yet, or no central fusion)."""
        estimates = [] if self.fusion is None else self.fusion.estimates
        return estimates[j] if j < len(estimates) else None

    def encode(self, k):
        """Return the SNAPSHOT bytes of complete step ``k``."""
        c, law = self.collector, self.law
        s = c.positions[k]
        G_hat = None if c.all_to_all else c.G_hat[k]
        with np.errstate(all="ignore"):  # a departed sensor's NaN, a diverging step
            err, cons = run_step_measures(self.scenario, law, self.spec, k, s, G_hat, c.alive_at(k),
                                          self.estimate_at, bounds=self._bounds)
            figures = {"optimality_error": err, "consensus_error": cons, "V_E": float(law.potential.value(s))}
        if not c.all_to_all:
            figures["bytes"] = self._bytes_at(k)
        estimate = None
        if self.spec is not None:
            j = min(k // self.spec.gradient_steps, self.spec.steps - 1)
            used = self.estimate_at(j)
            estimate = np.full(c.d, np.nan) if used is None else used
        links = None if c.links is None else c.links.edge_sets[k]
        return encode_snapshot(self.run, k, figures, s, estimate, links)

    def _bytes_at(self, k):
        """Return the bytes the agents sent by the end of step ``k`` (``timeseries.csv``'s ``bytes``)."""
        if k > self._bytes_upto:
            self._bytes += self.collector.traffic_between(self._bytes_upto, k)[1]
            self._bytes_upto = k
        return self._bytes

    def close(self):
        """Withdraw the publisher."""
        try:
            self._pub.undeclare()
        except Exception:  # noqa: BLE001 - the session may be closing
            pass

