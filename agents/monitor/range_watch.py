"""The monitor's record of the links of a range run (``network.links = "range"``), step by step.

The monitor recomputes every step's links from the positions the agents report, with
the rule every agent applies (:class:`consensus.network.range_links.RangeLinks`): the
links of step k are decided by ``s^k`` (the telemetry row of step k) and those of step
k - 1, without the sensors out of the run at step k. A sensor that left after
reporting step L (``Collector.gone_after``) took part in the steps up to L - 1, so the
links of step k are decided once step k + 1 is complete (every sensor then either
reported it or is known to have left), or at the end of the run. That record is exact
by construction: the same floats and the same rule as the agents and the reference engine.

It gives the summary's counts (``edge_changes``, ``edges_min``, ``edges_max``), the
number of links of each step (the ``edges`` column) and the up intervals of every link
(``edge_pairs``, ``edge_steps``); a split of the live sensors' graph at step k fails the
run with :func:`consensus.network.range_links.split_reason`, the result keeping steps 0..k.
"""

import numpy as np

from consensus.network.range_links import range_pairs, split_components, split_reason

__all__ = ["RangeWatch"]


class RangeWatch:
    """The links of every step of a range run, as the monitor recomputes them.

    Parameters
    ----------
    scenario : scenarios.Scenario
    plan : agents.plan.RunPlan
        A plan with :attr:`~agents.plan.RunPlan.range_links`.
    """

    def __init__(self, scenario, plan):
        self.n, self.steps = plan.n, plan.steps
        self.radius, self.hysteresis = plan.range_links
        self.keep_connected = bool(scenario.resolved["network"].get("keep_connected", True))
        #: The links of the last step decided, and that step (-1: none yet).
        self.pairs, self.decided = None, -1
        #: |E_k| of every step decided.
        self.edges = []
        self.changes = 0
        #: Link (a, b) -> the step it came up at, while it is up; the intervals of the links gone.
        self._up, self._intervals = {}, []

    def follow(self, collector, final=False):
        """Decide the links of every step the collector allows; return the split reason, or None.

        ``final``: the run has ended (every remaining step with a position is decided).
        """
        last = collector.complete if final else collector.complete - 1
        last = min(last, self.steps - 1)
        while self.decided < last:
            k = self.decided + 1
            reason = self._decide(k, collector)
            if reason is not None:
                return reason
        return None

    def _decide(self, k, collector):
        s = collector.positions[k]
        gone = collector.gone_after
        live = [j for j in range(self.n) if gone.get(j, k + 1) >= k + 1]
        s = np.where(np.isfinite(s), s, 0.0)  # the departed that never reported: no links anyway
        new = range_pairs(s, self.radius, self.hysteresis, up=self.pairs)
        alive = np.zeros(self.n, dtype=bool)
        alive[live] = True
        new = new[alive[new[:, 0]] & alive[new[:, 1]]] if len(new) else new
        old = set() if self.pairs is None else {tuple(p) for p in self.pairs.tolist()}
        now = {tuple(p) for p in new.tolist()}
        if self.pairs is not None:
            self.changes += len(old ^ now)
        for pair in sorted(old - now):
            self._intervals.append((pair, self._up.pop(pair), k - 1))
        for pair in sorted(now - old):
            self._up[pair] = k
        self.pairs, self.decided = new, k
        self.edges.append(len(new))
        parts = split_components(new, self.n, live) if live else None
        if parts is not None:
            return split_reason(k, parts)
        return None

    @property
    def edges_min(self):
        """Return the fewest links of any step decided (None before step 0 is)."""
        return min(self.edges) if self.edges else None

    @property
    def edges_max(self):
        """Return the most links of any step decided (None before step 0 is)."""
        return max(self.edges) if self.edges else None

    def intervals(self):
        """Return ``(edge_pairs, edge_steps)``: every link's up intervals ``[first, last]`` step, sorted."""
        rows = list(self._intervals) + [(pair, first, self.decided) for pair, first in self._up.items()]
        rows.sort()
        pairs = np.array([p for p, _, _ in rows], dtype=np.int64).reshape(-1, 2)
        steps = np.array([[a, b] for _, a, b in rows], dtype=np.int64).reshape(-1, 2)
        return pairs, steps
