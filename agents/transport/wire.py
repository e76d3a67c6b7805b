"""The wire format of a swarm run: binary messages (the key expressions: :mod:`agents.transport.keys`).

Every message is a fixed 40-byte little-endian header followed by a payload of
little-endian float64 numbers (lossless: the receiver gets the sender's bits)::

    offset size field
    0      4    magic      b"SWRM"
    4      1    version    1
    5      1    kind       one of KINDS (STATE, HELLO, READY, TELEMETRY, START, STOP, ...)
    6      2    flags      reserved, 0
    8      8    run        blake2b(run id, digest_size=8), a little-endian unsigned integer
    16     4    sender     sensor id, or MONITOR (-1) / LAUNCHER (-2)
    20     4    step       gradient step k (-1 before the run)
    24     4    round      consensus round within the step (-1 before the run)
    28     4    degree     the sender's degree (for Metropolis-Hastings weights)
    32     4    stop       the step at which the sender will stop (-1: none yet)
    36     4    length     payload length in bytes (a multiple of 8)

:func:`decode` is public: ``decode(payload)`` returns the :class:`Message` of any run's bytes,
whose :attr:`Message.header` is every header field (:class:`Header`) and
:attr:`Message.blocks` the payload cut into its rows (docs/transport.md, "Wire format", is
the full specification). It raises :class:`Dropped` with the reason a receiver counts a
message under (:data:`DROP_REASONS`); shape checks are the receiver's, who knows what it
expects, and so are the finiteness checks of TELEMETRY (whose finite rows are kept) and of
SNAPSHOT (whose NaN mark what a step does not define).
"""

import struct
from typing import NamedTuple

import numpy as np

from agents.transport.keys import MONITOR_TOKEN, Keys, check_run_id, run_hash, token_owner
from consensus.network.traffic import HEADER_FORMAT

__all__ = [
    "DIVERGED_WHAT",
    "DROP_REASONS",
    "HEADER",
    "KINDS",
    "Dropped",
    "Header",
    "Keys",
    "MONITOR_TOKEN",
    "Message",
    "TRAFFIC",
    "UNHEARD_WHAT",
    "check_run_id",
    "decode",
    "decode_counted",
    "encode",
    "encode_packed",
    "run_hash",
    "token_owner",
]

MAGIC = b"SWRM"
VERSION = 1
#: The header layout is :data:`consensus.network.traffic.HEADER_FORMAT`, where the
#: in-process engines read a round message's size from.
HEADER = struct.Struct(HEADER_FORMAT)
MONITOR, LAUNCHER = -1, -2

#: Message kinds (the ``kind`` byte).
#: END (monitor, on ``control``): every agent's DONE has arrived, so agents may close.
STATE, HELLO, READY, TELEMETRY, START, STOP, ABORT, PROGRESS, WAKE, DONE, SILENT, END = range(1, 13)
KINDS = {STATE: "state", HELLO: "hello", READY: "ready", TELEMETRY: "telemetry",
         START: "start", STOP: "stop", ABORT: "abort", PROGRESS: "progress", WAKE: "wake",
         DONE: "done", SILENT: "silent", END: "end"}
#: DIVERGED (agent, on its telemetry key): its position (payload [0]) or estimate ([1]) of
#: ``step`` is not finite; it reported the steps before and ends.
DIVERGED = 13
KINDS[DIVERGED] = "diverged"
#: What stopped being finite, by the code a DIVERGED message carries.
DIVERGED_WHAT = ("the positions stopped being finite", "the estimates G_hat stopped being finite")
#: GONE (on ``control``): from the launcher, the agents in the payload died before they could
#: hold a token; from the monitor, they left after START, before step 0 was complete (a
#: START's payload lists the agents the run starts without).
GONE = 14
#: REPLAY (a monitor that replaced a dead one, on ``control``; ``step`` is its nonce): every
#: agent publishes again all the telemetry it has sent, once per nonce.
REPLAY = 15
KINDS.update({GONE: "gone", REPLAY: "replay"})
#: A departed sensor's new process re-enters the running swarm (:mod:`agents.transport.rejoin`),
#: all on ``join``: JOIN (the rejoiner; payload: the neighbours it waits for), ADMIT (a
#: neighbour; ``step``: the earliest step it takes it back at, ``degree``: its degree then,
#: payload [rejoiner]), REJOINED (the rejoiner; ``step``: the step its edges come back at,
#: ``degree``: its degree, payload: its neighbours).
JOIN, ADMIT, REJOINED = 16, 17, 18
KINDS.update({JOIN: "join", ADMIT: "admit", REJOINED: "rejoined"})

#: Why a received message was dropped; telemetry reports the counts in this order.
#: "unexpected": a well-formed message of a kind that has no place there (a READY once
#: the run has started...); "lost": discarded by the ``faults.loss`` injection.
DROP_REASONS = ("stale", "foreign", "malformed", "wrong_shape", "non_finite",
                "unknown_sender", "non_neighbour", "overflow", "unexpected", "lost")

#: The round messages a sensor has put on the wire, as a telemetry row carries them after
#: the drop counts: how many, and their bytes (headers included).
TRAFFIC = ("messages_sent", "bytes_sent")

_F8 = np.dtype("<f8")

