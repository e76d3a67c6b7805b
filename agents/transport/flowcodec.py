"""The fast path of the round messages of a run that survives faults, on plain floats.

A flow payload (estimator ``"flow"``, :mod:`agents.transport.robust_link`) is, for each
neighbour ``j`` in increasing order, the number ``j`` and the running sum ``A_ij``; the
header's degree is the number of blocks. :class:`FlowCodec` packs one from ``{j: block}``
with a single ``struct`` call and takes a received one apart with another, returning the
block labelled with the receiver's id. The bytes are those of
:func:`agents.transport.wire.encode` of :func:`pack_flow`'s
payload, and a message is accepted exactly when :func:`agents.transport.wire.decode` and
:func:`pick_flow` would accept it; anything the fast path
refuses (another kind, step or round, a bad label, a non-finite number, or finite numbers
whose sum overflows) goes to them, which count why.
"""

import math
import struct

import numpy as np

from agents.transport import wire

__all__ = ["FlowCodec", "pack_flow", "pick_flow", "take_state"]


class FlowCodec:
    """Pack and unpack one run's flow payloads of blocks of ``size`` numbers.

    Parameters
    ----------
    run : int
        The run's :func:`~agents.transport.wire.run_hash`.
    size : int
        Numbers in one block after its label (d * d, or a stacked state's length).
    """

    def __init__(self, run, size):
        self.run, self.size, self.width = run, size, 1 + size
        self.prefix = struct.pack("<4sBBHQ", wire.MAGIC, wire.VERSION, wire.STATE, 0, run)
        #: Packers by number of blocks; readers by message length.
        self._packers, self._payloads = {}, {}
        #: Per sender: the labels of its last payload taken apart, and where the receiver's block was.
        self._labels = {}

    def _packer(self, blocks):
        packer = self._packers.get(blocks)
        if packer is None:
            packer = self._packers[blocks] = struct.Struct(wire.HEADER.format + f"{blocks * self.width}d")
        return packer

    def pack(self, sender, step, rnd, degree, blocks, stop=-1):
        """Return the bytes of the STATE message of ``{j: block}`` (labels in increasing order)."""
        flat = []
        for j in sorted(blocks):
            flat.append(float(j))
            flat.extend(blocks[j])
        return self._packer(len(blocks)).pack(wire.MAGIC, wire.VERSION, wire.STATE, 0, self.run, sender, step,
                                              rnd, degree, stop, 8 * len(flat), *flat)

    def unpack(self, raw, j, step, rnd, me):
        """Return ``(block, degree, stop)`` of ``j``'s STATE message of (step, round) for ``me``, or None.

        ``block`` is a tuple of ``size`` floats. None for anything else, which the caller
        decodes the slow way. The header's fields after the prefix and the payload are
        taken by one ``struct`` call, whose layout the message's length gives.
        """
        reader = self._payloads.get(len(raw))
        if reader is None:
            reader = self._reader(len(raw))
            if reader is None:
                return None
        if not raw.startswith(self.prefix):
            return None
        f = reader.unpack_from(raw, 16)  # sender, step, round, degree, stop, length, *payload
        width = self.width
        if (f[0] != j or f[1] != step or f[2] != rnd or f[5] != len(raw) - wire.HEADER.size
                or f[5] != 8 * f[3] * width):
            return None
        payload = f[6:]
        if not math.isfinite(sum(payload)):
            return None
        labels = payload[::width]
        known = self._labels.get(j)
        if known is not None and known[0] == labels and known[1] == me:
            at = known[2]
        else:
            at = _position(labels, me)
            if at is None:
                return None
            self._labels[j] = (labels, me, at)
        start = at * width + 1
        return payload[start:start + self.size], f[3], f[4]

    def _reader(self, nbytes):
        """Return the ``struct`` of a message of ``nbytes`` bytes after its prefix (kept), or None if none fits."""
        blocks, rest = divmod(nbytes - wire.HEADER.size, 8 * self.width)
        if blocks < 1 or rest:
            return None
        reader = self._payloads[nbytes] = struct.Struct(f"<iiiiiI{blocks * self.width}d")
        return reader


def _position(labels, me):
    """Return where label ``me`` is in strictly increasing integer ``labels``, or None."""
    previous, at = -1.0, None
    for k, label in enumerate(labels):
        if label <= previous or label != int(label):
            return None
        if label == me:
            at = k
        previous = label
    return at


def take_state(fast, raw, j, step, rnd):
    """Return ``(x, degree, stop)`` of ``j``'s well-formed STATE message of (step, round), or None.

    ``fast`` is a link's ``(nbytes, prefix, body.unpack_from, payload bytes)`` of its
    :class:`~agents.transport.statecodec.StateCodec` (one block of d * d numbers).
    """
    nbytes, prefix, body, length = fast
    if len(raw) == nbytes and raw.startswith(prefix):
        f = body(raw, 16)  # sender, step, round, degree, stop, length, *x
        x = f[6:]
        if f[0] == j and f[1] == step and f[2] == rnd and f[5] == length and math.isfinite(sum(x)):
            return x, f[3], f[4]
    return None


def pack_flow(sent):
    """Return the flow payload of ``{j: A_ij}``: ``[j, A_ij...]`` for each j in increasing order."""
    labels = sorted(sent)
    out = np.empty((len(labels), 1 + (sent[labels[0]].size if labels else 0)))
    for row, j in zip(out, labels):
        row[0] = j
        row[1:] = sent[j].ravel()
    return out.ravel()


def pick_flow(payload, blocks, i, d, size=None):
    """Return the ``A_ji`` labelled ``i`` in a flow payload of ``blocks`` blocks, or None.

    A block is a label and ``size`` numbers (default ``d * d``: then ``A_ji`` is returned
    as a d x d matrix; any other size, e.g. the ``2 d*d + d`` of a consensus-fusion
    tracking run's stacked state, as a flat vector). None when the payload is not
    ``blocks`` blocks of ``1 + size`` numbers with strictly increasing integer labels, or
    has no block for ``i``.
    """
    size = d * d if size is None else size
    width = 1 + size
    if blocks < 1 or len(payload) != blocks * width:
        return None
    at = _position(payload[::width].tolist(), i)
    if at is None:
        return None
    block = payload[at * width + 1:(at + 1) * width]
    return block.reshape(d, d) if size == d * d else block
