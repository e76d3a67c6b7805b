"""The loop of a sensor whose links follow the positions (``network.links = "range"``).

:class:`RangeSensor` is the :class:`~agents.agent.robust.RobustSensor` loop (Metropolis
weights from the degrees heard, ``node.forget`` and ``node.admit``) with the range rule of
:mod:`consensus.network.range_links` at the top of every step k >= 1, as the reference
engine applies it:

1. the sensors that left the run: those whose ``faults.crashes`` entry (mode ``"exit"``)
   says they leave at step k or before (every sensor knows the schedule, so all decide
   alike), and any other whose liveliness token went (a kill);
2. ``s^k`` of every sensor still in the run (:meth:`agents.transport.range_link.RangeLink.positions_at`:
   from the round messages' position tails and the POSITION messages);
3. ``E_k = range_pairs(s^k, radius, h, up=E_{k-1})`` without the departed, every sensor
   computing the whole of it from the same numbers (so it knows the degree of each new
   neighbour in ``E_k``);
4. the changes of its own links: a link that went down is forgotten (``node.forget``, the
   subscription undeclared), one that came up is shaken hands with
   (:meth:`~agents.transport.range_link.RangeLink.link_up`) and admitted with the new
   neighbour's degree in ``E_k`` (``node.admit``).

Round 0 of every step goes out after the move (:attr:`~agents.agent.sensor.Sensor.moves_first`:
the same payload, as the move does not change the state it sends), so every round message
of step k carries ``s^{k+1}``; right after its move the sensor also publishes ``s^{k+1}``.
A split of the live sensors' graph is the monitor's verdict (it recomputes every step's
links from the positions reported, :class:`consensus.network.range_links.RangeLinks`).
"""

from collections import Counter

import numpy as np

from agents.agent.robust import RobustSensor
from agents.plan import faults_of
from consensus.network.range_links import range_pairs

__all__ = ["RangeSensor"]


class RangeSensor(RobustSensor):
    """A :class:`~agents.agent.robust.RobustSensor` whose neighbours are the range links of each step.

    Parameters
    ----------
    scenario, plan, i, link, heard_degrees
        As for :class:`~agents.agent.sensor.Sensor`; ``link`` is a
        :class:`~agents.transport.range_link.RangeLink`.
    """

    moves_first = True

    def __init__(self, scenario, plan, i, link, heard_degrees):
        super().__init__(scenario, plan, i, link, heard_degrees)
        self.radius, self.hysteresis = plan.range_links
        #: Sensor -> the step it leaves at (``faults.crashes`` of mode "exit").
        self.leaves_at = {c["agent"]: c["step"] for c in faults_of(scenario)["crashes"] if c["mode"] == "exit"}
        #: The last position known of every sensor (s^k at the top of step k).
        self.positions = [tuple(float(v) for v in row) for row in scenario.positions]
        #: The sensors out of the run (as of the top of the current step).
        self.out = set()
        #: The links of the current step, ``(a, b)`` with ``a < b``.
        self.pairs = np.asarray(plan.edges(), dtype=np.int64).reshape(-1, 2)

    def n_alive(self):
        """Return how many sensors are in the run as of the top of this step (the same in every sensor)."""
        return self.n - len(self.out)

    def after_move(self, k, s):
        self.positions[self.i] = tuple(s)
        self.link.publish_position(k + 1, s)

    def top_of_step(self, k):
        self.scheduled_fault(k)
        if k == 0:
            return
        link = self.link
        self.out |= {j for j, at in self.leaves_at.items() if at <= k}
        self.out |= {j for j in link.departures.departed() if j not in self.leaves_at}
        live = [j for j in range(self.n) if j != self.i and j not in self.out]
        got = link.positions_at(k, live, self._left)
        self.out |= {j for j in live if j not in got}
        for j, s in got.items():
            self.positions[j] = s
        self.relink(k)

    def _left(self, j):
        departures = self.link.departures
        return departures.gone(j) and departures.settle(j)

    def relink(self, k):
        """Apply the range rule at the top of step ``k``: forget the links that went down, bring up the new ones."""
        out, i = self.out, self.i
        new = range_pairs(self.positions, self.radius, self.hysteresis, up=self.pairs)
        if out:
            keep = [a not in out and b not in out for a, b in new.tolist()]
            new = new[np.asarray(keep, dtype=bool)]
        self.pairs = new
        degree = Counter(new.ravel().tolist())
        mine = {b if a == i else a for a, b in new.tolist() if i in (a, b)}
        old = set(self.link.neighbours)
        for j in sorted(old - mine):
            self.link.remove_neighbour(j)
            self.io.forget(j)
        added = {j: degree[j] for j in sorted(mine - old)}
        if added:
            self.link.link_up(k, added)
            for j in sorted(added):
                self.io.admit(j, added[j])
