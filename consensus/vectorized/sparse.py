"""The event-triggered form on arrays: :mod:`consensus.estimators.sparse`, every sensor at once.

Every sensor's public copy ``xhat_i`` is a row; without faults every message arrives, so
the copy a neighbour holds of ``i`` is ``xhat_i`` itself. A round: the sensors whose state
moved by more than the trigger (:func:`consensus.estimators.sparse.moved`, the same
comparisons on rows) make it their public copy; every directed edge ``e = (i, j)``
accumulates ``f_e <- f_e + w_ij (xhat_i - xhat_j)``; then ``x_i = phi_i - f_e1 - f_e2 - ...``
subtracted one neighbour slot at a time, neighbours increasing. The same floating-point
operations in the same order as the per-sensor nodes, so positions and ``G_hat`` are the
reference engine's bits; the measures are taken from ``G = sum_i phi_i``, as the other
batched forms.
"""

import numpy as np

from consensus.estimators.base import Hood
from consensus.estimators.sparse import level
from consensus.faults.runs import FaultHistory, consensus_errors
from consensus.network.graphs import sensor_weights
from consensus.network.compress import Packed
from consensus.network.traffic import message_bytes
from consensus.problem.law import Law
from consensus.problem.placement import V_I
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from consensus.vectorized.network import edges_of
from consensus.vectorized.record import Recorder, check_every, run_bound
from consensus.vectorized.runs import _placement, _steps

__all__ = ["run_sparse"]


def _edge_weights(graph, edges, weights, survivors):
    """Return ``w_ij`` of every directed edge, from the hoods the per-sensor engines build."""
    n = edges.n
    if survivors:  # Metropolis from the degrees heard: everyone's, without faults
        degree = edges.degree
        hoods = [Hood.heard(i, {int(j): int(degree[j]) for j in graph.neighbors(i)}) for i in range(n)]
    else:
        hoods = [Hood.of(i, w_ii, w) for i, (w_ii, w) in enumerate(sensor_weights(graph, weights))]
    out = np.empty(len(edges.row))
    for i, hood in enumerate(hoods):
        out[edges.indptr[i]:edges.indptr[i + 1]] = hood.weights  # neighbours increasing, as the edges
    return out


def run_sparse(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
               weights: str = "metropolis", tolerance: float = 0.0, every: int = 1, trigger: float = 0.0,
               survivors: bool = False, codec=None, feedback: bool = True, shape=(0.0, 0.0, 0.0)):
    """Return the history of the event-triggered form (``network.trigger``), every sensor at once.

    Same arguments as :func:`consensus.vectorized.run_distributed`, plus ``trigger``
    (``network.trigger`` > 0) and ``survivors`` (the estimator survives departures: a
    :class:`~consensus.faults.runs.FaultHistory` is returned, as the reference engine's,
    and the weights are Metropolis from the degrees heard), ``codec`` and ``feedback``
    (``network.compress`` and ``network.error_feedback``: each sender's row is compressed by
    the same calls as the per-sensor node's), ``shape`` (``network.trigger_initial``,
    ``trigger_decay``, ``deadband``: :data:`consensus.estimators.sparse.SHAPE_KEYS`). The history's ``messages_sent`` and
    ``bytes_sent`` count every message (:func:`consensus.network.traffic.message_bytes`: a
    skipped one is an empty message).
    """
    s, steps = _placement(s0, law), _steps(steps)
    n, d = s.shape
    edges = edges_of(graph, n)
    row, col, degree = edges.row, edges.col, edges.degree
    w = _edge_weights(graph, edges, weights, survivors)[:, None]
    arrays, bound = LawArrays.of(law), run_bound(law)
    skip = message_bytes(None)
    g, _ = local_bearings(s.T, arrays.p)
    phi = local_phi(g, arrays.c2)
    x, public, flows = phi.copy(), np.zeros_like(phi), None
    slots = [(np.flatnonzero(degree > k), edges.indptr[:-1][degree > k] + k) for k in range(int(degree.max(initial=0)))]
    rec = Recorder(steps, check_every(every), s.shape, True, box=True)
    sent, sent_bytes, errors = [0], [0], []
    row_k = _record(rec, 0, s, x, phi, law, bound, errors)
    for k in range(1, steps + 1):
        if tolerance > 0 and row_k[1] < tolerance and row_k[2] < tolerance:
            break
        s = local_move(arrays, s.T, n * x).T
        g, _ = local_bearings(s.T, arrays.p)
        phi = local_phi(g, arrays.c2)
        payload = 0
        for sub in range(int(rounds_per_step)):
            t = (k - 1) * int(rounds_per_step) + sub
            public, size, count = _publish(x, public, level(trigger, shape, t), codec, feedback)
            payload += size + (n - count) * skip
            step = w * _deadband(public, row, col, shape[2])
            flows = step if flows is None else flows + step
            x = phi.copy()
            for who, e in slots:
                x[who] = x[who] - flows[e]
        rounds = int(rounds_per_step) * n
        sent.append(sent[-1] + rounds)
        sent_bytes.append(sent_bytes[-1] + payload)
        row_k = _record(rec, k, s, x, phi, law, bound, errors)
        if rec.left is not None:
            break
    out = _history(rec, errors, survivors, n)
    out.messages_sent = np.array(sent[:len(out.objective)], dtype=np.int64)
    out.bytes_sent = np.array(sent_bytes[:len(out.objective)], dtype=np.int64)
    return out


