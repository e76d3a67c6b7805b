"""The monitor's record of a run: every agent's telemetry, step by step.

A TELEMETRY message of agent i holds consecutive steps ``step .. step + round - 1``; each
row of its payload is ``s_i`` (d floats), ``G_hat_i`` (d * d), in a consensus-fusion
tracking run the agent's own estimate ``x_i`` (d) and ``P_i`` (d * d), the agent's drop
counts (one per :data:`agents.transport.wire.DROP_REASONS`) and the round messages it has
sent and their bytes (:data:`agents.transport.wire.TRAFFIC`) by the end of that step.

An agent that left the run (:meth:`Collector.depart`) counts up to its last report;
the history of a run that survives departures is a
:class:`~consensus.faults.runs.FaultHistory` over the sensors alive at each step, the
departed ones standing where they last reported. An agent that rejoined
(:meth:`Collector.rejoin`) counts again from its rejoin step: its absence is an interval.
"""

import numpy as np

from agents.transport.wire import DROP_REASONS, TRAFFIC
from consensus.faults.runs import fault_history, survivor_measures
from consensus.problem.law import converged, history_from_positions

__all__ = ["Collector"]


class Collector:
    """Positions and estimates of every agent at every step, and which steps are complete.

    Parameters
    ----------
    scenario : scenarios.Scenario
    plan : agents.plan.RunPlan
    """

    def __init__(self, scenario, plan):
        n, d = plan.n, plan.dim
        self.n, self.d = n, d
        self.steps = plan.steps
        self.law = scenario.law()
        # A tracking run has no tolerance: it runs every time step.
        self.tolerance = 0.0 if plan.tracking else scenario["control"]["tolerance"]
        self.all_to_all = scenario.all_to_all
        self.s0 = scenario.positions
        #: Where the drop counts start in a row (after s_i, G_hat_i and any estimate).
        self._drops_at = d + d * d + plan.telemetry_extra
        self._traffic_at = self._drops_at + len(DROP_REASONS)
        self._width = self._traffic_at + len(TRAFFIC)
        self.rows = np.full((self.steps + 1, n, self._width), np.nan)
        self.seen = np.zeros((self.steps + 1, n), dtype=bool)
        self.count = np.zeros(self.steps + 1, dtype=int)
        #: How many agents each step waits for (fewer after departures).
        self.needed = np.full(self.steps + 1, n, dtype=int)
        #: Agent that left -> its last reported step.
        self.gone_after = {}
        #: ``(agent, last step before it left, the step it rejoined at)`` of every absence that ended.
        self.absences = []
        self.survivors_only = plan.survives_departures
        #: The last step every agent has reported (-1: not even step 0).
        self.complete = -1
        #: The first complete step whose placement is within tolerance (None: none yet).
        self.converged_at = None
        #: ``(step, what)`` of the first step an agent reported as not finite (None: none).
        self.diverged = None
        #: The step at which the run failed on its own terms (a range graph that split): the
        #: result keeps the steps up to it. None: the run did not.
        self.failed_at = None
        #: The links of a range run (:class:`agents.monitor.range_watch.RangeWatch`), or None.
        self.links = None

    @property
    def positions(self):
        """Return every reported position, shape (steps + 1, n, d) (NaN where not yet)."""
        return self.rows[:, :, :self.d]

    @property
    def G_hat(self):
        """Return every reported estimate, shape (steps + 1, n, d, d)."""
        d = self.d
        return self.rows[:, :, d:d + d * d].reshape(self.steps + 1, self.n, d, d)

    @property
    def estimates(self):
        """Return every reported own estimate ``x_i`` (consensus fusion), shape (steps + 1, n, d)."""
        d = self.d
        return self.rows[:, :, d + d * d:2 * d + d * d]

    @property
    def covariances(self):
        """Return every reported own covariance ``P_i`` (consensus fusion), shape (steps + 1, n, d, d)."""
        d = self.d
        return self.rows[:, :, 2 * d + d * d:2 * d + 2 * d * d].reshape(self.steps + 1, self.n, d, d)

    @property
    def steering(self):
        """Return every reported steering position (consensus fusion with a velocity state), shape
        (steps + 1, n, d), or None when the rows do not carry it."""
        d, start = self.d, 2 * self.d + 2 * self.d * self.d
        if self._drops_at < start + d:
            return None
        return self.rows[:, :, start:start + d]

    def add(self, msg):
        """Store one TELEMETRY message (a batch of steps); return None, or why it was dropped.

        The rows before the first one that is not finite are kept; that row's step is
        recorded in :attr:`diverged` (the rest of the batch is dropped).
        """
        first, count, i = msg.step, msg.round, msg.sender
        if count < 1 or len(msg.payload) != count * self._width:
            return "wrong_shape"
        batch = msg.payload.reshape(count, self._width)
        finite = np.isfinite(batch).all(axis=1)
        keep = count if finite.all() else int(np.argmin(finite))
        fresh = self._fresh(first, max(keep, 1), i)
        if keep < count and fresh:
            self.note_diverged(first + keep, "the positions stopped being finite")
        if keep == 0:
            return "non_finite"
        if not fresh:
            return "stale"
        count = keep
        self.rows[first:first + count, i] = batch[:count]
        self.seen[first:first + count, i] = True
        self.count[first:first + count] += 1
        return None

    def _fresh(self, first, count, i):
        """Return True when steps ``first .. first + count - 1`` of agent ``i`` are new and in range."""
        if first < 0 or first + count > self.steps + 1 or self.seen[first:first + count, i].any():
            return False
        last = first + count - 1
        if any(a == i and first < back and last > gone for a, gone, back in self.absences):
            return False  # the steps it was away
        return not (i in self.gone_after and last > self.gone_after[i])

    def note_diverged(self, step, what):
        """Record that ``step`` of some agent is not finite (the earliest such step is kept)."""
        if self.diverged is None or step < self.diverged[0]:
            self.diverged = (int(step), what)

    def update(self):
        """Advance :attr:`complete`; return it if it moved, else None."""
        before = self.complete
        while self.complete < self.steps and self.count[self.complete + 1] >= self.needed[self.complete + 1]:
            self.complete += 1
            if self.tolerance > 0 and self.converged_at is None and self._converged(self.complete):
                self.converged_at = self.complete
        return self.complete if self.complete != before else None

    def _converged(self, k):
        if not self.gone_after and not self.absences:
            return converged(self.law, self.positions[k], self.tolerance)
        _, err, v_e, _ = survivor_measures(self.law, self.positions[k], self.alive_mask(k + 1)[k])
        return err < self.tolerance and v_e < self.tolerance

    def depart(self, i):
        """Count agent ``i`` no more after its last report; return that step (-1: none)."""
        reported = np.flatnonzero(self.seen[:, i])
        last = int(reported[-1]) if reported.size else -1
        self.gone_after[i] = last
        self.needed[last + 1:] -= 1
        return last

    def rejoin(self, i, step):
        """Count departed agent ``i`` again from ``step`` on (its new process rejoined the run)."""
        gone = self.gone_after.pop(i)
        self.absences.append((i, gone, int(step)))
        self.needed[step:] += 1

    def alive_mask(self, length):
        """Return which agents were in the run at each of the first ``length`` steps."""
        alive = np.ones((length, self.n), dtype=bool)
        for i, last, back in self.absences:
            alive[last + 1:back, i] = False
        for i, last in self.gone_after.items():
            alive[last + 1:, i] = False
        return alive

    def alive_at(self, k):
        """Return which agents were in the run at step ``k`` (row k of :meth:`alive_mask`)."""
        alive = np.ones(self.n, dtype=bool)
        for i, last, back in self.absences:
            alive[i] &= not last < k < back
        for i, last in self.gone_after.items():
            alive[i] &= not k > last
        return alive

    @property
    def complete_steps(self):
        """Return the number of steps the result keeps (cut at the converged step)."""
        if self.converged_at is not None:
            return self.converged_at
        if self.failed_at is not None:
            return min(self.failed_at, max(self.complete, 0))
        return max(self.complete, 0)

    def history(self):
        """Return the swarm's :class:`~consensus.problem.law.History` of the complete steps.

        Its ``diverged_at`` is the first step an agent reported as not finite.
        """
        if self.complete < 0:
            history = history_from_positions(self.law, self.s0[None, :, :])
        else:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's last steps
                history = self._history()
        if self.diverged is not None:
            history.diverged_at, history.diverged_what = self.diverged
        if not self.all_to_all:
            history.messages_sent, history.bytes_sent = self.traffic(len(history.objective))
        return history if self.links is None else self.links.attach(self, history)

    def _history(self):
        last = self.complete_steps
        G_hat = None if self.all_to_all else self.G_hat[:last + 1].copy()
        positions = self.positions[:last + 1].copy()
        if not self.survivors_only:
            return history_from_positions(self.law, positions, G_hat)
        for i, gone, back in self.absences:  # where it last reported, or its start, until it came back
            positions[gone + 1:back, i] = positions[gone, i] if gone >= 0 else self.s0[i]
            G_hat[gone + 1:back, i] = G_hat[gone, i] if gone >= 0 else 0.0
        for i, gone in self.gone_after.items():  # the departed stay where they last reported
            if gone < 0:  # it never started: its initial position, no estimate (zeros)
                positions[:, i], G_hat[:, i] = self.s0[i], 0.0
                continue
            if not gone < last:
                continue
            positions[gone + 1:, i] = positions[gone, i]
            G_hat[gone + 1:, i] = G_hat[gone, i]
        return fault_history(self.law, positions, G_hat, self.alive_mask(last + 1))

    def traffic(self, length):
        """Return ``(messages, bytes)`` the agents sent by the end of each of the first ``length`` steps.

        The sum over the agents of what each reported; an agent that left counts as of its
        last report, a rejoiner's new process from its first one (which counts nothing yet).

        Returns
        -------
        messages, bytes : ndarray of int64, shape (length,)
        """
        return tuple(np.cumsum(g, axis=0).astype(np.int64) for g in self._growth(0, length - 1))

    def traffic_between(self, a, b):
        """Return ``(messages, bytes)`` the agents sent after step ``a`` up to the end of step ``b``.

        ``traffic(b + 1)`` less ``traffic(a + 1)`` at their last steps, counted over steps
        ``a .. b`` only (what a follower adds up as steps complete).
        """
        return tuple(int(g.sum()) for g in self._growth(a, b))

    def traffic_growth(self, a, b):
        """Return ``(messages, bytes)`` growth at each step ``a .. b`` (0 at ``a``), float arrays of counts."""
        return self._growth(a, b)

    def _growth(self, a, b):
        """Return what the messages and the bytes counts grew by at each step ``a .. b`` (0 at ``a``)."""
        seen = self.seen[a:b + 1]
        out = []
        for column in range(self._traffic_at, self._width):
            counts = np.nan_to_num(self.rows[a:b + 1, :, column])
            grew = np.zeros_like(counts)
            both = seen[1:] & seen[:-1]  # one process reported both steps
            grew[1:] = np.where(both, counts[1:] - counts[:-1], 0.0)
            out.append(grew.sum(axis=1))
        return out

    def agent_drops(self):
        """Return ``{reason: total}`` over the agents' latest reports (counts only grow)."""
        counts = np.nan_to_num(np.nanmax(self.rows[:, :, self._drops_at:self._traffic_at], axis=0,
                                         initial=0.0))
        return {r: int(counts[:, k].sum()) for k, r in enumerate(DROP_REASONS)}