#: Target tracking (:mod:`agents.agent.tracking`, :mod:`agents.monitor.fusion`): a sensor's range
#: measurement and the fusion's estimate (and their handshake HELLOs on the same keys).
RANGE, ESTIMATE = 20, 21
KINDS.update({RANGE: "range", ESTIMATE: "estimate"})
#: PACKED (agent, on its state key): a compressed round message (``network.compress``): its
#: payload is the compressor's bytes (:mod:`consensus.network.compress`), any length, not float64.
PACKED = 22
KINDS[PACKED] = "packed"
#: SNAPSHOT (monitor, on ``snapshot``, only in a run served live with ``swarm run --foxglove``):
#: the latest complete step, at most every :data:`agents.monitor.snapshot.PERIOD_S`
#: (:mod:`agents.transport.snapshotcodec`); NaN marks what is not defined.
SNAPSHOT = 23
KINDS[SNAPSHOT] = "snapshot"
#: POSITION (agent, on ``pos/<cx>/<cy>[/<cz>]``, the spatial cell of the position; range
#: links only): ``step`` k, payload the sender's position s^k (d numbers) at the start of
#: step k, published right after its move of step k - 1; ``degree``: its degree then.
POSITION = 24
KINDS[POSITION] = "position"
#: UNHEARD (agent, on its telemetry key; range links only): the links of ``step`` could not be
#: decided alike by both ends; payload [the other sensor, what]: 0 it came within radius +
#: hysteresis before this sensor heard it, 1 its position of that step never came.
UNHEARD = 25
KINDS[UNHEARD] = "unheard"
#: What an UNHEARD message says, by its code.
UNHEARD_WHAT = ("came within radius + hysteresis of sensor {receiver} before sensor {receiver} heard it",
                "sent sensor {receiver} no position for that step within network.timeout_s")


class Dropped(ValueError):
    """A received message that is not used; ``reason`` is one of :data:`DROP_REASONS`."""

    def __init__(self, reason, detail=""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


class Header(NamedTuple):
    """The 40-byte header of a message, field by field (the :data:`HEADER` layout)."""

    magic: bytes
    version: int
    kind: int
    flags: int
    run: int
    sender: int
    step: int
    round: int
    degree: int
    stop: int
    length: int


class Message(NamedTuple):
    """A decoded message; ``payload`` is a read-only float64 array, shape (length / 8,).

    ``run`` is the header's run tag and ``flags`` its flags (0 for a message built by hand).
    """

    kind: int
    sender: int
    step: int
    round: int
    degree: int
    stop: int
    payload: np.ndarray
    run: int = 0
    flags: int = 0

    @property
    def header(self):
        """Return the :class:`Header` of the message."""
        return Header(MAGIC, VERSION, self.kind, self.flags, self.run, self.sender, self.step, self.round,
                      self.degree, self.stop, 8 * len(self.payload))

    @property
    def blocks(self):
        """Return the payload's rows, a tuple of float64 arrays.

        A TELEMETRY message carries ``round`` consecutive steps from ``step``: one row per step,
        all of the same width. Every other kind is one block, the whole payload (empty for
        none).
        """
        p = self.payload
        if self.kind == TELEMETRY and self.round > 0 and len(p) % self.round == 0:
            return tuple(p.reshape(self.round, -1))
        return (p,)


def encode(kind, run, sender, step, rnd, degree, payload=(), stop=-1):
    """Return the bytes of one message; ``payload`` is any float array (sent as float64)."""
    body = np.ascontiguousarray(payload, dtype=_F8).tobytes()
    return HEADER.pack(MAGIC, VERSION, kind, 0, run, sender, step, rnd, degree, stop,
                       len(body)) + body


def encode_packed(run, sender, step, rnd, degree, data, stop=-1):
    """Return the bytes of a PACKED round message carrying the compressed ``data`` (bytes)."""
    return HEADER.pack(MAGIC, VERSION, PACKED, 0, run, sender, step, rnd, degree, stop, len(data)) + bytes(data)


def decode(buf, run=None):
    """Return the :class:`Message` in ``buf``, or raise :class:`Dropped`.

    Parameters
    ----------
    buf : bytes
        One sample's payload, as received on a key of a run.
    run : int, optional
        The receiver's :func:`run_hash`; another run's messages are ``foreign``. None (an
        outside reader): any run's.

    Examples
    --------
    >>> msg = decode(encode(STATE, run_hash("demo"), 3, 10, 2, 2, [1.0, 0.5, 0.5, 2.0]))
    >>> msg.header.kind == STATE, msg.header.sender, msg.header.length, msg.blocks[0].tolist()
    (True, 3, 32, [1.0, 0.5, 0.5, 2.0])
    """
    if len(buf) < HEADER.size:
        raise Dropped("malformed", f"{len(buf)} bytes is shorter than the header")
    magic, version, kind, flags, tag, sender, step, rnd, degree, stop, length = HEADER.unpack_from(buf)
    if magic != MAGIC or version != VERSION or kind not in KINDS:
        raise Dropped("malformed", "bad magic, version or kind")
    if length != len(buf) - HEADER.size or (length % 8 and kind != PACKED):
        raise Dropped("malformed", f"payload length {length} does not match")
    if run is not None and tag != run:
        raise Dropped("foreign", "another run id")
    if kind == PACKED:  # bytes, not numbers: the receiver's compressor reads them
        return Message(kind, sender, step, rnd, degree, stop,
                       np.frombuffer(buf, dtype=np.uint8, offset=HEADER.size), tag, flags)
    payload = np.frombuffer(buf, dtype=_F8, offset=HEADER.size)
    # A telemetry batch keeps its finite rows: the monitor sorts them (a diverging run); a
    # snapshot's NaN are the numbers a step does not define.
    if kind not in (TELEMETRY, SNAPSHOT) and not np.isfinite(payload).all():
        raise Dropped("non_finite", f"from sender {sender}")
    return Message(kind, sender, step, rnd, degree, stop, payload, tag, flags)


def decode_counted(buf, run, drops):
    """Return :func:`decode` of ``buf``, or None after counting its drop reason in ``drops``."""
    try:
        return decode(buf, run)
    except Dropped as exc:
        drops[exc.reason] += 1
        return None
