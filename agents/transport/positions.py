"""The positions a sensor of a range run publishes and hears, on keys by spatial cell.

Space is cut into cubes ("cells") of side ``radius + hysteresis``: the cell of a position
``s`` is ``(floor(s_x / side), floor(s_y / side)[, floor(s_z / side)])`` and its key is
``swarm/<run>/pos/<cx>/<cy>[/<cz>]`` (:meth:`agents.transport.wire.Keys.position`). Right
after its move of step k a sensor publishes POSITION (step k + 1, payload ``s^{k+1}``) on
the key of the cell of ``s^{k+1}``, and on that of ``s^k`` too when the two differ (a
sensor that follows the old cell hears it once more). It follows the 5^d cells around its
own: every sensor within ``radius + hysteresis`` of it lies in the 3^d block around its
cell, and the outer ring is the margin, subscribed one cell ahead of any sensor that could
come within range. It changes subscriptions when it changes cell (:meth:`Positions.follow`).

The subscribers are FIFO channels the main thread empties (:meth:`Positions.drain`,
:meth:`Positions.wait`), filing each position by step and sender: a callback per position
would take the interpreter's lock on zenoh's thread for every message of every cell.
"""

import itertools
import math
import struct
import time
from math import isfinite

import zenoh

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout

__all__ = ["BLOCK", "CELL_CHANNEL", "PositionTimeout", "Positions", "cell_of"]

#: The cells followed around a sensor's own, per axis: its own, and two on either side.
BLOCK = 2
#: Positions a cell's channel holds before zenoh's thread would wait for the loop to read them
#: (a full FIFO channel blocks the session): many steps of a crowded cell.
CELL_CHANNEL = 4096
#: A wait for positions looks at the channels again after this pause, doubling while nothing comes.
_NAP_MIN_S, _NAP_MAX_S = 0.0002, 0.005


class PositionTimeout(WaitTimeout):
    """The position of ``sensor`` for ``step`` did not come within ``network.timeout_s``."""

    def __init__(self, message, sensor, step):
        super().__init__(message)
        self.sensor, self.step = sensor, step


def cell_of(s, side):
    """Return the integer cell indices of position ``s`` for cells of ``side``.

    Examples
    --------
    >>> cell_of((0.5, -0.1), 1.0)
    (0, -1)
    """
    return tuple(math.floor(float(v) / side) for v in s)


