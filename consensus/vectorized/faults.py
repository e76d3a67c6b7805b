"""The distributed law with faults on arrays: :func:`consensus.faults.runs.run_with_faults`, every sensor at once.

The state of every link lives on the directed edges ``e = (i, j)`` of
:class:`~consensus.vectorized.network.Edges` (sensor ``i``'s view of neighbour ``j``):
estimator "dac" keeps the last ``x_j`` that arrived, estimator "flow" the running sums
``A_ij`` it sent, the flows ``f_ij`` and the last degree heard from ``j``. A message of
(step, round) from ``j`` to ``i`` is lost when ``loss_draw(seed, i, j, step, round) < loss``
(the same stateless draws, on arrays). A departure takes the sensor's edges out of
every sum, as the reference forgets its tables. Each sum runs in the reference's order
(own term, then neighbours increasing) as one sparse product on the stack of the
per-sensor and per-edge terms, so positions and ``G_hat`` are the reference's bits.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from consensus.faults.runs import FaultHistory, consensus_errors, survivor_bound
from consensus.faults.loss import loss_draw
from consensus.network.graphs import GraphError
from consensus.problem.law import Law
from consensus.problem.local import at_target
from consensus.problem.placement import V_I
from consensus.vectorized.arith import LawArrays, local_bearings, local_move, local_phi
from consensus.vectorized.compiled.fused_flow import flow_kernel_for
from consensus.vectorized.network import diagonal_first, edges_of, weights_of
from consensus.vectorized.record import Recorder, check_every
from consensus.vectorized.runs import _placement, _steps

__all__ = ["run_flow", "run_with_faults"]


def run_with_faults(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
                    estimator: str = "flow", departures: dict | None = None, loss: float = 0.0,
                    seed: int = 0, tolerance: float = 0.0, every: int = 1) -> FaultHistory:
    """Return the :class:`~consensus.faults.runs.FaultHistory` of :func:`consensus.faults.runs.run_with_faults`.

    Same arguments (``departures``: sensor -> the step from which it takes no part;
    ``loss``: probability that one message is lost; ``seed``: root of the loss draws),
    plus ``every`` (store positions and ``G_hat`` every ``every``-th step and at the last;
    ``alive`` and every measure stay per step).

    Raises
    ------
    consensus.network.graphs.GraphError
        If the survivors' graph is disconnected after a departure.
    """
    if estimator not in ("flow", "dac"):
        raise ValueError(f"estimator: expected 'flow' or 'dac', got {estimator!r}")
    s, steps = _placement(s0, law), _steps(steps)
    swarm = _Swarm(law, s, graph, estimator, float(loss), int(seed))
    rec = Recorder(steps, check_every(every), s.shape, True, box=True)
    alive = [swarm.alive.copy()]
    row = swarm.record(rec, 0)
    departures = dict(departures or {})
    for k in range(steps):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        for i in sorted(i for i, when in departures.items() if when == k):
            swarm.depart(i)
        swarm.step(k, int(rounds_per_step))
        alive.append(swarm.alive.copy())
        row = swarm.record(rec, k + 1)
        if rec.left is not None:
            break
    positions, G_hat, stored = rec.arrays()
    obj, err, v_e, cons = rec.columns()
    out = FaultHistory(positions, obj, err, v_e, G_hat, stored_steps=stored, alive=np.array(alive),
                       consensus_error=cons, lost=swarm.lost)
    if rec.left is not None:
        out.diverged_at, out.diverged_what = rec.left
    return out


def run_flow(law: Law, s0: np.ndarray, graph, steps: int, *, rounds_per_step: int = 1,
             weights: str = "metropolis", tolerance: float = 0.0, every: int = 1) -> FaultHistory:
    """Run estimator "flow" without faults (the signature of :func:`run_distributed`, as ``agents.engines.reference_faults.run_flow``)."""
    return run_with_faults(law, s0, graph, steps, rounds_per_step=rounds_per_step, estimator="flow",
                           tolerance=tolerance, every=every)


class _Swarm:
    """Every sensor's state and every link's (see the module docstring)."""

    def __init__(self, law, s, graph, estimator, loss, seed):
        self.law, self.arrays, self.estimator = law, LawArrays.of(law), estimator
        self.loss, self.seed, self.lost = loss, seed, 0
        n, d = s.shape
        self.edges = graph if hasattr(graph, "reverse") else edges_of(graph, n)
        E = len(self.edges.row)
        self.s, self.alive, self.live = s, np.ones(n, dtype=bool), np.ones(E, dtype=bool)
        g, _ = local_bearings(s.T, self.arrays.p)
        self.phi = local_phi(g, self.arrays.c2)
        self.x = self.phi
        self.link = np.zeros((E, d * d))        # dac: last x_j received; flow: A_ij sent
        self.flows = np.zeros((E, d * d))       # flow: f_ij
        self.heard = np.zeros(E, dtype=bool)    # dac: some x_j has arrived
        self.deg_heard = self.edges.degree[self.edges.col].copy()
        self.kernel = flow_kernel_for(self.arrays, n) if estimator == "flow" and loss <= 0.0 else None
        self._rebuild()

    def _rebuild(self):
        """Recompute what depends on who is alive: degrees, weights, the summing matrices."""
        edges, live = self.edges, self.live
        self.degree = np.bincount(edges.row[live], minlength=edges.n)
        self.idx = np.flatnonzero(self.alive)
        self.k0_bound = survivor_bound(self.law.c[self.idx], self.s.shape[1])[1]
        self.potential = self.law.potential.restrict(self.idx)
        a = self.arrays
        self.own = LawArrays(a.p, a.c2[self.idx], a.kc[self.idx], a.h, a.k_I, a.k_E, self.potential)
        n, E = edges.n, len(edges.row)
        if self.estimator == "flow":
            self.M = diagonal_first(np.ones(n), edges, np.full(E, -1.0), live, offset=n)
        else:
            self._dac_matrix()

    def _dac_matrix(self):
        """The dac round's matrix: Metropolis weights from the degrees each sensor last heard."""
        edges, live = self.edges, self.live
        w_ii, w = weights_of(edges, "metropolis", self.degree, live, col_degree=self.deg_heard)
        self.M = diagonal_first(w_ii, edges, w, live, offset=edges.n)
        self._dac_degrees = self.deg_heard

    def depart(self, k):
        self.alive[k] = False
        self.live &= self.alive[self.edges.row] & self.alive[self.edges.col]
        self._rebuild()
        self._check_connected(k)

    def _check_connected(self, k):
        edges, live = self.edges, self.live
        adjacency = sp.csr_matrix((np.ones(int(live.sum())), (edges.row[live], edges.col[live])),
                                  shape=(edges.n, edges.n))
        sub = adjacency[self.idx][:, self.idx]
        parts, labels = connected_components(sub, directed=False)
        if parts > 1:
            groups = sorted(sorted(int(v) for v in self.idx[labels == c]) for c in range(parts))
            raise GraphError(f"the survivors' graph is disconnected after sensor {k} left: "
                             f"components {groups}")

    def step(self, k, m):
        if self.kernel is not None and len(self.idx) == self.edges.n:
            return self._compiled_step(m)
        idx = self.idx
        s = self.s.copy()
        s[idx] = local_move(self.own, self.s[idx].T, len(idx) * self.x[idx]).T
        g, _ = local_bearings(s[idx].T, self.own.p)
        phi_new = self.phi.copy()
        phi_new[idx] = local_phi(g, self.own.c2)
        self.s = s
        for r in range(m):
            arrived = self._arrivals(k, r)
            if self.estimator == "flow":
                self._flow_round(phi_new, arrived)
            else:
                self._dac_round(phi_new if r == 0 else None, arrived)
        self.phi = phi_new

    def _compiled_step(self, m):
        """Do :meth:`step` in the compiled passes (estimator flow, everyone alive, nothing lost)."""
        s, phi_new, bad, rn = self.kernel.move(self.s, self.x)
        if bad >= 0:
            raise at_target(rn)
        self.s = s
        for _ in range(m):
            self.x = self.kernel.round(self.edges, self.degree, self.deg_heard, self.link, self.flows, self.x,
                                       phi_new, self.M)
        self.phi = phi_new

    def _arrivals(self, k, r):
        edges, live = self.edges, self.live
        if self.loss <= 0.0:
            return live
        arrived = live & (loss_draw(self.seed, edges.row, edges.col, k, r) >= self.loss)
        self.lost += int(np.count_nonzero(live & ~arrived))
        return arrived

    def _flow_round(self, phi_new, arrived):
        edges, live = self.edges, self.live
        row = edges.row
        w = 1.0 / (1.0 + np.maximum(self.degree[row], self.deg_heard))
        sent, flows = self.link, self.flows          # changed in place: nobody else holds them
        sent[live] = sent[live] + w[live, None] * self.x[row[live]]
        flows[arrived] = sent[arrived] - sent[edges.reverse[arrived]]
        self.deg_heard = np.where(arrived, self.degree[edges.col], self.deg_heard)
        self._set_x(self.M @ np.concatenate([phi_new, flows]))

    def _dac_round(self, phi_new, arrived):
        edges = self.edges
        last = self.link                              # changed in place: nobody else holds it
        last[arrived] = self.x[edges.col[arrived]]
        self.heard = self.heard | arrived
        self.deg_heard = np.where(arrived, self.degree[edges.col], self.deg_heard)
        if not np.array_equal(self.deg_heard, self._dac_degrees):  # a neighbour's degree changed: new weights
            self._dac_matrix()
        received = np.where(self.heard[:, None], last, self.x[edges.row])
        x = self.M @ np.concatenate([self.x, received])
        self._set_x(x if phi_new is None else x + phi_new - self.phi)

    def _set_x(self, x):
        new = self.x.copy()
        new[self.idx] = x[self.idx]
        self.x = new

    def record(self, rec, k):
        """Record step ``k`` (measures over the survivors, as :func:`consensus.faults.runs.fault_history`)."""
        idx, d = self.idx, self.s.shape[1]
        everyone = len(idx) == self.edges.n                  # then views: the same numbers, no copies
        phi, s = (self.phi, self.s) if everyone else (self.phi[idx], self.s[idx])
        G = phi.sum(axis=0).reshape(d, d)
        G_hat = (len(idx) * self.x).reshape(-1, d, d)
        row = (V_I(G), float(np.sum(G * G)) - self.k0_bound, self.potential.value(s),
               consensus_errors(G_hat, G, self.alive))
        rec.add(k, self.s, G_hat, row)
        return row
