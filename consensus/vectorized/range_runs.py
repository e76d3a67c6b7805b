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
alive is split after the links of a step k >= 1 are decided, the run stops there (the steps
done are kept) and ``links.split`` is :func:`~consensus.network.range_links.split_reason`'s.
The step and the measures are :func:`consensus.vectorized.faults.run_with_faults`'; all of
it is :mod:`consensus.estimators.range_rounds`' (the reference engine's), to the bit.

The history's ``links`` is the :class:`~consensus.network.link_record.LinkRecord` of every
record (the last record's links decided from its positions as a next step would), built
from the intervals each link was up as the steps go; ``rebuilds`` counts the Verlet list's
candidate searches.
"""

import numpy as np

from consensus.estimators.registry import get as get_estimator
from consensus.network.link_record import LinkRecord
from consensus.network.range_links import split_components, split_reason
from consensus.network.verlet import VerletLinks
from consensus.vectorized.compiled.range_decide import decide_for
from consensus.vectorized.faults import _Swarm, recorded
from consensus.vectorized.record import Recorder, check_every
from consensus.vectorized.runs import _placement, _steps

__all__ = ["DAC_MARGIN", "RANGE_ESTIMATORS", "link_traffic", "run_range"]

#: The estimators that run with range links (they survive a link that goes down or comes up).
RANGE_ESTIMATORS = ("dac", "flow")
#: dac's default Verlet margin, a fraction of ``radius + hysteresis`` (flow keeps the list's
#: default, a fifth): a dac step costs only a comparison per candidate (the rounds run on the
#: live links), a flow round visits every candidate edge, so dac gains more from rarer rebuilds.
DAC_MARGIN = 0.4


def run_range(law, s0, steps, *, radius, hysteresis=0.0, rounds_per_step=1, estimator="flow", departures=None,
              loss=0.0, seed=0, tolerance=0.0, every=1, margin=None, spacing=None):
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
        the cost, never the links. Default: :data:`DAC_MARGIN` of ``radius + hysteresis`` for
        dac, the list's default (a fifth) for flow.
    spacing : consensus.problem.spacing.Spacing, optional
        The spacing filter of ``network.keep_connected`` and ``control.safety_distance``,
        applied to every sensor's move from the positions at the start of the step and its
        neighbours in the step's links, sensor by sensor (the reference engine's bits).
    """
    estimator = getattr(estimator, "name", estimator)  # a name, or the registry's Estimator
    if estimator not in RANGE_ESTIMATORS:
        raise ValueError(f"estimator: range links run with {' or '.join(map(repr, RANGE_ESTIMATORS))}, "
                         f"got {estimator!r}")
    s, steps = _placement(s0, law), _steps(steps)
    if margin is None and estimator == "dac":
        margin = DAC_MARGIN * (float(radius) + float(hysteresis))
    links = VerletLinks(s, radius, hysteresis, margin, decide=decide_for(len(s)))
    swarm = _Swarm(law, s, None, get_estimator(estimator), float(loss), int(seed), links=links, spacing=spacing)
    rec = Recorder(steps, check_every(every), s.shape, True, box=True)
    log = _Log(links)
    alive = [swarm.alive.copy()]
    row = swarm.record(rec, 0)
    departures, split = dict(departures or {}), ""
    parts = split_components(links.pairs, links.n)
    for k in range(steps if parts is None else 0):
        if tolerance > 0 and row[1] < tolerance and row[2] < tolerance:
            break
        leaving = sorted(i for i, when in departures.items() if when == k)
        for i in leaving:
            swarm.depart(i)
        if k > 0 or leaving:
            gone = log.advance(k, swarm)
            if k > 0 and (leaving or not swarm.net.still_connected(gone)):
                parts = split_components(links.pairs, links.n, np.flatnonzero(swarm.alive).tolist())
                if parts is not None:
                    break
        swarm.step(k, int(rounds_per_step))
        alive.append(swarm.alive.copy())
        row = swarm.record(rec, k + 1)
        if rec.left is not None:
            break
    if parts is not None:
        split = split_reason(len(alive) - 1, parts)
    else:
        log.advance(len(alive) - 1, swarm, relink=False)
    out = recorded(rec, alive, swarm.lost)
    out.links, out.rebuilds = log.record(len(alive), split), links.rebuilds
    return out


def link_traffic(estimator, setup, record, alive):
    """Return ``(messages, bytes)`` of a range run, cumulative by record (row 0 zero), as the reference counts them.

    In step k every sensor alive sends one message a round, whose size is that of its
    degree in ``E_k`` (:func:`~consensus.network.traffic.probe_bytes`); ``alive[k + 1]``
    says who took part in step k, ``record`` is the run's :class:`LinkRecord`.
    """
    from consensus.network.traffic import position_bytes, probe_bytes

    params, n, steps = estimator.prepare(setup), setup.n, record.records - 1
    rounds, size = estimator.rounds(setup, params), setup.dim * setup.dim
    events = [(record.steps[:, 0], 1), (record.steps[:, 1] + 1, -1)]
    at = np.concatenate([e for e, _ in events])
    ends = np.concatenate([record.pairs] * 2)
    sign = np.concatenate([np.full(len(e), v) for e, v in events])
    order = np.argsort(at, kind="stable")
    at, ends, sign = at[order], ends[order], sign[order]
    bounds = np.searchsorted(at, np.arange(steps + 1))
    degree, cost = np.zeros(n, dtype=np.int64), {}
    messages, sent = np.zeros(steps + 1, dtype=np.int64), np.zeros(steps + 1, dtype=np.int64)
    for k in range(steps):
        lo, hi = bounds[k], bounds[k + 1]
        for side in (0, 1):
            np.add.at(degree, ends[lo:hi, side], sign[lo:hi])
        live = np.asarray(alive[k + 1], dtype=bool)
        values, counts = np.unique(degree[live], return_counts=True)
        for v in values.tolist():
            if v not in cost:
                cost[v] = probe_bytes(estimator, setup, params, int(v), size) + position_bytes(setup.dim)
        messages[k + 1] = rounds * int(live.sum())
        sent[k + 1] = rounds * sum(cost[v] * int(c) for v, c in zip(values.tolist(), counts.tolist()))
    return np.cumsum(messages), np.cumsum(sent)


class _Log:
    """The links of every record of a run: the up intervals of each link (a :class:`LinkRecord`)."""

    def __init__(self, links):
        self.links = links
        self.start = np.where(links.up, 0, -1)
        self.closed = []              # (pairs (m, 2), first (m,), last (m,)) of the intervals that ended

    def advance(self, k, swarm, relink=True):
        """Decide the links of record ``k`` from the swarm's positions (and apply them); return the pairs that went down.

        At record 0 only a departure changes them: the record keeps ``E_0``, the departed
        sensor's links end there.
        """
        links = self.links
        old_cand = links.cand
        added, removed, old_of_new = links.advance(swarm.s, swarm.alive)
        if relink:
            swarm.net.relink(links, added, removed, old_of_new)
        if len(removed):
            self.closed.append((old_cand[removed], self.start[removed], np.full(len(removed), max(k - 1, 0))))
        if old_of_new is not None:
            start = np.full(len(links.cand), -1)
            start[old_of_new >= 0] = self.start[old_of_new[old_of_new >= 0]]
            start[~links.up] = -1
            self.start = start
        self.start[added] = k
        return old_cand[removed]

    def record(self, records, split):
        """Return the :class:`LinkRecord` of records ``0..records - 1`` (open intervals end at the last)."""
        links = self.links
        up = np.flatnonzero(links.up)
        parts = self.closed + [(links.cand[up], self.start[up], np.full(len(up), records - 1))]
        pairs = np.concatenate([p for p, _, _ in parts]).astype(np.int64).reshape(-1, 2)
        steps = np.column_stack([np.concatenate([f for _, f, _ in parts]),
                                 np.concatenate([t for _, _, t in parts])]).astype(np.int64).reshape(-1, 2)
        order = np.lexsort((pairs[:, 1], pairs[:, 0], steps[:, 0]))
        return LinkRecord(pairs[order], steps[order], records, split)
