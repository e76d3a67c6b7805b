"""The Metropolis-Hastings rule, once: ``w_ij = 1 / (1 + max(deg_i, deg_j))``.

Every place that weighs an edge by its ends' degrees calls :func:`metropolis_weight`
(the per-sensor weights of :mod:`consensus.network.graphs`, the flow estimator's weights from the
degrees heard, the optimal weights' fallback), so all of them get the same bits.
"""

__all__ = ["metropolis_weight"]


def metropolis_weight(deg_i: int, deg_j: int) -> float:
    """Return the Metropolis-Hastings weight of an edge between nodes of degrees ``deg_i``, ``deg_j``.

    Examples
    --------
    >>> metropolis_weight(2, 3)
    0.25
    """
    return 1.0 / (1.0 + max(deg_i, deg_j))
