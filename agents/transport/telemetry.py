"""A sensor's reports to the monitor: TELEMETRY in batches, DONE, SILENT.

:class:`TelemetryMixin` is part of :class:`agents.transport.link.SensorLink`.
"""

import struct
import time

import numpy as np

from agents.transport import wire

__all__ = ["TELEMETRY_BATCH", "TELEMETRY_BYTES", "TELEMETRY_PERIOD_S", "TelemetryMixin", "telemetry_batch"]

#: Telemetry goes out in batches of at most this many steps, at least this often. With
#: shared memory on (zenoh's default), messages over about 3 KB raised every agent's RSS
#: from 48 to 73 MB here (zenoh mapped its shared-memory pool for them) and batches were
#: kept to 16 steps; the product's configs turn it off (:mod:`agents.transport.zconfig`),
#: and 64 steps take a quarter of the messages (to the router and the monitor).
TELEMETRY_BATCH, TELEMETRY_PERIOD_S = 64, 0.05
#: The most payload bytes of one batch: 64 rows of a plain 3D run (24 numbers each: s_i,
#: G_hat_i, the drop counts, the traffic); the wider rows of a consensus-fusion run get fewer steps.
TELEMETRY_BYTES = 64 * 8 * 24
#: The most telemetry messages an agent keeps for a monitor that replaces a dead one
#: (at 64 steps a batch, over four million steps; about 11 KB each in 3D).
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
        consensus-fusion sensor's ``x_i`` and ``P_i``, row-major); the row also takes the
        link's :attr:`traffic` as of now. A TELEMETRY message carries consecutive steps: ``step`` is the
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
        rows.extend(self.traffic)  # what was sent by the end of this step
        self._batched += 1
        if (step == 0 or self._batched >= self.batch_steps
                or time.monotonic() - self._batch_t >= TELEMETRY_PERIOD_S):
            self.flush()
        if self.replay_nonce != self._replayed:
            self.replay()

    def flush(self):
        """Send the queued telemetry now: the header and every row packed by one ``struct`` call.

        Each row is ``row_numbers`` floats, the drop counts (which only grow: the batch's
        last row is what the monitor keeps), then the round messages sent and their bytes
        by the end of the row's step (:data:`agents.transport.wire.TRAFFIC`), as float64
        little-endian, the bytes
        :func:`agents.transport.wire.encode` makes of the same numbers.
        """
        k = self._batched
        if k:
            rows, width = self._rows, self.row_numbers
            counts, queued = list(self.drops.values()), width + len(wire.TRAFFIC)
            flat = []
            for r in range(0, k * queued, queued):
                flat += rows[r:r + width]
                flat += counts
                flat += rows[r + width:r + queued]
            stop = -1 if self.stop_at is None else self.stop_at
            self._put_kept(struct.pack(f"{wire.HEADER.format}{len(flat)}d", wire.MAGIC, wire.VERSION,
                                       wire.TELEMETRY, 0, self.run, self.i, self._batch_step, k, self.degree,
                                       stop, 8 * len(flat), *flat))
            rows.clear()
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

    def unheard(self, sensor, step, what):
        """Tell the monitor that the range links of ``step`` with ``sensor`` cannot be decided alike."""
        self._telemetry.put(wire.encode(wire.UNHEARD, self.run, self.i, step, -1, self.degree,
                                        [float(sensor), float(what)]))

    def silent(self, neighbour, step, rnd):
        """Tell the monitor that a wait for ``neighbour``'s message of (step, round) timed out."""
        self._telemetry.put(wire.encode(wire.SILENT, self.run, self.i, step, rnd, self.degree,
                                        [float(neighbour)]))
