"""The rounds of a range run in one process: links that follow the positions, step by step.

With ``network.links = "range"`` the links ``E_k`` of step ``k`` are decided by
:class:`~consensus.network.range_links.RangeLinks` from the positions ``s^k`` at the start of
the step, before its move (``E_0`` is the proximity graph of the initial placement). The
changes from ``E_{k-1}`` to ``E_k`` are applied in increasing ``(i, j)`` order:

* a link that went down: ``i`` drops ``j`` and ``j`` drops ``i`` (:meth:`Rounds.unlink`:
  no edge, no degree heard, ``node.forget``), as for a departure;
* a link that came up: both ends take the other in (``node.admit``), as for a rejoin.

Weights are Metropolis from the degrees heard (:attr:`Setup.robust
<consensus.estimators.base.Setup>`): a kept link keeps the degree last heard in a message;
once every change of the step is applied, each end of a link that came up hears the
other's degree in ``E_k`` (what the link's handshake tells it), as a rejoin does.

A departure is a link that goes down for good: the departed sensor's links are dropped at
once (they count in ``edge_changes``) and it has none from then on, wherever it stands.
If ``E_k`` leaves the live sensors split the run stops at step ``k``
(:func:`~consensus.network.range_links.split_reason`).
"""

import numpy as np

from consensus.estimators.rounds import Rounds
from consensus.network.link_record import LinkLog, LinkRecord
from consensus.network.range_links import split_components, split_reason
from consensus.network.traffic import Traffic, position_bytes

__all__ = ["RangeRounds"]


class RangeRounds(Rounds):
    """:class:`Rounds` over the links of a :class:`~consensus.network.range_links.RangeLinks`.

    Parameters
    ----------
    links : RangeLinks
        At the initial positions: its ``pairs`` are ``graph``'s edges (``E_0``).
    estimator, graph, setup, params, terms, loss, seed
        As :class:`Rounds` (``setup.robust`` must be True).
    """

    def __init__(self, estimator, graph, setup, params, terms, links, *, loss=0.0, seed=0):
        if not setup.robust:
            raise ValueError("RangeRounds: range links take the weights from the degrees heard (robust=True)")
        super().__init__(estimator, graph, setup, params, terms, loss=loss, seed=seed)
        self.traffic = Traffic(extra=position_bytes(setup.dim))  # each message ends with s_i
        self.links = links
        #: The up intervals of the links of every record so far.
        self.log = LinkLog()
        self.log.advance(links.pairs.tolist())
        self.split = ""

    def check_survivors(self, k):
        """Drop the departed sensor's links from the rule's past (the split is checked on ``E_k``)."""
        links = self.links
        gone = (links.pairs == k).any(axis=1)
        self.log.close(links.pairs[gone].tolist())
        links.pairs = links.pairs[~gone]
        links.changes += int(gone.sum())

    def relink(self, k, s, check=True):
        """Decide ``E_k`` from the positions ``s`` (the start of step ``k``), apply its changes.

        ``check=False``: the links of the final placement, which no step runs over (never a failure).

        Returns
        -------
        str
            The failure reason when ``E_k`` leaves the live sensors split, else "".
        """
        links, alive = self.links, self.alive
        low, high = links.edges_min, links.edges_max
        added, removed = links.advance(np.asarray(s, dtype=float))
        dead = ~alive[added].all(axis=1) if len(added) else np.zeros(0, dtype=bool)
        if dead.any():  # a departed sensor has no links, wherever it stands
            links.pairs = links.pairs[alive[links.pairs].all(axis=1)]
            links.changes -= int(dead.sum())
            added = added[~dead]
        links.edges_min, links.edges_max = min(low, len(links.pairs)), max(high, len(links.pairs))
        self._apply(added, removed)
        self.log.advance(added.tolist(), removed.tolist())
        parts = split_components(links.pairs, self.n, alive=np.flatnonzero(alive)) if check else None
        self.split = "" if parts is None else split_reason(k, parts)
        return self.split

    def _apply(self, added, removed):
        """Apply the changes, pairs in increasing ``(i, j)`` order; then the new links' degrees."""
        changes = sorted([(int(i), int(j), False) for i, j in removed] + [(int(i), int(j), True) for i, j in added])
        for i, j, up in changes:
            if up:
                self.nbrs[i].add(j)
                self.nbrs[j].add(i)
                self.nodes[i].admit(j)
                self.nodes[j].admit(i)
            else:
                self.unlink(i, j)
                self.unlink(j, i)
        for i, j, up in changes:
            if up:
                self.heard[i][j] = len(self.nbrs[j])
                self.heard[j][i] = len(self.nbrs[i])

    def record(self):
        """Return the :class:`~consensus.network.link_record.LinkRecord` of the records so far."""
        pairs, steps = self.log.intervals()
        return LinkRecord(pairs, steps, self.log.records, self.split)
