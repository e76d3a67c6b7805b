"""What a round message costs on the wire: one definition of its size, and the run's counts.

The processes engine puts every round message on Zenoh as one binary message of the
layout of :mod:`agents.transport.wire`: a fixed header of :data:`HEADER_FORMAT`
(:data:`HEADER_BYTES` bytes) and a payload of little-endian float64 numbers. What a sensor
sends in a round is its estimator node's :meth:`~consensus.estimators.base.Node.message`:

- a list of numbers, sent as it is to every neighbour (one publication);
- ``{j: block}``, one block per neighbour, sent as one publication of ``[j, block...]``
  for each j (the label and the block, :meth:`agents.transport.flowcodec.FlowCodec.pack`);
- a compressed message (:class:`consensus.network.compress.Packed`): its bytes after the header;
- None: nothing new this round (an estimator that skips rounds): an empty message, 0 bytes
  (the processes engine sends the 40-byte header alone instead while a sensor has a stop
  proposal to pass on, which happens after the steps a run counts).

:func:`payload_numbers` and :func:`message_bytes` read that size off the payload itself,
so an estimator whose message changes layout is counted as it then sends. One
publication is one message, whatever the number of neighbours that subscribe to it.
The in-process engines count with these functions what the processes engine sends;
:func:`probe_bytes` measures an estimator's message at a given degree without running it
(the vectorized engine's count of a periodic run).
"""

import struct

import numpy as np

from consensus.estimators.base import Hood

__all__ = ["HEADER_BYTES", "HEADER_FORMAT", "NUMBER_BYTES", "Traffic", "message_bytes", "payload_numbers",
           "periodic_traffic", "position_bytes", "probe_bytes"]

#: The header of every wire message (:mod:`agents.transport.wire`): magic, version, kind,
#: flags, run tag, sender, step, round, degree, stop, payload length.
HEADER_FORMAT = "<4sBBHQiiiiiI"
#: Bytes of the header.
HEADER_BYTES = struct.calcsize(HEADER_FORMAT)
#: Bytes of one payload number (float64).
NUMBER_BYTES = 8


def payload_numbers(payload):
    """Return the numbers a round payload takes on the wire (a block per neighbour adds its label).

    Examples
    --------
    >>> payload_numbers([1.0, 2.0, 3.0, 4.0])
    4
    >>> payload_numbers({1: [0.5] * 4, 3: [0.25] * 4})
    10
    """
    if isinstance(payload, dict):
        return sum(1 + len(block) for block in payload.values())
    if hasattr(payload, "data"):  # compressed bytes (consensus.network.compress.Packed): not numbers
        raise TypeError("payload_numbers: a compressed payload is bytes, not numbers (message_bytes)")
    return 0 if payload is None else len(payload)


def message_bytes(payload):
    """Return the bytes of the wire message that carries ``payload`` (None: a skip, no bytes).

    Examples
    --------
    >>> message_bytes([0.0] * 9)
    112
    >>> message_bytes(None)
    0
    """
    if payload is None:
        return 0
    if hasattr(payload, "data"):  # compressed: its bytes follow the header as they are
        return HEADER_BYTES + len(payload.data)
    return HEADER_BYTES + NUMBER_BYTES * payload_numbers(payload)


def position_bytes(dim):
    """Return the bytes a round message of a range run carries after its payload: its sender's position.

    Examples
    --------
    >>> position_bytes(3)
    24
    """
    return NUMBER_BYTES * int(dim)


def probe_bytes(estimator, setup, params, degree, size):
    """Return the bytes of one round message of ``estimator`` from a sensor of ``degree`` neighbours.

    A node at a zero local term of ``size`` numbers is asked for its round-0 message with
    Metropolis weights of a star of that degree: the layout, not the numbers, decides the size.
    """
    node = estimator.node(setup, params, 0, [0.0] * size)
    hood = Hood.heard(0, {j: degree for j in range(1, degree + 1)})
    return message_bytes(node.message(0, hood))


class Traffic:
    """The round messages a run has put on the wire: counts and bytes, cumulative by step.

    :meth:`sent` counts one message; :meth:`close_step` records the totals after a step.
    Row ``k`` of :meth:`arrays` is what was sent by the end of step ``k`` (row 0: nothing).

    Parameters
    ----------
    extra : int
        Bytes every message that is sent carries after its payload: ``8 d`` over range links
        (the sender's position, :func:`position_bytes`), else 0.
    """

    def __init__(self, extra=0):
        self.messages, self.bytes, self.extra = 0, 0, int(extra)
        self._rows = [(0, 0)]

    def sent(self, payload):
        """Count one round message carrying ``payload`` (None: a skip)."""
        self.messages += 1
        self.bytes += message_bytes(payload) + (self.extra if payload is not None else 0)

    def close_step(self):
        """Record the totals at the end of a step."""
        self._rows.append((self.messages, self.bytes))

    def arrays(self):
        """Return ``(messages, bytes)``, int64 arrays of shape (K + 1,)."""
        rows = np.array(self._rows, dtype=np.int64).reshape(-1, 2)
        return rows[:, 0].copy(), rows[:, 1].copy()


def periodic_traffic(estimator, setup, params, graph, steps, *, alive=None):
    """Return ``(messages, bytes)`` of a run in which every sensor alive sends every round.

    Parameters
    ----------
    estimator, setup, params
        The run's estimator, :class:`~consensus.estimators.base.Setup` and ``prepare`` result.
    graph : networkx.Graph
    steps : int
        Steps run (K).
    alive : ndarray of bool, shape (K + 1, n), optional
        Who took part in each step's rounds: row ``k + 1`` for step ``k`` (None: everyone).

    Returns
    -------
    messages, bytes : ndarray of int64, shape (K + 1,)
        Cumulative by step, row 0 zero.
    """
    n = graph.number_of_nodes()
    size = setup.dim * setup.dim
    ends = np.array(list(graph.edges), dtype=np.int64).reshape(-1, 2)
    rounds = estimator.rounds(setup, params)
    cache = {}

    def cost(degree):
        if degree not in cache:
            cache[degree] = probe_bytes(estimator, setup, params, int(degree), size)
        return cache[degree]

    def one_round(live):
        """Messages and bytes of one round in which the sensors ``live`` send (degrees: live neighbours)."""
        on = live.astype(np.int64)
        degree = (np.bincount(ends[:, 0], weights=on[ends[:, 1]], minlength=n)
                  + np.bincount(ends[:, 1], weights=on[ends[:, 0]], minlength=n)).astype(np.int64)
        values, counts = np.unique(degree[live], return_counts=True)
        return int(live.sum()), sum(cost(v) * int(c) for v, c in zip(values, counts))

    messages, sent = np.zeros(steps + 1, dtype=np.int64), np.zeros(steps + 1, dtype=np.int64)
    everyone = np.ones(n, dtype=bool)
    previous, count = None, None
    for k in range(1, steps + 1):
        live = everyone if alive is None else np.asarray(alive[k], dtype=bool)
        if previous is None or (live is not previous and not np.array_equal(live, previous)):
            count = one_round(live)
        previous = live
        messages[k], sent[k] = rounds * count[0], rounds * count[1]
    return np.cumsum(messages), np.cumsum(sent)
