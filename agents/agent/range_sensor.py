"""The loop of a sensor whose links follow the positions (``network.links = "range"``).

:class:`RangeSensor` is the :class:`~agents.agent.robust.RobustSensor` loop (Metropolis
weights from the degrees heard, ``node.forget`` and ``node.admit``) with the range rule of
:mod:`consensus.network.range_links` at the top of every step k >= 1, as the reference
engine applies it:

1. the sensors that left the run: those whose ``faults.crashes`` entry (mode ``"exit"``)
   says they leave at step k or before (every sensor knows the schedule, so all decide
   alike), and any other whose liveliness token went (a kill);
2. ``s^k`` of its **watch set** (:meth:`agents.transport.positions.Positions.wait`): its
   neighbours (from their round messages' position tails) and the sensors it heard at step
   k - 1 within :data:`WATCH_SIDES` cell sides (from the POSITION messages of the cells it
   follows, :mod:`agents.transport.positions`);
3. each of its links decided from the two ends' ``s^k`` and the link's past
   (:func:`consensus.network.range_links.link_up` on :func:`~consensus.network.range_links.pair_d2`),
   as the other end and the reference engine decide it;
4. the changes: a link that went down is forgotten (``node.forget``, the subscription
   undeclared), one that came up is shaken hands with
   (:meth:`~agents.transport.range_link.RangeLink.link_up`) and admitted with the new
   neighbour's degree in the links of step k, from its hellos (``node.admit``).

A sensor heard within ``radius + hysteresis`` that was not waited for, or a watched one
whose position does not come, ends the run loudly (:class:`~agents.agent.exits.Unheard`,
reported to the monitor as UNHEARD): the two ends could not decide that link alike.
The spacing filter (``control.safety_distance``, ``keep_connected``:
:mod:`consensus.problem.spacing`) is applied right after the move, from the neighbours'
positions at the start of the step.

Round 0 of every step goes out after the move (:attr:`~agents.agent.sensor.Sensor.moves_first`:
the same payload, as the move does not change the state it sends), so every round message
of step k carries ``s^{k+1}``; right after its move the sensor also publishes ``s^{k+1}``.
A split of the live sensors' graph is the monitor's verdict (it recomputes every step's
links from the positions reported, :mod:`agents.monitor.range_watch`).
"""

from agents.agent.exits import Unheard
from agents.agent.robust import RobustSensor
from agents.plan import faults_of
from agents.transport.positions import PositionTimeout
from consensus.network.range_links import link_up as rule, pair_d2, thresholds
from scenarios.spacing_schema import spacing_of

__all__ = ["KEEP_STEPS", "RangeSensor", "WATCH_SIDES"]

#: A sensor last heard within this many cell sides (``radius + hysteresis``) of this one is
#: waited for at the top of each step.
WATCH_SIDES = 1.5
#: Steps of its own positions (and of the sensors it decided its links with) a sensor keeps:
#: a position that arrives later than the step it is of is checked against them.
KEEP_STEPS = 64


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
        radius, hysteresis = plan.range_links
        self.r2, self.R2 = thresholds(radius, hysteresis)
        self.watch2 = (WATCH_SIDES * (radius + hysteresis)) ** 2
        #: Sensor -> the step it leaves at (``faults.crashes`` of mode "exit").
        self.leaves_at = {c["agent"]: c["step"] for c in faults_of(scenario)["crashes"] if c["mode"] == "exit"}
        #: The latest position heard of every other sensor, ``(step, s)`` (the scenario's at the start).
        self.known = {j: (0, tuple(float(v) for v in row)) for j, row in enumerate(scenario.positions) if j != i}
        #: This sensor's position at each recent step; the sensors it decided each recent step's links with.
        self.own, self.decided = {0: tuple(float(v) for v in self.s0)}, {}
        #: The sensors out of the run (as of the top of the current step).
        self.out = set()
        link.positions.on_heard = self._heard
        #: The positions of this sensor's neighbours at the start of the step (the spacing filter's).
        self.starts = {j: self.known[j][1] for j in link.neighbours}
        self.spacing = spacing_of(scenario)

    def n_alive(self):
        """Return how many sensors are in the run as of the top of this step (the same in every sensor)."""
        return self.n - len(self.out)

    def after_move(self, k, s):
        if self.spacing is not None:  # from the positions its links' ends had at the start of the step
            s = self.spacing.apply(self.i, self.own[k], s, [self.starts[j] for j in sorted(self.link.neighbours)])
        self.own[k + 1] = tuple(s)
        self.link.publish_position(k + 1, s)
        return s

    def _heard(self, j, step, s):
        """A position of ``j`` was filed: keep the latest; one of a step already decided must not be near."""
        if step >= self.known.get(j, (-1, None))[0]:
            self.known[j] = (step, s)
        decided = self.decided.get(step)
        if decided is not None and j not in decided and j not in self.out and pair_d2(self.own[step], s) <= self.R2:
            self._unheard(j, step)

    def _unheard(self, j, step):
        raise Unheard(f"sensor {self.i}: sensor {j} came within radius + hysteresis at step {step} before this "
                      "sensor heard it (it moved more than (radius + hysteresis) / 2 in one step, or a cell was "
                      "followed too late): the links of that step cannot be decided alike by both", j, step, 0)

    def top_of_step(self, k):
        self.scheduled_fault(k)
        if k == 0:
            return
        link, here = self.link, self.own[k]
        self.out |= {j for j, at in self.leaves_at.items() if at <= k}
        self.out |= {j for j in link.departures.departed() if j not in self.leaves_at}
        link.positions.drain()
        # Near as last heard, at the last step or this one: one not heard since was outside the cells this
        # sensor follows (its last position heard is stale), so farther than it can come in a step.
        watch = set(link.neighbours) | {j for j, (at, s) in self.known.items()
                                        if at >= k - 1 and pair_d2(here, s) <= self.watch2}
        watch = sorted(watch - self.out)
        try:
            got = link.positions.wait(k, watch, self._left, link)
        except PositionTimeout as exc:
            raise Unheard(str(exc), exc.sensor, exc.step, 1) from None
        self.out |= {j for j in watch if j not in got}
        heard = {j: s for j, s in link.positions.heard.get(k, {}).items() if j not in self.out}
        for j in sorted(set(heard) - set(watch)):
            if pair_d2(here, heard[j]) <= self.R2:
                self._unheard(j, k)
        self.decided[k] = set(heard)
        self.starts = heard
        self.relink(k, here, heard)
        for old in [old for old in self.own if old < k - KEEP_STEPS]:
            self.own.pop(old)
            self.decided.pop(old, None)
        link.positions.forget_before(k)

    def _left(self, j):
        departures = self.link.departures
        return departures.gone(j) and departures.settle(j)

    def relink(self, k, here, heard):
        """Apply the range rule at the top of step ``k`` from this sensor's ``s^k`` and those ``heard``.

        Each link of this sensor is decided from its two ends' positions and its own past
        (:func:`consensus.network.range_links.link_up`), as the other end decides it: the links
        that went down are forgotten, the new ones shaken hands with and admitted with the
        new neighbour's degree in this step's links (carried in its hellos).
        """
        old = set(self.link.neighbours)
        mine = {j for j, s in heard.items() if rule(pair_d2(here, s), j in old, self.r2, self.R2)}
        for j in sorted(old - mine):
            self.link.remove_neighbour(j)
            self.io.forget(j)
        added = sorted(mine - old)
        if added:
            degrees = self.link.link_up(k, added, len(mine))
            for j in added:
                self.io.admit(j, degrees[j])
