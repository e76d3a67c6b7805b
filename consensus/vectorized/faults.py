"""The distributed law with faults on arrays: :func:`consensus.faults.runs.run_with_faults`, every sensor at once.

The rounds are the estimator's batched form (:class:`~consensus.estimators.batch.Batch`:
:class:`~consensus.estimators.dac.DacBatch`, :class:`~consensus.estimators.flow.FlowBatch`)
over the network side on arrays, :class:`~consensus.vectorized.batched.BatchedRounds`: the
state of every link lives on the directed edges ``e = (i, j)`` of
:class:`~consensus.vectorized.network.Edges` (sensor ``i``'s view of neighbour ``j``), a
message of (step, round) from ``j`` to ``i`` is lost when
``loss_draw(seed, i, j, step, round) < loss`` (the same stateless draws, on arrays), the
weights are Metropolis from the degrees heard, and a departure takes the sensor's edges
out of every sum, as the reference forgets its tables. Each sum runs in the reference's
order (own term, then neighbours increasing), so positions and ``G_hat`` are the
reference's bits. With estimator flow, every sensor alive and no loss, the move and the
rounds run in the compiled passes of :mod:`consensus.vectorized.compiled.fused_flow`.
"""

import numpy as np

from consensus.estimators.base import Estimator, Setup
from consensus.estimators.registry import available, get as get_estimator
from consensus.faults.runs import FaultHistory, consensus_errors, survivor_bound
from consensus.problem.law import Law
from consensus.problem.local import at_target
from consensus.problem.placement import V_I
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from consensus.vectorized.batched import BatchedRounds, setup_of
from consensus.vectorized.compiled.fused_flow import flow_kernel_for
from consensus.vectorized.network import edges_of
from consensus.vectorized.record import Recorder, check_every
from consensus.vectorized.runs import _placement, _steps

__all__ = ["run_flow", "run_with_faults"]


def run_with_faults(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
                    estimator: str = "flow", departures: dict | None = None, loss: float = 0.0,
                    seed: int = 0, tolerance: float = 0.0, every: int = 1) -> FaultHistory:
    """Return the :class:`~consensus.faults.runs.FaultHistory` of :func:`consensus.faults.runs.run_with_faults`.

    Same arguments (``estimator``: a name or the estimator itself; ``departures``: sensor
    -> the step from which it takes no part; ``loss``: probability that one message is lost;
    ``seed``: root of the loss draws), plus ``every`` (store positions and ``G_hat`` every
    ``every``-th step and at the last; ``alive`` and every measure stay per step). A batch
    that skips rounds (:mod:`consensus.vectorized.sparse_batch`) counts what it sends: the
    history's ``messages_sent`` and ``bytes_sent``.

    Raises
    ------
    consensus.network.graphs.GraphError
        If the survivors' graph is disconnected after a departure.
    """
    est = estimator if isinstance(estimator, Estimator) else (
        get_estimator(estimator) if estimator in available() else None)
    if est is None or not est.runs_with_faults or est.batched is None:
        names = [name for name in available() if get_estimator(name).runs_with_faults and get_estimator(name).batched]
        raise ValueError(f"estimator: expected {' or '.join(repr(name) for name in names)}, got {estimator!r}")
    s, steps = _placement(s0, law), _steps(steps)
    swarm = _Swarm(law, s, graph, est, float(loss), int(seed))
    rec = Recorder(steps, check_every(every), s.shape, True, box=True)
    alive = [swarm.alive.copy()]
    row = swarm.record(rec, 0)
    departures = dict(departures or {})
    traffic = getattr(swarm.net.batch, "traffic", None)  # a batch that counts what it sends (skips)
    for k in range(steps):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        for i in sorted(i for i, when in departures.items() if when == k):
            swarm.depart(i)
        swarm.step(k, int(rounds_per_step))
        alive.append(swarm.alive.copy())
        row = swarm.record(rec, k + 1)
        if traffic is not None:
            traffic.close_step()
        if rec.left is not None:
            break
    return recorded(rec, alive, swarm.lost, traffic)


def recorded(rec, alive, lost, traffic=None):
    """Return the :class:`~consensus.faults.runs.FaultHistory` of a recorder, who was alive at each step, the losses
    (and the messages and bytes a batch that counts its sends, ``traffic``, has counted)."""
    positions, G_hat, stored = rec.arrays()
    obj, err, v_e, cons = rec.columns()
    out = FaultHistory(positions, obj, err, v_e, G_hat, stored_steps=stored, alive=np.array(alive),
                       consensus_error=cons, lost=lost)
    if traffic is not None:
        out.messages_sent, out.bytes_sent = (a[:len(obj)] for a in traffic.arrays())
    if rec.left is not None:
        out.diverged_at, out.diverged_what = rec.left
    return out


def run_flow(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
             weights: str = "metropolis", tolerance: float = 0.0, every: int = 1) -> FaultHistory:
    """Run estimator "flow" without faults (the signature of :func:`run_distributed`, as ``agents.engines.reference_faults.run_flow``)."""
    return run_with_faults(law, s0, graph, steps, rounds_per_step=rounds_per_step, estimator="flow",
                           tolerance=tolerance, every=every)


