"""Rounds that send less: event-triggered and compressed rounds on public copies
(``network.trigger``, ``network.compress``).

An estimator that declares :attr:`~consensus.estimators.base.Estimator.sparse_rounds`
is a first-order dynamic average consensus,
``x_i <- x_i + sum_j w_ij (x_j - x_i) + phi_i(new) - phi_i(old)``. Its sparse form runs
that iteration on **public copies**: sensor ``i`` keeps ``xhat_i``, the state its
neighbours hold of it (the last one it sent; zeros before the first), and the copy
``xhat_j`` of each neighbour; on each edge it accumulates the flow

    f_ij <- f_ij + w_ij (xhat_i - xhat_j),        x_i = phi_i - sum_j f_ij

(neighbours in increasing order). Both ends of an edge hold the same two copies and the
same weight, so ``f_ji = -f_ij`` to the bit and ``sum_i x_i = sum_i phi_i`` to the
round-off of the final sums, whatever is sent or skipped; at a fixed point the copies
agree and every ``x_i`` is within the trigger of the average.

Round ``r`` of sensor ``i`` with ``network.trigger = eps > 0``: it sends ``x_i`` (and makes
it its public copy) only when

    max_k |x_i[k] - xhat_i[k]| > eps * max_k |xhat_i[k]|

(the infinity norm of the change since the last message, relative to that message);
otherwise it skips the round (None here; an empty message on the wire, 0 bytes:
:func:`consensus.network.traffic.message_bytes`) and its neighbours keep its copy.

Two refinements, both off by default (``trigger`` alone is the rule above, bit for bit):

* ``network.trigger_initial = c1`` and ``network.trigger_decay = alpha``: the trigger of the
  sensor's ``t``-th round (``t = 0, 1, ...``, counted by the node) is
  ``eps + c1 * exp(-alpha * t)`` (Seyboth, Dimarogonas & Johansson's ``c0 + c1 e^(-alpha t)``,
  relative to ``max_k |xhat_i[k]|``): coarse while the swarm moves fast, ``eps`` later.
* ``network.deadband = delta``: an edge whose two copies differ by at most
  ``delta * max(max_k |xhat_i[k]|, max_k |xhat_j[k]|)`` (infinity norm) adds nothing to its
  flow. Both ends compare the same two copies, so ``f_ji = -f_ij`` still holds to the bit.
  With a fixed trigger alone the states keep drifting by ``sum_j w_ij (xhat_j - xhat_i)``
  a round, cross the trigger again and are sent again for good; with the deadband the
  flows stop once the copies agree to ``delta``, and so do the messages.

With ``network.compress`` (:mod:`consensus.network.compress`) a message is the compressed
change ``q = C(x_i - xhat_i)`` and both ends add its decoding to the copy,
``xhat_i <- xhat_i + D(q)`` (error feedback, as CHOCO-gossip: what was not sent stays in
``x_i - xhat_i`` and goes out later), so the copies still agree to the bit. Without error
feedback (``network.error_feedback = false``) the message is ``C(x_i)`` and the copy is
``D(C(x_i))``: the copies lag the states by the compressor's precision for good.

Under ``[faults]`` a departed neighbour's copy and flow are dropped at both ends of its
edges (:meth:`SparseNode.forget`), so the invariant holds over the survivors. A lost
message would leave the two ends' flows different for good: under ``faults.loss`` a
trigger or a compressor runs in the form of running sums instead
(:mod:`consensus.estimators.sparse_loss`).

With ``trigger = 0`` and ``compress = "none"`` the estimator's own node runs unchanged
(:func:`sparse_form` returns the estimator itself): today's bits.
"""

import math

from consensus.estimators.base import Estimator, Node
from consensus.network.compress import Packed, parse_compress

__all__ = ["SHAPE_KEYS", "SparseEstimator", "SparseNode", "level", "moved", "quiet_edge", "sparse_form",
           "sparse_settings"]

SHAPE_KEYS = ("trigger_initial", "trigger_decay", "deadband")
"""The ``[network]`` keys that shape a trigger (see the module), each 0 when absent."""


