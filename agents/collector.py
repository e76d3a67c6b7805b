"""The monitor's record of a run: every agent's telemetry, step by step.

A TELEMETRY payload is ``s_i`` (d floats), ``G_hat_i`` (d * d) and the agent's drop
counts (one per :data:`agents.wire.DROP_REASONS`), for one step k.
"""

import numpy as np

from agents.wire import DROP_REASONS
from consensus.law import converged, history_from_positions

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
        self.steps = scenario["control"]["steps"]
        self.law = scenario.law()
        self.tolerance = scenario["control"]["tolerance"]
        self.all_to_all = scenario.all_to_all
        self.s0 = scenario.positions
        self.positions = np.full((self.steps + 1, n, d), np.nan)
        self.G_hat = np.full((self.steps + 1, n, d, d), np.nan)
        self.seen = np.zeros((self.steps + 1, n), dtype=bool)
        self.count = np.zeros(self.steps + 1, dtype=int)
        self.drops = np.zeros((n, len(DROP_REASONS)))
        #: The last step every agent has reported (-1: not even step 0).
        self.complete = -1
        #: The first complete step whose placement is within tolerance (None: none yet).
        self.converged_at = None
        self._length = d + d * d + len(DROP_REASONS)

    def add(self, msg):
        """Store one TELEMETRY message; return None, or why it was dropped."""
        k, i, payload = msg.step, msg.sender, msg.payload
        if len(payload) != self._length:
            return "wrong_shape"
        if not 0 <= k <= self.steps or self.seen[k, i]:
            return "stale"
        d = self.d
        self.positions[k, i] = payload[:d]
        self.G_hat[k, i] = payload[d:d + d * d].reshape(d, d)
        self.drops[i] = np.maximum(self.drops[i], payload[d + d * d:])
        self.seen[k, i] = True
        self.count[k] += 1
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
        """Return ``{reason: total}`` over the agents' latest reports."""
        return {r: int(self.drops[:, k].sum()) for k, r in enumerate(DROP_REASONS)}
