"""Event-triggered and compressed rounds that survive lost messages: running sums of the public copies.

The event-triggered form of :mod:`consensus.estimators.sparse` adds
``w_ij (xhat_i - xhat_j)`` to each edge's flow every round, from the copies both ends
hold. A lost message leaves the receiver with an old copy; the two ends then add
different numbers and ``f_ij = -f_ji`` is broken for good, whatever comes later. Under
``faults.loss`` the form keeps the flow as a difference of **running sums** instead (as
the running-sum consensus of Hadjicostis et al. and estimator "flow" do): sensor ``i``
keeps ``B_i = sum_t xhat_i(t)``, the sum over its rounds of its public copy, and

    f_ij = w_ij (B_i - Bhat_j),        x_i = phi_i - sum_j f_ij

(neighbours in increasing order), ``Bhat_j`` its estimate of ``B_j``. A message is the
absolute ``[xhat_i, B_i, flag]`` (2 d*d + 1 numbers), sent when the state moved by more
than the trigger (:func:`consensus.estimators.sparse.moved`, shaped by
``trigger_initial`` and ``trigger_decay``), or when asked (below); otherwise a skip. A
receiver sets ``Bhat_j = B_j`` and its copy to ``xhat_j`` on a message; on a skip, and on a
lost message, it adds its copy, ``Bhat_j <- Bhat_j + xhat_j``: the same additions as the
sender's while it skips, so ``Bhat_j = B_j`` to the bit until a message is missed.

A lost message is told from a skip (the rounds are synchronous: a skip arrives, empty;
a lost message does not: :data:`~consensus.estimators.base.MISSED`). The receiver then
holds a copy it cannot trust and says so: its next messages carry ``flag = 1`` (it sends
one each round while it does), and a sensor that receives a flagged message sends its
``[xhat, B]`` in the next round, moved or not. The first of those that arrives sets
``Bhat`` right again, absolute, so every error the lost message made in the flows is gone
at once: once messages arrive again, within three rounds both ends hold ``Bhat = B`` to the
bit, ``f_ij = -f_ji`` to the bit and ``sum_i x_i = sum_i phi_i`` (over the sensors in the
run) to the round-off of the sums. Nothing is acknowledged, so no agreement is waited for:
a resend is asked while a copy is in doubt and stops when a message comes.

With a compressor (``network.compress``) a sensor that moved and is asked for nothing sends
the compressed change ``C(x_i - xhat_i)`` as the plain sparse form does (``C(x_i)`` without
error feedback), and sender and receivers add its decoding to the copy, then the copy to the
running sum: ``Bhat_j = B_j`` to the bit as long as nothing is missed. A compressed change
does not end a doubt (it is relative to a copy the receiver may not have): only the absolute
``[xhat_i, B_i, flag]`` does, which a sensor sends, with ``xhat_i = x_i``, whenever it is asked
or in doubt. So compression saves bytes while messages arrive and the repair is the same.

The edge weights are Metropolis weights of the degrees the graph had at the start,
``w_ij = 1 / (1 + max(d_i, d_j))``, for the whole run: the two ends never disagree on a
weight (degrees heard through lost messages would), and after a departure the weights of
the edges that remain are still symmetric and sum to at most 1, the rest on the own term.
The trigger's deadband keeps increments, not sums, and does not run under loss.
"""

from consensus.estimators.base import MISSED, Node
from consensus.estimators.sparse import SparseEstimator, level, moved, sparse_form, sparse_settings
from consensus.network.compress import Packed

__all__ = ["LossySparseEstimator", "LossySparseNode", "lossy_form", "start_weights"]


def lossy_form(estimator, net):
    """Return the estimator a resolved ``[network]`` table runs under ``faults.loss``: the form of
    running sums with a trigger or a compressor (see the module), else the estimator itself.

    Raises
    ------
    ValueError
        Naming the key, for sparse rounds that do not survive loss: an estimator that does not
        survive loss, a deadband.
    """
    form = sparse_form(estimator, net)
    if form is estimator:
        return estimator
    trigger, codec, shape = sparse_settings(net)
    refusal = _refusal(estimator, trigger, shape)
    if refusal:
        raise ValueError(refusal)
    return LossySparseEstimator(estimator, trigger, shape, codec, bool(net.get("error_feedback", True)))


def _refusal(estimator, trigger, shape):
    """Return the one-line refusal of sparse rounds under ``faults.loss`` that do not survive it, or ''."""
    if not estimator.survives_loss:
        key = "network.trigger" if trigger > 0.0 else "network.compress"
        return (f"{key}: event-triggered and compressed rounds under faults.loss run with an estimator that "
                f"survives loss ('flow'), not {estimator.name!r}; use network.estimator = 'flow' or "
                "remove faults.loss")
    if shape[2] > 0.0:
        return ("network.deadband: the deadband does not run with faults.loss > 0 (under loss the flows are "
                "running sums, not increments); remove network.deadband or faults.loss")
    return ""