def level(trigger, shape, t):
    """Return the trigger of round ``t``: ``trigger + c1 * exp(-alpha * t)`` (``shape = (c1, alpha, delta)``).

    Examples
    --------
    >>> level(1e-4, (0.0, 0.0, 0.0), 7), level(0.0, (1.0, math.log(2.0), 0.0), 1)
    (0.0001, 0.5)
    """
    return trigger if shape[0] == 0.0 else trigger + shape[0] * math.exp(-shape[1] * t)


def quiet_edge(diff, own, other, deadband):
    """Return True when ``max_k |diff[k]| <= deadband * max(max_k |own[k]|, max_k |other[k]|)``."""
    scale = max(max((abs(a) for a in own), default=0.0), max((abs(b) for b in other), default=0.0))
    return max((abs(d) for d in diff), default=0.0) <= deadband * scale


def moved(x, sent, trigger):
    """Return True when ``max_k |x[k] - sent[k]| > trigger * max_k |sent[k]|``.

    Examples
    --------
    >>> moved([1.0, 2.0], [1.0, 2.0], 0.1), moved([1.0, 2.3], [1.0, 2.0], 0.1)
    (False, True)
    """
    change = max((abs(a - b) for a, b in zip(x, sent)), default=0.0)
    scale = max((abs(b) for b in sent), default=0.0)
    return change > trigger * scale


class SparseNode(Node):
    """One sensor of a sparse form: its local term, its public copy, its neighbours' copies and flows.

    Parameters
    ----------
    phi : sequence of float
        The local term (the state starts there).
    trigger : float
        ``network.trigger``.
    codec : object or None
        The compressor (:func:`consensus.network.compress.parse_compress`), None: float64.
    feedback : bool
        Error feedback: a message is the compressed change of the state, not the state.
    shape : tuple of float
        ``(trigger_initial, trigger_decay, deadband)`` (:data:`SHAPE_KEYS`).
    """

    __slots__ = ("phi", "public", "copies", "flows", "trigger", "codec", "feedback", "shape", "rounds")

    def __init__(self, phi, trigger, codec=None, feedback=True, shape=(0.0, 0.0, 0.0)):
        self.phi = list(phi)
        self.x = list(phi)
        self.public = [0.0] * len(self.phi)
        self.copies, self.flows, self.trigger = {}, {}, float(trigger)
        self.codec, self.feedback, self.shape, self.rounds = codec, feedback, tuple(shape), 0

    def inject(self, phi_new, phi_old):
        phi = self.phi
        self.phi = list(phi_new) if len(phi_new) == len(phi) else list(phi_new) + phi[len(phi_new):]

    def message(self, r, hood):
        """Return ``x_i`` (now the public copy), or its compressed change; None when it has not moved."""
        x, public, codec = self.x, self.public, self.codec
        trigger, self.rounds = level(self.trigger, self.shape, self.rounds), self.rounds + 1
        if (trigger > 0.0 or codec is None) and not moved(x, public, trigger):
            return None
        if codec is None:
            self.public = list(x)
            return self.public
        if not self.feedback:
            packed = Packed(codec.encode(x))
            self.public = codec.decode(packed.data, len(x))
            return packed
        packed = Packed(codec.encode([a - b for a, b in zip(x, public)]))
        self.public = [a + b for a, b in zip(public, codec.decode(packed.data, len(x)))]
        return packed

    def _copy(self, j, got, zeros):
        """Return neighbour ``j``'s copy after its message ``got`` (the state, or compressed bytes)."""
        if self.codec is None:
            return list(got)
        change = self.codec.decode(got.data, len(zeros))
        if not self.feedback:
            return change
        return [a + b for a, b in zip(self.copies.get(j, zeros), change)]

    def update(self, r, hood, received):
        copies, flows, own = self.copies, self.flows, self.public
        zeros = [0.0] * len(own)  # a neighbour's copy before its first message
        deadband = self.shape[2]
        for j, w, got in zip(hood.ids, hood.weights, received):
            if got is not None:
                copies[j] = self._copy(j, got, zeros)
            other = copies.get(j, zeros)
            diff = [a - b for a, b in zip(own, other)]
            if deadband > 0.0 and quiet_edge(diff, own, other, deadband):
                step = [0.0] * len(diff)
            else:
                step = [w * d for d in diff]
            before = flows.get(j)
            flows[j] = step if before is None else [f + s for f, s in zip(before, step)]
        x = self.phi
        for j in sorted(flows):
            x = [a - b for a, b in zip(x, flows[j])]
        self.x = x

    def forget(self, j):
        """Neighbour ``j`` left: drop its copy and the edge's flow (its state follows at the next update).

        Its neighbours all drop their ``f_ji`` at the same step, so ``sum_i x_i = sum_i phi_i``
        holds over the sensors that stay (``f_ij = -f_ji`` on every edge that remains).
        """
        self.copies.pop(j, None)
        self.flows.pop(j, None)


