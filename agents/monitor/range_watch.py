"""The monitor's record of the links of a range run (``network.links = "range"``), step by step.

The monitor recomputes every step's links from the positions the agents report, with
the rule every agent applies (:func:`consensus.network.range_links.range_pairs`): the
links ``E_k`` of step k are decided by ``s^k`` (the telemetry rows of step k) and
``E_{k-1}``, without the sensors out of the run at step k. A sensor that left after
reporting step L (``Collector.gone_after``) took part in the steps up to L - 1, so the
links of step k are decided once step k + 1 is complete (every sensor then either
reported it or is known to have left), or at the end of the run. The record is exact by
construction: the same floats and the same rule as the agents and the reference engine
(:class:`consensus.estimators.range_rounds.RangeRounds`).

It gives the history's :class:`~consensus.network.link_record.LinkRecord` (the summary's
``edge_changes``, ``edges_min``, ``edges_max``, the ``edges`` column, ``edge_pairs`` and
``edge_steps``); a split of the live sensors' graph at step k fails the run with
:func:`consensus.network.range_links.split_reason`, the result keeping steps 0..k.
"""

import numpy as np

from consensus.network.link_record import with_links
from consensus.network.range_links import range_pairs, split_components, split_reason

__all__ = ["RangeWatch"]


class RangeWatch:
    """The links of every step of a range run, as the monitor recomputes them.

    Parameters
    ----------
    plan : agents.plan.RunPlan
        A plan with :attr:`~agents.plan.RunPlan.range_links`; ``E_0`` is its graph.
    """

    def __init__(self, plan):
        self.n, self.steps = plan.n, plan.steps
        self.radius, self.hysteresis = plan.range_links
        #: ``edge_sets[k]``: the links of step k, (e, 2) int arrays, i < j, sorted.
        self.edge_sets = [np.asarray(plan.edges(), dtype=np.int64).reshape(-1, 2)]
        self.split = ""

    @property
    def decided(self):
        """Return the last step whose links are decided."""
        return len(self.edge_sets) - 1

    def follow(self, collector, final=False):
        """Decide the links of every step the collector allows; return the split reason, or "".

        ``final``: the run has ended (every remaining step with a position is decided).
        """
        last = min(collector.complete if final else collector.complete - 1, self.steps - 1)
        if collector.converged_at is not None:
            last = min(last, collector.converged_at - 1)
        while self.decided < last and not self.split:
            self._decide(collector, check=True)
        return self.split

    def _decide(self, collector, check):
        k = self.decided + 1
        new, alive = self._rule(k, collector, self.edge_sets[-1])
        self.edge_sets.append(new)
        if check and alive.any():
            parts = split_components(new, self.n, alive=np.flatnonzero(alive))
            self.split = "" if parts is None else split_reason(k, parts)

    def _rule(self, k, collector, up):
        """Return the links of step ``k`` after those ``up`` of step k - 1, and who is in the run."""
        gone = collector.gone_after
        alive = np.array([gone.get(j, k + 1) >= k + 1 for j in range(self.n)])
        s = np.where(np.isfinite(collector.positions[k]), collector.positions[k], 0.0)
        new = range_pairs(s, self.radius, self.hysteresis, up=up)
        return new[alive[new[:, 0]] & alive[new[:, 1]]], alive

    def attach(self, collector, history):
        """Return ``history`` with the links of each of its records (:func:`consensus.network.link_record.with_links`).

        The records not decided yet (the final placement, which no step ran over, or the
        steps of a results folder written while the run goes on) take the same rule from
        the positions as they are, never a failure, and are not kept: the steps the run
        decides later are decided then, with the split check, as the reference engine does.
        """
        records = len(history.objective)
        sets = list(self.edge_sets[:records])
        while len(sets) < records:
            sets.append(self._rule(len(sets), collector, sets[-1])[0])
        split = self.split if records == len(self.edge_sets) else ""
        return with_links(history, sets, split)
