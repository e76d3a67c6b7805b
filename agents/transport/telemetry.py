"""A sensor's reports to the monitor: TELEMETRY in batches, DONE, SILENT.

:class:`TelemetryMixin` is part of :class:`agents.transport.link.SensorLink`.
"""

import time

import numpy as np

from agents.transport import wire

__all__ = ["TELEMETRY_BATCH", "TELEMETRY_BYTES", "TELEMETRY_PERIOD_S", "TelemetryMixin", "telemetry_batch"]

#: Telemetry goes out in batches of at most this many steps, at least this often. A batch
#: stays under 3 KB: larger messages raised every agent's RSS from 48 to 73 MB here (zenoh
#: maps its shared-memory pool for them).
TELEMETRY_BATCH, TELEMETRY_PERIOD_S = 16, 0.05
#: The most payload bytes of one batch (the wider rows of a consensus-fusion run get fewer steps).
TELEMETRY_BYTES = 2900
#: The most telemetry messages an agent keeps for a monitor that replaces a dead one
#: (at 16 steps a batch, over a million steps; about 3 KB each in 3D).
REPLAY_LIMIT = 65536


def telemetry_batch(row_numbers):
    """Return the steps per batch for rows of ``row_numbers`` float64: at most
    :data:`TELEMETRY_BATCH`, at least 1, and ``8 x row_numbers x steps <= TELEMETRY_BYTES``."""
    return max(1, min(TELEMETRY_BATCH, TELEMETRY_BYTES // (8 * row_numbers)))


class TelemetryMixin:
    """What a :class:`SensorLink` tells the monitor."""

    def report(self, step, s_i, G_hat_i, extra=()):
        """Queue the telemetry of a step (position, estimate, drop counts); send a batch when due.

        ``s_i`` (d floats) and ``G_hat_i`` (d * d floats, row-major) are flat tuples or
        lists, or arrays; ``extra`` the link's ``row_extra`` further floats (a
        consensus-fusion sensor's ``x_i`` and ``P_i``, row-major). A TELEMETRY message carries consecutive steps: ``step`` is the
        first, ``round`` the count, the payload one row per step. Step 0 goes out at once
        (it acknowledges START); later ones in batches of up to :data:`TELEMETRY_BATCH`
        steps (fewer for wide rows: :func:`telemetry_batch`) or every
        :data:`TELEMETRY_PERIOD_S`, whichever comes first.
        """
        if self._batched == 0:
            self._batch_step, self._batch_t = step, time.monotonic()
        rows = self._rows
        rows.extend(s_i)
        rows.extend(G_hat_i if type(G_hat_i) in (tuple, list) else np.ravel(G_hat_i).tolist())
        if len(extra):
            rows.extend(np.ravel(extra).tolist())
        self._batched += 1
        if (step == 0 or self._batched >= self.batch_steps
                or time.monotonic() - self._batch_t >= TELEMETRY_PERIOD_S):
            self.flush()
        if self.replay_nonce != self._replayed:
            self.replay()

    def flush(self):
        """Send the queued telemetry now."""
        k = self._batched
        if k:
            width = self.row_numbers
            batch = np.empty((k, width + len(wire.DROP_REASONS)))
            batch[:, :width] = np.reshape(np.array(self._rows, dtype=float), (k, -1))
            # The counts only grow: the batch's last row is what the monitor keeps.
            batch[:, width:] = tuple(self.drops.values())
            stop = -1 if self.stop_at is None else self.stop_at
            self._put_kept(wire.encode(wire.TELEMETRY, self.run, self.i, self._batch_step, k,
                                       self.degree, batch, stop))
            self._rows.clear()
            self._batched = 0

    def done(self, last_step):
        """Send the queued telemetry, then DONE with the last step."""
        self.flush()
        self._put_kept(wire.encode(wire.DONE, self.run, self.i, last_step, -1, self.degree))

    def _put_kept(self, message):
        """Publish a report and keep it for a monitor that may replace a dead one."""
        if len(self._kept) < REPLAY_LIMIT:
            self._kept.append(message)
        self._telemetry.put(message)

    def replay(self):
        """Publish again every report kept (a new monitor asked, :data:`agents.transport.wire.REPLAY`)."""
        self._replayed = self.replay_nonce
        for message in self._kept:
            self._telemetry.put(message)

    def diverged(self, step, what):
        """Tell the monitor that this sensor's ``step`` is not finite (``what``: 0 position, 1 estimate)."""
        self._put_kept(wire.encode(wire.DIVERGED, self.run, self.i, step, -1, self.degree, [float(what)]))

    def silent(self, neighbour, step, rnd):
        """Tell the monitor that a wait for ``neighbour``'s message of (step, round) timed out."""
        self._telemetry.put(wire.encode(wire.SILENT, self.run, self.i, step, rnd, self.degree,
                                        [float(neighbour)]))