class _Swarm:
    """Every sensor's position and local term, and its estimator's batch over the rounds (see the module)."""

    def __init__(self, law, s, graph, estimator, loss, seed, links=None, spacing=None):
        self.law, self.arrays, self.spacing, self.links = law, LawArrays.of(law), spacing, links
        n, d = s.shape
        self.s = s
        g, _ = local_bearings(s.T, self.arrays.p)
        self.phi = local_phi(g, self.arrays.c2)
        fast = (links is not None or estimator.batched_form().fast) and loss <= 0.0
        self.kernel = flow_kernel_for(self.arrays, n) if fast else None     # the compiled move and rounds
        if links is None:
            self.edges = graph if hasattr(graph, "reverse") else edges_of(graph, n)
            setup = setup_of(self.edges, d, robust=True)
            self.net = BatchedRounds(estimator, self.edges, setup, estimator.prepare(setup), self.phi, loss=loss,
                                     seed=seed, compiled=self.kernel is not None)
        else:                                   # range links (consensus.vectorized.range_runs)
            from consensus.vectorized.range_rounds import RangeRounds

            setup = Setup(n=n, dim=d, edges=(), weights="metropolis", rounds_per_step=1, robust=True)
            self.net = RangeRounds(estimator, links, setup, estimator.prepare(setup), self.phi, loss=loss, seed=seed,
                                   compiled=self.kernel is not None)
            self.edges = self.net.edges
        self.alive = self.net.alive
        self._rebuild()

    def _rebuild(self):
        """Recompute what the measures take from who is alive: the bound, the potential, the laws."""
        self.idx = idx = self.net.idx
        self.k0_bound = survivor_bound(self.law.c[idx], self.s.shape[1])[1]
        self.potential = self.law.potential.restrict(idx)
        a = self.arrays
        self.own = LawArrays(a.p, a.c2[idx], a.kc[idx], a.h, a.k_I, a.k_E, self.potential)

    @property
    def lost(self):
        return self.net.lost

    def depart(self, k):
        try:
            self.net.depart(k)
        finally:
            self._rebuild()

    def step(self, k, m):
        idx, batch = self.idx, self.net.batch
        fused = getattr(self.net, "fused_step", None)
        if fused is not None and m >= 1 and self.spacing is None and self.kernel is not None:
            done = fused(self.kernel, self.s, self.phi)     # the move and round 0 in one pass, or None
            if done is not None:
                s, phi_new, x, bad, rn = done
                if bad >= 0:
                    raise at_target(rn)
                self.s, batch.x = s, x
                batch.inject(phi_new, self.phi)
                for r in range(1, m):
                    self.net.round(k, r)
                self.phi = phi_new
                return
        if self.kernel is not None and len(idx) == self.edges.n:
            s, phi_new, bad, rn = self.kernel.move(self.s, batch.x)
            if bad >= 0:
                raise at_target(rn)
        else:
            s = self.s.copy()
            s[idx] = local_move(self.own, self.s[idx].T, len(idx) * batch.x[idx]).T
            g, _ = local_bearings(s[idx].T, self.own.p)
            phi_new = self.phi.copy()
            phi_new[idx] = local_phi(g, self.own.c2)
        if self.spacing is not None:
            phi_new = self._spaced(s, phi_new)
        self.s = s
        batch.inject(phi_new, self.phi)
        for r in range(m):
            self.net.round(k, r)
        self.phi = phi_new

    def _spaced(self, s, phi_new):
        """Apply the spacing filter (:class:`consensus.problem.spacing.Spacing`) to the moves in ``s``, in place.

        Sensor by sensor, as the reference engine does: from its position at the start of the
        step and its neighbours' in the step's links (increasing id), in Python floats, so the
        bits are the reference's; the local terms of the sensors whose move it changed are
        computed anew from their filtered positions. Returns the local terms.
        """
        start, pairs, alive = self.s, self.links.pairs, self.alive
        nbrs = {}
        for i, j in pairs[alive[pairs[:, 0]] & alive[pairs[:, 1]]].tolist():
            nbrs.setdefault(i, []).append(j)
            nbrs.setdefault(j, []).append(i)
        changed = []
        for i in self.idx.tolist():
            s_i, moved = tuple(start[i].tolist()), tuple(s[i].tolist())
            kept = self.spacing.apply(i, s_i, moved, [tuple(start[j].tolist()) for j in sorted(nbrs.get(i, ()))])
            if kept is not moved:
                s[i] = kept
                changed.append(i)
        if changed:
            rows = np.array(changed)
            g, _ = local_bearings(s[rows].T, self.arrays.p)
            phi_new = phi_new.copy()
            phi_new[rows] = local_phi(g, self.arrays.c2[rows])
        return phi_new

    def record(self, rec, k):
        """Record step ``k`` (measures over the survivors, as :func:`consensus.faults.runs.fault_history`)."""
        idx, d = self.idx, self.s.shape[1]
        everyone = len(idx) == self.edges.n                  # then views: the same numbers, no copies
        phi, s = (self.phi, self.s) if everyone else (self.phi[idx], self.s[idx])
        x, m = self.net.batch.x, len(idx)
        if self.links is not None and self.kernel is not None and everyone and x.shape[1] == 9:
            from consensus.vectorized.compiled.range_rounds import column_sums, consensus_error

            G = column_sums(phi).reshape(d, d)          # numpy's phi.sum(axis=0), to the bit
            cons = consensus_error(m, x, G)             # the same bits, one pass; G_hat written only when stored
            G_hat = lambda out: np.multiply(m, x.reshape(out.shape), out=out)  # noqa: E731
        else:
            G = phi.sum(axis=0).reshape(d, d)
            G_hat = (m * x).reshape(-1, d, d)
            cons = consensus_errors(G_hat, G, self.alive)
        row = (V_I(G), float(np.sum(G * G)) - self.k0_bound, self.potential.value(s), cons)
        rec.add(k, self.s, G_hat, row)
        return row