class Positions:
    """Sensor ``i``'s POSITION publisher, its cell subscriptions and the positions it has heard.

    Parameters
    ----------
    session : zenoh.Session
    keys : agents.transport.wire.Keys
    i, n : int
    side : float
        The cell side (``radius + hysteresis``).
    s0 : sequence of float
        The sensor's initial position (the cells it follows first).
    drops : dict
        The link's drop counts (malformed or foreign messages are counted there).
    """

    def __init__(self, session, keys, i, n, side, s0, drops):
        self.i, self.n, self.side, self.dim = i, n, float(side), len(s0)
        self._session, self._keys, self._run, self._drops = session, keys, keys.run, drops
        #: A POSITION of this run with flags 0 starts with these 16 bytes; its sender, step and s^k.
        self._prefix = struct.pack("<4sBBHQ", wire.MAGIC, wire.VERSION, wire.POSITION, 0, keys.run)
        self._fast = struct.Struct(f"<ii12xI{self.dim}d")
        self._nbytes = wire.HEADER.size + 8 * self.dim
        #: The cells followed now -> their subscribers.
        self.cells = {}
        #: Positions heard: step k -> {sensor: s^k}.
        self.heard = {}
        #: Called with ``(j, step, s)`` for each position filed (the sensor checks late ones).
        self.on_heard = None
        self.cell = cell_of(s0, self.side)
        self.follow(self.cell)
        self._block = zenoh.CongestionControl.BLOCK

    def follow(self, cell):
        """Follow the 5^d cells around ``cell``; undeclare those no longer around it."""
        self.cell = cell
        offsets = itertools.product(range(-BLOCK, BLOCK + 1), repeat=len(cell))
        wanted = {tuple(c + o for c, o in zip(cell, off)) for off in offsets}
        for c in sorted(set(self.cells) - wanted):
            self.cells.pop(c).undeclare()
        for c in sorted(wanted - set(self.cells)):
            self.cells[c] = self._session.declare_subscriber(self._keys.position(c), zenoh.handlers.FifoChannel(CELL_CHANNEL))

    def publish(self, step, s, previous, degree):
        """Publish ``s`` = ``s^step`` on its cell's key (and the previous position's, if another); follow its cell."""
        message = wire.encode(wire.POSITION, self._run, self.i, step, -1, degree, s)
        cell = cell_of(s, self.side)
        self._session.put(self._keys.position(cell), message, congestion_control=self._block)
        before = cell_of(previous, self.side)
        if before != cell:
            self._session.put(self._keys.position(before), message, congestion_control=self._block)
        if cell != self.cell:
            self.follow(cell)

    def note(self, j, step, s):
        """File ``s_j^step`` (from a POSITION or a round message's tail); the first one heard counts."""
        if j == self.i or not all(isfinite(v) for v in s):
            return
        at = self.heard.setdefault(step, {})
        if j not in at:
            at[j] = tuple(s)
            if self.on_heard is not None:
                self.on_heard(j, step, at[j])

    def _file(self, raw):
        if len(raw) == self._nbytes and raw.startswith(self._prefix):  # the usual message: one struct call
            sender, step, length, *s = self._fast.unpack_from(raw, 16)
            if 0 <= sender < self.n and length == 8 * self.dim and all(isfinite(v) for v in s):
                self.note(sender, step, s)
                return
        msg = wire.decode_counted(raw, self._run, self._drops)
        if msg is None:
            return
        if msg.kind != wire.POSITION or not 0 <= msg.sender < self.n or len(msg.payload) != self.dim:
            self._drops["unexpected"] += 1
            return
        self.note(msg.sender, msg.step, msg.payload.tolist())

    def drain(self):
        """File every position that has come (without waiting); return how many."""
        got = 0
        for sub in self.cells.values():
            while (sample := sub.try_recv()) is not None:
                self._file(sample.payload.to_bytes())
                got += 1
        return got

    def forget_before(self, step):
        """Forget the positions of the steps before ``step``."""
        for k in [k for k in self.heard if k < step]:
            del self.heard[k]

    def wait(self, step, wanted, gone, link):
        """Return ``{j: s_j^step}`` of every sensor of ``wanted`` not ``gone``, waiting for the missing.

        ``gone(j)`` says that ``j`` left the run (asked while waiting); ``link`` gives the
        ``aborted`` flag and the timeout.

        Raises
        ------
        PositionTimeout
            No position came for ``network.timeout_s`` while some were missing.
        Aborted
            The run was aborted meanwhile.
        """
        self.drain()
        have = self.heard.setdefault(step, {})
        missing = [j for j in wanted if j not in have]
        end, nap = time.monotonic() + link.watchdog.timeout_s, _NAP_MIN_S
        while missing:
            if link.aborted:
                raise Aborted(f"sensor {self.i}: the run was aborted")
            time.sleep(nap)
            if self.drain():
                end, nap = time.monotonic() + link.watchdog.timeout_s, _NAP_MIN_S  # progress: the bound starts again
            else:
                nap = min(2.0 * nap, _NAP_MAX_S)
                missing = [j for j in missing if not gone(j)]
                if missing and time.monotonic() > end:
                    raise PositionTimeout(
                        f"sensor {self.i}: no position of sensors {missing} for step {step} within network.timeout_s = "
                        f"{link.watchdog.timeout_s:g} s (a sensor that moved more than (radius + hysteresis) / 2 "
                        "in one step leaves the cells its partners follow)", missing[0], step)
            missing = [j for j in missing if j not in have]
        return {j: have[j] for j in wanted if j in have}

    def close(self):
        """Undeclare every cell subscriber."""
        for sub in self.cells.values():
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closing already
                pass
        self.cells = {}
