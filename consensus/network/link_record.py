"""The links of every step of a range run, kept as up intervals (``trajectory.npz``).

A range run (``network.links = "range"``, :mod:`consensus.network.range_links`) has its own
links ``E_k`` at every record ``k`` (the positions ``s^k`` at the start of step ``k``; the
last record's links are decided from the final positions by the same rule). They are kept
as one row per **up interval** of a link: ``pairs[e] = (i, j)``, ``i < j``, and
``steps[e] = (first, last)``, the records ``first..last`` (inclusive) it is up in. A link
that goes down and comes up again has one row per interval. Rows are sorted by
``(first, i, j)``.

Every engine builds its record from the sets of links of its steps (:func:`edge_intervals`,
:meth:`LinkRecord.from_sets`), and the summary's counts (``edge_changes``, ``edges_min``,
``edges_max``) and ``timeseries.csv``'s ``edges`` column come from the record, so every
engine reports them alike.
"""

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["LinkLog", "LinkRecord", "edge_intervals", "with_links"]


def edge_intervals(edge_sets):
    """Return ``(pairs, steps)``: the up intervals of the links of records ``0..K``.

    Parameters
    ----------
    edge_sets : sequence of iterables of (int, int)
        ``edge_sets[k]`` the links ``(i, j)`` of record ``k`` (any order; ``i != j``).

    Returns
    -------
    pairs, steps : ndarray of int64, shape (m, 2)
        See the module docstring.

    Examples
    --------
    >>> pairs, steps = edge_intervals([[(0, 1)], [(0, 1), (1, 2)], [(1, 2)], [(0, 1), (2, 1)]])
    >>> pairs.tolist(), steps.tolist()
    ([[0, 1], [1, 2], [0, 1]], [[0, 1], [1, 3], [3, 3]])
    """
    log, before = LinkLog(), set()
    for links in edge_sets:
        rows = links.tolist() if isinstance(links, np.ndarray) else links
        now = {(min(int(i), int(j)), max(int(i), int(j))) for i, j in rows}
        log.advance(sorted(now - before), sorted(before - now))
        before = now
    return log.intervals()


class LinkLog:
    """The up intervals of the links, built record by record from their changes.

    The first :meth:`advance` opens record 0 (its ``added``: the links of step 0); each one
    after opens the next record.
    """

    def __init__(self):
        self.open, self.closed, self.records = {}, [], 0

    def advance(self, added, removed=()):
        """Open the next record: the links ``removed`` went down, the links ``added`` came up."""
        self.close(removed)
        k = self.records
        for i, j in added:
            self.open[(int(i), int(j))] = k
        self.records += 1

    def close(self, pairs):
        """The links ``pairs`` are down from the next record on (a departure's, or those of :meth:`advance`)."""
        last = self.records - 1
        for i, j in pairs:
            pair = (int(i), int(j))
            self.closed.append((self.open.pop(pair), last, *pair))

    def intervals(self):
        """Return ``(pairs, steps)`` of every interval so far (see the module docstring)."""
        last = self.records - 1
        rows = self.closed + [(first, last, *pair) for pair, first in self.open.items()]
        rows.sort(key=lambda r: (r[0], r[2], r[3]))
        table = np.array(rows, dtype=np.int64).reshape(-1, 4)
        return table[:, 2:4].copy(), table[:, 0:2].copy()


@dataclass(frozen=True)
class LinkRecord:
    """The links of records ``0..records - 1`` of a range run, as up intervals.

    Attributes
    ----------
    pairs, steps : ndarray of int64, shape (m, 2)
        ``trajectory.npz``'s ``edge_pairs`` and ``edge_steps`` (see the module docstring).
    records : int
        The records the run has (``K + 1`` after ``K`` steps).
    split : str
        The run's failure reason when the links of its last record left the live sensors
        split (:func:`consensus.network.range_links.split_reason`), else "".
    """

    pairs: np.ndarray
    steps: np.ndarray
    records: int
    split: str = ""

    @classmethod
    def from_sets(cls, edge_sets, split=""):
        """Return the record of the links of every record, ``edge_sets[k]`` those of record ``k``."""
        pairs, steps = edge_intervals(edge_sets)
        return cls(pairs, steps, len(edge_sets), split)

    def at(self, k):
        """Return the links of record ``k``, shape (e, 2), sorted by ``(i, j)``."""
        up = self.pairs[(self.steps[:, 0] <= k) & (k <= self.steps[:, 1])]
        return up[np.lexsort((up[:, 1], up[:, 0]))]

    def counts(self):
        """Return ``|E_k|`` of every record, shape (records,)."""
        delta = np.zeros(self.records + 1, dtype=np.int64)
        np.add.at(delta, self.steps[:, 0], 1)
        np.add.at(delta, self.steps[:, 1] + 1, -1)
        return np.cumsum(delta)[:self.records]

    def changes(self):
        """Return the links that came up or went down between two records, summed (``edge_changes``)."""
        if self.records == 0:
            return 0
        return int(np.sum(self.steps[:, 0] > 0) + np.sum(self.steps[:, 1] < self.records - 1))

    def summary_fields(self):
        """Return the ``network`` fields of the summary: ``links``, ``edge_changes``, ``edges_min``, ``edges_max``."""
        counts = self.counts()
        return {"links": "range", "edge_changes": self.changes(),
                "edges_min": int(counts.min()) if len(counts) else None,
                "edges_max": int(counts.max()) if len(counts) else None}

    def cut(self, last):
        """Return the record of records ``0..last`` only."""
        keep = self.steps[:, 0] <= last
        steps = self.steps[keep].copy()
        steps[:, 1] = np.minimum(steps[:, 1], last)
        records = min(self.records, last + 1)
        return LinkRecord(self.pairs[keep].copy(), steps, records, self.split if records == self.records else "")


def with_links(history, edge_sets, split=""):
    """Return ``history`` (a :class:`~consensus.problem.law.History`) with the links of every record.

    The hook of an engine that gathers the links of each step itself (the processes engine's
    monitor): ``edge_sets[k]`` the links of record ``k`` (one per record of ``history``), and
    ``split`` the run's failure reason when the last one left the live sensors split. The results
    folder then has ``edge_pairs``/``edge_steps``, the ``edges`` column and the summary's counts.
    """
    record = LinkRecord.from_sets(edge_sets, split)
    if record.records != len(history.objective):
        raise ValueError(f"with_links: {record.records} sets of links for {len(history.objective)} records")
    return replace(history, links=record)
