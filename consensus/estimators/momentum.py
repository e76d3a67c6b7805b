"""The momentum of estimator ``"accelerated"`` from the spectrum of W: track a moving sum.

The static heavy-ball optimum ``beta*`` (:func:`consensus.estimators.accelerated.optimal_momentum`)
makes a *fixed* disagreement vanish fastest. In the swarm the summed signal moves every
step, and what slows the distributed law down is the error the estimator leaves while it
tracks that motion. Per eigenmode ``lambda`` of W (other than 1) the error ``e`` of a
step, driven by the mode's share ``d`` of the step's change ``dphi``, obeys (``m`` rounds)

    ``[e, e'](k+1) = A^m ([e, e'](k) + d(k) [1, 1])``,  ``A = [[(1 + beta) lambda, -beta], [1, 0]]``,

so a signal that changes slowly (``d`` nearly constant from step to step, as a gradient
flow's does) leaves the error ``H(lambda) d`` with the tracking gain (z = 1)

    ``H(lambda) = e_1^T (I - A^m)^-1 A^m [1, 1]``.

At ``m = 1`` this is ``(lambda - t) / (1 - lambda)`` with ``t = 2 beta / (1 + beta)``:
the first-order estimator (``beta = 0``) lags by ``lambda / (1 - lambda)``, large for the
slow modes, and the memory lowers every mode's gain by ``t / (1 - lambda)``. Linearised
about the optimum, the all-to-all law's slowest pole ``r`` moves by a term proportional to
``H`` (the loop gain there is ``h^2 * H``), so the momentum that keeps the distributed
law closest to the all-to-all one minimises the worst mode's ``|H|``:
:func:`tracking_momentum`. At ``m = 1`` ``H`` increases with ``lambda`` and decreases with
``beta``, so the worst modes are W's extreme eigenvalues ``lambda_2`` and ``lambda_min``
and the minimax balances them, ``H(lambda_2) = -H(lambda_min)``:

    ``t = (lambda_2 + lambda_min - 2 lambda_2 lambda_min) / (2 - lambda_2 - lambda_min)``,
    ``beta = t / (2 - t)``

(``rho^2 / (2 - rho^2)`` for a symmetric spectrum ``[-rho, rho]``, e.g. the optimal weights
of a cycle). The momentum is also held to ``beta <= rho^2``, where the contraction per round
at a fixed placement is ``sqrt(beta) <= rho``: never slower than the memoryless estimator's.
"""

import numpy as np

from consensus.network.spectrum import canonical

__all__ = ["balanced_momentum", "minimax_momentum", "tracking_gain", "tracking_momentum"]

#: Points of the grid the minimax is first evaluated on (then refined by Brent's method).
GRID = 257


def tracking_gain(eigenvalues, momentum: float, rounds_per_step: int = 1) -> np.ndarray:
    """Return ``H(lambda)``, the error per unit of a constant change, for each eigenvalue.

    Parameters
    ----------
    eigenvalues : array_like of float
        Eigenvalues of W in (-1, 1) (the 1 of the average excluded).
    momentum : float
        ``beta`` in [0, 1).
    rounds_per_step : int
        ``m``.

    Examples
    --------
    >>> float(tracking_gain([0.5], 0.0)[0])  # first order: lambda / (1 - lambda)
    1.0
    >>> round(float(tracking_gain([0.5], 0.25)[0]), 12)  # (0.5 - 0.4) / 0.5
    0.2
    """
    lam = np.asarray(eigenvalues, dtype=float).ravel()
    if not np.isfinite(lam).all() or (np.abs(lam) >= 1.0).any():
        raise ValueError("tracking_gain: expected eigenvalues in (-1, 1)")
    if not 0.0 <= momentum < 1.0 or not isinstance(rounds_per_step, int) or rounds_per_step < 1:
        raise ValueError(f"tracking_gain: expected 0 <= momentum < 1 and rounds_per_step >= 1, "
                         f"got {momentum!r}, {rounds_per_step!r}")
    A = np.zeros((len(lam), 2, 2))
    A[:, 0, 0], A[:, 0, 1], A[:, 1, 0] = (1.0 + momentum) * lam, -momentum, 1.0
    B = np.linalg.matrix_power(A, rounds_per_step)
    y = np.linalg.solve(np.eye(2) - B, B.sum(axis=2)[..., None])
    return y[:, 0, 0]


def tracking_momentum(eigenvalues, rounds_per_step: int = 1) -> float:
    """Return the momentum minimising ``max |H(lambda)|`` over W's spectrum, rounded to 2^-30.

    Parameters
    ----------
    eigenvalues : array_like of float
        The eigenvalues of W other than the 1 of the average (all in (-1, 1)).
    rounds_per_step : int
        ``m``. At ``m = 1`` the closed form of the module docstring; otherwise the minimax
        is found on a grid of ``[0, rho^2]`` and refined by Brent's method (to ~1e-8).

    Returns
    -------
    float
        ``beta`` in ``[0, rho^2]`` with ``rho = max |lambda|``.

    Examples
    --------
    >>> round(tracking_momentum([-0.5, 0.5]), 6)  # rho^2 / (2 - rho^2) = 0.25 / 1.75
    0.142857
    """
    if not isinstance(rounds_per_step, int) or isinstance(rounds_per_step, bool) or rounds_per_step < 1:
        raise ValueError(f"rounds_per_step: expected an integer >= 1, got {rounds_per_step!r}")
    lam = np.unique(np.asarray(eigenvalues, dtype=float).ravel())
    if not np.isfinite(lam).all() or (np.abs(lam) >= 1.0).any():
        raise ValueError("tracking_momentum: expected eigenvalues in (-1, 1)")
    cap = float(np.abs(lam).max()) ** 2 if len(lam) else 0.0
    if cap == 0.0:
        return 0.0
    if rounds_per_step == 1:
        beta = balanced_momentum(float(lam[0]), float(lam[-1]))
    else:
        beta = minimax_momentum(lam, rounds_per_step, cap)
    return canonical(min(max(beta, 0.0), cap))


def balanced_momentum(lambda_min: float, lambda_2: float) -> float:
    """Return ``t / (2 - t)`` for which ``H(lambda_2) = -H(lambda_min)`` at m = 1 (0 if t <= 0).

    Examples
    --------
    >>> balanced_momentum(-0.5, 0.5)  # t = 0.5 / 2, beta = 0.25 / 1.75
    0.14285714285714285
    """
    t = (lambda_2 + lambda_min - 2.0 * lambda_2 * lambda_min) / (2.0 - lambda_2 - lambda_min)
    return max(t, 0.0) / (2.0 - max(t, 0.0))


def minimax_momentum(eigenvalues, rounds_per_step: int, cap: float) -> float:
    """Return the ``beta`` in ``[0, cap]`` minimising ``max |H(lambda)|`` numerically (unrounded)."""
    lam = np.asarray(eigenvalues, dtype=float)

    def worst(beta):
        return float(np.abs(tracking_gain(lam, beta, rounds_per_step)).max())

    grid = np.linspace(0.0, cap, GRID)
    k = int(np.argmin([worst(b) for b in grid]))
    low, high = grid[max(k - 1, 0)], grid[min(k + 1, GRID - 1)]
    from scipy.optimize import minimize_scalar  # only for m > 1: keeps scipy out of an agent's start

    found = minimize_scalar(worst, bounds=(low, high), method="bounded", options={"xatol": 1e-12})
    return float(min((grid[k], found.x), key=worst))