class SparseEstimator(Estimator):
    """The sparse form of an estimator that declares ``sparse_rounds`` (see the module).

    Its capabilities are the estimator's, except: one message for all neighbours (or a
    skip), sent before the move; under ``[faults]`` it survives departures (both ends of
    an edge drop its flow and copies, :meth:`SparseNode.forget`) but not lost messages
    (a copy a neighbour missed would stay wrong on one end of its edge).
    """

    per_neighbour = False
    sends_before_move = True
    skips_rounds = True
    survives_loss = False

    def __init__(self, inner, trigger, codec=None, feedback=True, shape=(0.0, 0.0, 0.0)):
        self.inner, self.trigger, self.codec, self.feedback = inner, float(trigger), codec, feedback
        self.shape = tuple(float(v) for v in shape)
        self.name = inner.name
        self.weights = inner.weights
        self.survives_departures = inner.survives_departures
        self.runs_with_faults = inner.runs_with_faults
        self.options = inner.options
        #: Its runs with ``[faults]`` on arrays (the plain ones are :attr:`batched_run`'s).
        self.batched = "consensus.vectorized.sparse_batch:SparseBatch"
        self.batched_run = "consensus.vectorized.sparse:run_sparse"

    def options_of(self, net):
        return self.inner.options_of(net)

    def batched_options(self, net):
        return {"trigger": self.trigger, "survivors": self.survives_departures, "codec": self.codec,
                "feedback": self.feedback, "shape": self.shape}

    def node(self, setup, params, i, phi):
        return SparseNode(phi, self.trigger, self.codec, self.feedback, self.shape)

    def batch(self, setup, params, phi, net):
        return self.batched_form()(phi, net, self.trigger, self.codec, self.feedback, self.shape)

    def __repr__(self):
        codec = "none" if self.codec is None else self.codec.name
        return f"<estimator {self.name!r}, trigger {self.trigger:g}, compress {codec}>"


def sparse_settings(net):
    """Return ``(trigger, codec, shape)`` of a resolved ``[network]`` table (0, None, zeros when absent)."""
    trigger = float(net.get("trigger", 0.0) or 0.0)
    shape = tuple(float(net.get(key, 0.0) or 0.0) for key in SHAPE_KEYS)
    return trigger, parse_compress(net.get("compress", "none")), shape


def sparse_form(estimator, net):
    """Return the estimator a resolved ``[network]`` table runs: its sparse form with a
    ``trigger > 0`` or a ``compress`` other than ``"none"``, else the estimator itself
    (under ``faults.loss``: :func:`consensus.estimators.sparse_loss.lossy_form`)."""
    trigger, codec, shape = sparse_settings(net)
    if trigger <= 0.0 and codec is None:
        return estimator
    if not estimator.sparse_rounds:
        key = "network.trigger" if trigger > 0.0 else "network.compress"
        raise ValueError(f"{key}: estimator {estimator.name!r} has no event-triggered or compressed form")
    return SparseEstimator(estimator, trigger, codec, bool(net.get("error_feedback", True)), shape)
