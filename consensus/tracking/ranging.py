"""Range measurements of Algorithm 1 and their noise streams (no filter: cheap to import).

Sensor ``i``'s range noise is ``sigma_i z`` with ``z`` the next standard normal of its own
stream :func:`noise_stream` ``(seed, i)``, one draw per time step, so an agent process can
draw its own noise and get the numbers every other engine uses.
:mod:`consensus.tracking.central` re-exports these functions.
"""

import numpy as np

__all__ = ["measure_range", "noise_draws", "noise_stream"]


def noise_stream(seed, i):
    """Return sensor ``i``'s own random stream; its draws are that sensor's range noise."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))


def noise_draws(seed, n, steps):
    """Return ``z``, shape (steps, n): ``z[k, i]`` is the k-th standard normal of stream ``i``.

    Drawing ``steps`` numbers at once gives the same numbers as ``steps`` successive
    ``stream.standard_normal()`` calls, so an agent may draw one per time step.
    """
    return np.column_stack([noise_stream(seed, i).standard_normal(steps) for i in range(n)])


def measure_range(p, s_i, sigma_i, z_i):
    """Return sensor i's range measurement ``||p - s_i|| + sigma_i z_i`` (a float).

    Parameters
    ----------
    p : ndarray, shape (d,)
        The true target position.
    s_i : ndarray, shape (d,)
        The sensor's position.
    sigma_i : float
        Its range noise standard deviation.
    z_i : float
        Its standard normal draw for this time step.
    """
    diff = np.asarray(p, dtype=float) - np.asarray(s_i, dtype=float)
    return float(np.sqrt(diff @ diff)) + float(sigma_i) * float(z_i)
