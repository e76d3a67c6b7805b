"""Range links on arrays (``network.links = "range"``): every sensor at once, the links of each step from the positions.

:func:`run_range` runs estimator ``"dac"`` or ``"flow"`` with the links of
:mod:`consensus.network.range_links`: ``E_0`` is the proximity graph of the initial
positions, and at the start of each step k >= 1 the rule decides ``E_k`` from the positions
``s^k`` and ``E_{k-1}`` (:class:`~consensus.network.verlet.VerletLinks`: the pairs of
:func:`~consensus.network.range_links.range_pairs`, bit for bit). The changes are applied
before the move (:meth:`~consensus.vectorized.range_rounds.RangeRounds.relink`: a link
that went down is forgotten at both ends, one that came up starts afresh), the weights are
Metropolis from the degrees heard, and a departure (``departures``, the crashes of
``[faults]``) takes every link of the sensor down for good. If the graph of the sensors
alive is split after a step's links are decided, the run stops there and the history's
``split_reason`` is :func:`~consensus.network.range_links.split_reason`'s (the steps done
are kept). The step and the measures are :func:`consensus.vectorized.faults.run_with_faults`'.

The history also holds the links: ``edges`` (|E_k| of every recorded step k; the last
record's links are decided from its positions as a next step would), ``edge_pairs`` (m, 2)
and ``edge_steps`` (m, 2), ``[first step, last step]`` of each interval a link was up,
``edge_changes`` (links that came up or went down, summed over the steps), ``edges_min``,
``edges_max`` and ``links = "range"``.
"""

import numpy as np

from consensus.estimators.registry import get as get_estimator
from consensus.network.range_links import split_components, split_reason
from consensus.network.verlet import VerletLinks
from consensus.vectorized.compiled.range_rounds import decide_for
from consensus.vectorized.faults import _Swarm, recorded
from consensus.vectorized.record import Recorder, check_every
from consensus.vectorized.runs import _placement, _steps

__all__ = ["RANGE_ESTIMATORS", "run_range"]

#: The estimators that run with range links (they survive a link that goes down or comes up).
RANGE_ESTIMATORS = ("dac", "flow")


def run_range(law, s0, steps, *, radius, hysteresis=0.0, rounds_per_step=1, estimator="flow", departures=None,
              loss=0.0, seed=0, tolerance=0.0, every=1, margin=None):
    """Return the :class:`~consensus.faults.runs.FaultHistory` of a range run (see the module).

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    steps : int
    radius, hysteresis : float
        ``network.radius`` and ``network.hysteresis``.
    rounds_per_step : int
    estimator : {"dac", "flow"}
    departures : mapping int -> int, optional
        Sensor -> the step from which it takes no part (its links go down for good).
    loss, seed
        As :func:`consensus.vectorized.faults.run_with_faults`'.
    tolerance : float
    every : int
        Store positions and ``G_hat`` every ``every``-th step and at the last.
    margin : float, optional
        The Verlet list's margin (:class:`~consensus.network.verlet.VerletLinks`); it changes
        the cost, never the links.
    """
    if estimator not in RANGE_ESTIMATORS:
        raise ValueError(f"estimator: range links run with {' or '.join(map(repr, RANGE_ESTIMATORS))}, "
                         f"got {estimator!r}")
    s, steps = _placement(s0, law), _steps(steps)
    links = VerletLinks(s, radius, hysteresis, margin, decide=decide_for(len(s)))
    swarm = _Swarm(law, s, None, get_estimator(estimator), float(loss), int(seed), links=links)
    rec = Recorder(steps, check_every(every), s.shape, True, box=True)
    log = _Log(links)
    alive = [swarm.alive.copy()]
    row = swarm.record(rec, 0)
    departures, split = dict(departures or {}), None
    for k in range(steps):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        leaving = sorted(i for i, when in departures.items() if when == k)
        for i in leaving:
            swarm.depart(i)
        gone = log.advance(k, swarm) if k > 0 or leaving else None
        if gone is None or leaving or not swarm.net.still_connected(gone):
            parts = split_components(links.pairs, links.n, np.flatnonzero(swarm.alive).tolist())
            if parts is not None:
                split = split_reason(k, parts)
                break
        swarm.step(k, int(rounds_per_step))
        alive.append(swarm.alive.copy())
        row = swarm.record(rec, k + 1)
        if rec.left is not None:
            break
    if split is None:
        log.advance(len(alive) - 1, swarm, relink=False)
    out = recorded(rec, alive, swarm.lost)
    log.into(out, len(alive) - 1)
    out.split_reason = split
    return out


class _Log:
    """The links of every step of a run: |E_k| and the intervals each link was up."""

    def __init__(self, links):
        self.links = links
        self.edges = [links.m]
        self.start = np.where(links.up, 0, -1)
        self.closed = []              # (pairs (m, 2), first (m,), last (m,)) of the intervals that ended

    def advance(self, k, swarm, relink=True):
        """Decide ``E_k`` from the swarm's positions (and apply it); return the pairs (m, 2) that went down."""
        links = self.links
        old_cand = links.cand
        added, removed, old_of_new = links.advance(swarm.s, swarm.alive)
        if relink:
            swarm.net.relink(links, added, removed, old_of_new)
        if len(removed):
            self.closed.append((old_cand[removed], self.start[removed], np.full(len(removed), k - 1)))
        if old_of_new is not None:
            start = np.full(len(links.cand), -1)
            start[old_of_new >= 0] = self.start[old_of_new[old_of_new >= 0]]
            start[~links.up] = -1
            self.start = start
        self.start[added] = k
        if k < len(self.edges):
            self.edges[k] = links.m  # a departure at step 0 changes E_0
        else:
            self.edges.append(links.m)
        return old_cand[removed]

    def into(self, out, last):
        """Set the history's link fields (intervals still open end at step ``last``)."""
        links = self.links
        up = np.flatnonzero(links.up)
        parts = self.closed + [(links.cand[up], self.start[up], np.full(len(up), last))]
        pairs = np.concatenate([p for p, _, _ in parts]).astype(np.int64).reshape(-1, 2)
        steps = np.column_stack([np.concatenate([f for _, f, _ in parts]),
                                 np.concatenate([t for _, _, t in parts])]).astype(np.int64).reshape(-1, 2)
        order = np.lexsort((steps[:, 0], pairs[:, 1], pairs[:, 0]))
        out.links, out.edges = "range", np.array(self.edges[:last + 1], dtype=np.int64)
        out.edge_pairs, out.edge_steps = pairs[order], steps[order]
        out.edge_changes, out.edges_min, out.edges_max = links.changes, links.edges_min, links.edges_max
        out.rebuilds = links.rebuilds