def _publish(x, public, trigger, codec, feedback):
    """Return every sensor's public copy after a round, the bytes of the messages sent, and how many."""
    if codec is None or trigger > 0.0:
        change = np.max(np.abs(x - public), axis=1, initial=0.0)
        scale = np.max(np.abs(public), axis=1, initial=0.0)
        send = change > trigger * scale
    else:
        send = np.ones(len(x), dtype=bool)
    if codec is None:
        count = int(send.sum())
        return np.where(send[:, None], x, public), message_bytes(list(x[0])) * count, count
    public, size, width = public.copy(), 0, x.shape[1]
    for i in np.flatnonzero(send):
        packed = Packed(codec.encode(x[i] - public[i] if feedback else x[i]))
        change = np.array(codec.decode(packed.data, width))
        public[i] = public[i] + change if feedback else change
        size += message_bytes(packed)
    return public, size, int(send.sum())


def _deadband(public, row, col, deadband):
    """Return ``xhat_i - xhat_j`` of every directed edge, zero where the two copies are within the deadband."""
    diff = public[row] - public[col]
    if deadband <= 0.0:
        return diff
    scale = np.max(np.abs(public), axis=1, initial=0.0)
    quiet = np.max(np.abs(diff), axis=1, initial=0.0) <= deadband * np.maximum(scale[row], scale[col])
    return np.where(quiet[:, None], 0.0, diff)


def _record(rec, k, s, x, phi, law, bound, errors):
    n, d = s.shape
    G = phi.sum(axis=0).reshape(d, d)
    G_hat = (n * x).reshape(n, d, d)
    row = (V_I(G), float(np.sum(G * G)) - bound, law.potential.value(s))
    errors.append(consensus_errors(G_hat, G, np.ones(n, dtype=bool)))
    rec.add(k, s, G_hat, row)
    return row


def _history(rec, errors, survivors, n):
    if not survivors:
        return rec.history(consensus=np.array(errors))
    positions, G_hat, stored = rec.arrays()
    obj, err, v_e = rec.columns()
    out = FaultHistory(positions, obj, err, v_e, G_hat, stored_steps=stored,
                       alive=np.ones((len(obj), n), dtype=bool), consensus_error=np.array(errors))
    if rec.left is not None:
        out.diverged_at, out.diverged_what = rec.left
    return out
