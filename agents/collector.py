"""The monitor's record of a run: every agent's telemetry, step by step.

A TELEMETRY message of agent i holds consecutive steps ``step .. step + round - 1``; each
row of its payload is ``s_i`` (d floats), ``G_hat_i`` (d * d) and the agent's drop counts
(one per :data:`agents.wire.DROP_REASONS`) after that step.
"""

import numpy as np

from agents.wire import DROP_REASONS
from consensus.law import converged, history_from_positions
from scenarios.tracking_schema import gradient_step_count

__all__ = ["Collector"]


class Collector:
    """Positions and estimates of every agent at every step, and which steps are complete.

    Parameters
    ----------
    scenario : scenarios.Scenario
    """

    def __init__(self, scenario):
        n, d = scenario.n, scenario.dim
        self.n, self.d = n, d
        self.steps = gradient_step_count(scenario)
        self.law = scenario.law()
        # A tracking run has no tolerance: it runs every time step.
        self.tolerance = 0.0 if "tracking" in scenario.resolved else scenario["control"]["tolerance"]
        self.all_to_all = scenario.all_to_all
        self.s0 = scenario.positions
        self._width = d + d * d + len(DROP_REASONS)
        self.rows = np.full((self.steps + 1, n, self._width), np.nan)
        self.seen = np.zeros((self.steps + 1, n), dtype=bool)
        self.count = np.zeros(self.steps + 1, dtype=int)
        #: The last step every agent has reported (-1: not even step 0).
        self.complete = -1
        #: The first complete step whose placement is within tolerance (None: none yet).
        self.converged_at = None

    @property
    def positions(self):
        """Return every reported position, shape (steps + 1, n, d) (NaN where not yet)."""
        return self.rows[:, :, :self.d]

    @property
    def G_hat(self):
        """Return every reported estimate, shape (steps + 1, n, d, d)."""
        d = self.d
        return self.rows[:, :, d:d + d * d].reshape(self.steps + 1, self.n, d, d)

    def add(self, msg):
        """Store one TELEMETRY message (a batch of steps); return None, or why it was dropped."""
        first, count, i = msg.step, msg.round, msg.sender
        if count < 1 or len(msg.payload) != count * self._width:
            return "wrong_shape"
        if first < 0 or first + count > self.steps + 1 or self.seen[first:first + count, i].any():
            return "stale"
        self.rows[first:first + count, i] = msg.payload.reshape(count, self._width)
        self.seen[first:first + count, i] = True
        self.count[first:first + count] += 1
        return None

    def update(self):
        """Advance :attr:`complete`; return it if it moved, else None."""
        before = self.complete
        while self.complete < self.steps and self.count[self.complete + 1] == self.n:
            self.complete += 1
            if (self.tolerance > 0 and self.converged_at is None
                    and converged(self.law, self.positions[self.complete], self.tolerance)):
                self.converged_at = self.complete
        return self.complete if self.complete != before else None

    @property
    def complete_steps(self):
        """Return the number of steps the result keeps (cut at the converged step)."""
        if self.converged_at is not None:
            return self.converged_at
        return max(self.complete, 0)

    def history(self):
        """Return the swarm's :class:`~consensus.law.History` of the complete steps."""
        if self.complete < 0:
            return history_from_positions(self.law, self.s0[None, :, :])
        last = self.complete_steps
        G_hat = None if self.all_to_all else self.G_hat[:last + 1].copy()
        return history_from_positions(self.law, self.positions[:last + 1].copy(), G_hat)

    def agent_drops(self):
        """Return ``{reason: total}`` over the agents' latest reports (counts only grow)."""
        counts = np.nan_to_num(np.nanmax(self.rows[:, :, self.d + self.d * self.d:], axis=0,
                                         initial=0.0))
        return {r: int(counts[:, k].sum()) for k, r in enumerate(DROP_REASONS)}
