"""The spectrum of a consensus matrix W: its rate rho, its distinct eigenvalues, fingerprints.

Every per-run parameter that the faster estimators derive from W (optimal weights, the
momentum, the finite-time roots) is a pure function of the graph, computed here with
numpy / LAPACK. Processes on one machine run the same libraries on the same input and
get the same bits; :func:`fingerprint` lets processes on different machines check that
they agree before they run (an agent whose fingerprint differs must refuse to start).
"""

import hashlib
import struct

import numpy as np

__all__ = ["QUANTUM", "canonical", "distinct_eigenvalues", "fingerprint", "rho"]

#: Derived parameters that need not be exact (weights, momentum) are rounded to multiples
#: of this dyadic step: their sums are then exact in floating point, whatever the order.
QUANTUM = 2.0 ** -30


def rho(W: np.ndarray) -> float:
    """Return the spectral rate ``||W - 11^T / n||_2`` of a consensus matrix.

    Examples
    --------
    >>> rho(np.full((3, 3), 1.0 / 3.0)) < 1e-15
    True
    """
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or not np.isfinite(W).all():
        raise ValueError(f"rho: expected a finite square matrix, got shape {W.shape}")
    n = len(W)
    return float(np.linalg.norm(W - np.full((n, n), 1.0 / n), 2))


def canonical(value: float) -> float:
    """Return ``value`` rounded to the nearest multiple of :data:`QUANTUM` (ties to even).

    Examples
    --------
    >>> canonical(0.5 + 2.0 ** -40) == 0.5
    True
    """
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"canonical: expected a finite number, got {value}")
    return round(value / QUANTUM) * QUANTUM


def distinct_eigenvalues(W: np.ndarray, *, tol: float = 1e-11) -> tuple:
    """Return the distinct eigenvalues of a symmetric W, increasing, each a cluster's mean.

    Eigenvalues closer than ``tol`` to their predecessor are one eigenvalue: a double
    eigenvalue of a cycle comes out of LAPACK as two numbers ~1e-15 apart (the error
    bound is about n eps ||W||, 2e-13 at n = 500); eigenvalues that are merely close
    (1e-9 apart, as the SDP's optimal weights leave them) stay apart.

    Examples
    --------
    >>> distinct_eigenvalues(np.eye(3))
    (1.0,)
    """
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != W.shape[1] or not np.isfinite(W).all():
        raise ValueError(f"distinct_eigenvalues: expected a finite square matrix, got shape {W.shape}")
    if not np.array_equal(W, W.T):
        raise ValueError("distinct_eigenvalues: W is not symmetric")
    clusters = []
    for value in np.linalg.eigvalsh(W):
        if clusters and value - clusters[-1][-1] <= tol:
            clusters[-1].append(float(value))
        else:
            clusters.append([float(value)])
    return tuple(float(np.mean(c)) for c in clusters)


def fingerprint(values) -> str:
    """Return 16 hex digits fixed by the exact bits of a sequence of floats.

    Examples
    --------
    >>> fingerprint([0.5, 0.25]) == fingerprint((0.5, 0.25))
    True
    >>> fingerprint([0.5]) == fingerprint([0.5 + 2.0 ** -52])
    False
    """
    digest = hashlib.sha256()
    for v in values:
        digest.update(struct.pack("<d", float(v)))
    return digest.hexdigest()[:16]