def start_weights(i, edges):
    """Return ``{j: 1 / (1 + max(d_i, d_j))}`` of sensor ``i``'s neighbours at the start.

    ``edges`` are the graph's ``(a, b)`` pairs, the degrees ``d`` theirs.
    """
    degree, nbrs = {}, []
    for a, b in edges:
        degree[a], degree[b] = degree.get(a, 0) + 1, degree.get(b, 0) + 1
        if i in (a, b):
            nbrs.append(b if a == i else a)
    return {j: 1.0 / (1.0 + max(degree[i], degree[j])) for j in sorted(nbrs)}


class LossySparseNode(Node):
    """One sensor of the event-triggered form under loss: its public copy and running sum, its
    neighbours' copies and running sums, which of them it doubts, and whether it was asked to resend."""

    __slots__ = ("phi", "public", "total", "copies", "sums", "doubt", "asked", "trigger", "shape", "rounds",
                 "w", "codec", "feedback")

    def __init__(self, phi, trigger, weights, shape=(0.0, 0.0, 0.0), codec=None, feedback=True):
        self.phi = list(phi)
        self.x = list(phi)
        zeros = [0.0] * len(self.phi)
        self.public, self.total = zeros, zeros
        self.copies, self.sums = {j: zeros for j in weights}, {j: zeros for j in weights}
        self.doubt, self.asked, self.w = set(), False, dict(weights)
        self.trigger, self.shape, self.rounds = float(trigger), tuple(shape), 0
        self.codec, self.feedback = codec, feedback

    def inject(self, phi_new, phi_old):
        phi = self.phi
        self.phi = list(phi_new) if len(phi_new) == len(phi) else list(phi_new) + phi[len(phi_new):]

    def message(self, r, hood):
        """Return ``[xhat_i, B_i, flag]`` when the state moved or a resend was asked (with a compressor:
        the compressed change when it moved, ``[xhat_i, B_i, flag]`` when asked), else None."""
        trigger, self.rounds = level(self.trigger, self.shape, self.rounds), self.rounds + 1
        doubt = bool(self.doubt)
        forced, self.asked = self.asked or doubt, False
        if self.codec is not None and not forced:
            return self._compressed(trigger)
        change = moved(self.x, self.public, trigger) if self.codec is None else True
        if change:
            self.public = list(self.x)
        self.total = [a + b for a, b in zip(self.total, self.public)]
        return [*self.public, *self.total, 1.0 if doubt else 0.0] if change or forced else None

    def _compressed(self, trigger):
        """Return the compressed change (or state) when the state moved, as the plain sparse node, else None."""
        x, public, codec = self.x, self.public, self.codec
        packed = None
        if trigger <= 0.0 or moved(x, public, trigger):
            packed = Packed(codec.encode([a - b for a, b in zip(x, public)] if self.feedback else x))
            change = codec.decode(packed.data, len(x))
            self.public = [a + b for a, b in zip(public, change)] if self.feedback else change
        self.total = [a + b for a, b in zip(self.total, self.public)]
        return packed

    def update(self, r, hood, received):
        copies, sums, size = self.copies, self.sums, len(self.phi)
        for j, got in zip(hood.ids, received):
            if isinstance(got, Packed):  # a compressed change: the copy follows it, the doubt stays
                change = self.codec.decode(got.data, size)
                copies[j] = [a + b for a, b in zip(copies[j], change)] if self.feedback else change
                sums[j] = [a + b for a, b in zip(sums[j], copies[j])]
            elif got is None or got is MISSED:  # a skip, or a message that did not come: the copy goes on
                sums[j] = [a + b for a, b in zip(sums[j], copies[j])]
                if got is MISSED:
                    self.doubt.add(j)
            else:
                copies[j], sums[j] = list(got[:size]), list(got[size:2 * size])
                self.doubt.discard(j)
                if got[2 * size] != 0.0:
                    self.asked = True
        x, total = self.phi, self.total
        for j in sorted(sums):
            w = self.w[j]
            x = [a - w * (b - c) for a, b, c in zip(x, total, sums[j])]
        self.x = x

    def forget(self, j):
        for table in (self.copies, self.sums):
            table.pop(j, None)
        self.doubt.discard(j)


class LossySparseEstimator(SparseEstimator):
    """The event-triggered and compressed form that survives lost messages (see the module), for an
    estimator that :attr:`~consensus.estimators.base.Estimator.survives_loss`."""

    survives_loss = True
    hears_losses = True

    def __init__(self, inner, trigger, shape=(0.0, 0.0, 0.0), codec=None, feedback=True):
        super().__init__(inner, trigger, codec, feedback, shape)
        self.batched = "consensus.vectorized.sparse_batch:LossyBatch"

    def round_size(self, dim):
        """Return the numbers of an uncompressed round message: ``xhat_i``, ``B_i`` and the flag."""
        return 2 * dim * dim + 1

    def node(self, setup, params, i, phi):
        return LossySparseNode(phi, self.trigger, start_weights(i, setup.edges), self.shape, self.codec,
                               self.feedback)

    def batch(self, setup, params, phi, net):
        return self.batched_form()(phi, net, self.trigger, self.shape, self.codec, self.feedback)
