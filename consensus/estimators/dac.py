"""The distributed law: every sensor keeps ``G_hat_i = n x_i`` by dynamic average consensus.

Estimator ``"dac"`` (first-order dynamic average consensus), one gradient step k:

1. every sensor moves with the Euler step, using its own ``G_hat_i`` in place of G;
2. ``x_i <- sum_j w_ij x_j + phi_i(new) - phi_i(old)`` (the ``x_j`` of before the step);
3. ``m - 1`` further plain rounds ``x_i <- sum_j w_ij x_j``.

:class:`DacNode` is the estimator's per-sensor form (:data:`DAC` its declaration), the one
place of its arithmetic outside the vectorized engine: the reference engine runs it for
every sensor (:mod:`consensus.estimators.swarm`), each agent process for its own, on the
plain floats of :mod:`consensus.problem.local`, so the two engines agree to the last bit.
"""

import numpy as np

from consensus.estimators.base import Estimator, Node
from consensus.estimators.batch import Batch
from consensus.estimators.swarm import run_estimator
from consensus.problem.local import first_round_floats, first_round_stacked_floats, mix_floats

__all__ = ["DAC", "Dac", "DacBatch", "DacNode", "first_round", "move", "run_distributed"]


class DacNode(Node):
    """One sensor of estimator "dac": its state ``x_i`` (and, under faults, the last ``x_j`` heard).

    Round 0 is ``x_i <- w_ii x_i + sum_j w_ij x_j + phi_i(new) - phi_i(old)``, the others
    ``x_i <- w_ii x_i + sum_j w_ij x_j``, neighbours summed in increasing order. Under
    faults a lost message is replaced by the last ``x_j`` that arrived (``x_i`` if none
    has yet: the edge adds nothing that round).
    """

    __slots__ = ("_new", "_old", "last")

    def __init__(self, phi, robust):
        self.x = list(phi)
        self._new = self._old = None
        self.last = {} if robust else None

    def inject(self, phi_new, phi_old):
        self._new, self._old = phi_new, phi_old

    def update(self, r, hood, received):
        if self.last is not None:
            received = self._held(hood, received)
        weighted = zip(hood.weights, received)
        if r > 0:
            self.x = mix_floats(self.x, hood.w_ii, weighted)
        elif len(self._new) == len(self.x):
            self.x = first_round_floats(self.x, hood.w_ii, weighted, self._new, self._old)
        else:  # a stacked state: only G's block gets the change of phi_i
            self.x = first_round_stacked_floats(self.x, hood.w_ii, weighted, self._new, self._old)

    def shift(self, offset, new, old):
        x = self.x
        self.x = x[:offset] + [v + a - b for v, a, b in zip(x[offset:], new, old)]

    def _held(self, hood, received):
        last, x = self.last, self.x
        for j, value in zip(hood.ids, received):
            if value is not None:
                last[j] = value
        return [last.get(j, x) for j in hood.ids]

    def forget(self, j):
        if self.last is not None:
            self.last.pop(j, None)


def first_round(mixed, phi_new, phi_old, out=None):
    """Return round 0 of every row at once: ``(sum_j w_ij x_j + phi_i(new)) - phi_i(old)``.

    ``mixed`` is the round's weighted sum (own term first); ``out`` may be ``mixed``'s own
    space. The blocked dac step of :mod:`consensus.vectorized.dac` and :class:`DacBatch`
    both add the change of the local term here.
    """
    return np.subtract(np.add(mixed, phi_new, out=out), phi_old, out=out)


class DacBatch(Batch):
    """Every sensor of estimator "dac" at once: the rows ``x_i`` (and, under faults, the last ``x_j`` heard).

    A round is ``x <- W x`` (round 0 adds ``phi(new) - phi(old)`` to G's columns); under
    faults the weights are Metropolis from the degrees heard and a lost message is
    replaced by the last ``x_j`` that arrived on that edge (``x_i`` if none has yet), as
    :class:`DacNode` does.
    """

    def __init__(self, setup, params, phi, net):
        self.x, self._new, self._old = phi, None, None
        if setup.robust:
            E = len(net.edges.row)
            self.last, self.heard = np.zeros((E, phi.shape[1])), np.zeros(E, dtype=bool)
        else:
            self.last = None

    def inject(self, phi_new, phi_old):
        self._new, self._old = phi_new, phi_old

    def update(self, r, net, sent, arrived):
        if self.last is None:
            mixed = net.mix(sent)
        else:
            edges = net.edges
            self.last[arrived] = sent[edges.col[arrived]]         # changed in place: nobody else holds it
            self.heard = self.heard | arrived
            mixed = net.mix_heard(self.x, np.where(self.heard[:, None], self.last, self.x[edges.row]))
        if r == 0:
            g = self._new.shape[1]
            if g == mixed.shape[1]:
                mixed = first_round(mixed, self._new, self._old)
            else:   # a stacked state: only G's block gets the change of phi_i
                mixed[:, :g] = first_round(mixed[:, :g], self._new, self._old)
        self.x = net.keep(self.x, mixed)

    def shift(self, offset, rows, new, old):
        x = self.x.copy()
        x[rows, offset:] = (x[rows, offset:] + new) - old
        self.x = x


class Dac(Estimator):
    """Estimator "dac": first-order dynamic average consensus, as the paper's Remark 1 reads."""

    name = "dac"
    runs_with_faults = True
    survives_link_changes = True
    tracking_fusion = True
    central_tracking = True
    sends_before_move = True
    sparse_rounds = True
    batched = DacBatch
    #: Its plain runs take the blocked (and compiled) step of :mod:`consensus.vectorized.dac`.
    batched_run = "consensus.vectorized.runs:run_distributed"

    def node(self, setup, params, i, phi):
        return DacNode(phi, setup.robust)


#: The declaration of estimator "dac".
DAC = Dac()


def move(law, i, s_i, G_hat_i):
    """Return sensor ``i``'s position after one Euler step with its own estimate, shape (d,).

    The arithmetic is :meth:`consensus.problem.local.LocalLaw.move`'s (the agent loop's), bit for bit.
    """
    s_i = np.asarray(s_i, dtype=float).tolist()
    return np.array(law.local(i).move(s_i, np.ravel(np.asarray(G_hat_i, dtype=float)).tolist()))


def run_distributed(law, s0, graph, steps, *, rounds_per_step=1, weights="metropolis",
                    tolerance=0.0):
    """Return the :class:`~consensus.problem.law.History` (with ``G_hat``) of the dac law.

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    steps : int
    rounds_per_step : int
        ``m >= 1`` consensus rounds per gradient step.
    weights : {"metropolis", "max_degree", "optimal"}
        See :func:`consensus.network.graphs.sensor_weights`.
    tolerance : float, optional
        Stop before the first step whose placement already has a true optimality error
        and V_E both below it (0: never). It only decides when to stop; the arithmetic
        of the steps that are run does not change.

    A step whose positions or estimates are not finite is not kept: the run stops
    before it and the history's ``diverged_at`` says which step it was.
    """
    return run_estimator(DAC, law, s0, graph, steps, rounds_per_step=rounds_per_step, weights=weights,
                         tolerance=tolerance)

