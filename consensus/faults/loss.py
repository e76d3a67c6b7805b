"""The loss model: a stateless draw that decides, in every engine alike, whether a message is lost.

The message from ``j`` to ``i`` of (step, round) is lost when
``loss_draw(seed, i, j, step, round) < loss``. The draw depends on nothing but those five
integers (SplitMix64 over them), so the reference, vectorized and processes engines lose
exactly the same messages whatever happened before (departures, other losses).
"""

import numpy as np

__all__ = ["loss_draw"]

_MASK = (1 << 64) - 1


def _splitmix64(z):
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def _splitmix64_array(z):
    """:func:`_splitmix64` on uint64 arrays (numpy's uint64 arithmetic wraps modulo 2**64)."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _uint64(value, name):
    """Return ``value & (2**64 - 1)`` as a uint64 array (negative integers wrap as in Python)."""
    if not isinstance(value, np.ndarray):
        return np.asarray(int(value) & _MASK, dtype=np.uint64)
    if value.dtype.kind == "u":
        return value.astype(np.uint64)
    if value.dtype.kind == "i":
        return value.astype(np.int64).astype(np.uint64)
    raise ValueError(f"loss_draw: {name} must hold integers, got dtype {value.dtype}")


def loss_draw(seed, receiver, sender, step, round_):
    """Return a uniform number in [0, 1) fixed by (seed, receiver, sender, step, round).

    A stateless draw, so that every engine decides the loss of a message the same way,
    whatever happened before (departures, other losses). Any argument may be an integer
    array: the draws are then an array of the broadcast shape, each with exactly the
    bits of the scalar call on the same integers.

    Examples
    --------
    >>> loss_draw(0, 1, 2, 3, 0) == loss_draw(0, 1, 2, 3, 0)
    True
    >>> 0.0 <= loss_draw(7, 0, 1, 0, 0) < 1.0
    True
    >>> bool(loss_draw(0, np.array([1, 5]), 2, 3, 0)[0] == loss_draw(0, 1, 2, 3, 0))
    True
    """
    parts = (receiver, sender, step, round_)
    if not any(isinstance(v, np.ndarray) for v in (seed, *parts)):
        z = seed & _MASK
        for part in parts:
            z = _splitmix64(z ^ (part & _MASK))
        return (z >> 11) * (1.0 / (1 << 53))
    names = ("seed", "receiver", "sender", "step", "round_")
    words = np.broadcast_arrays(*[np.atleast_1d(_uint64(v, k)) for v, k in zip((seed, *parts), names)])
    z = words[0]
    for part in words[1:]:
        z = _splitmix64_array(z ^ part)
    shape = np.broadcast_shapes(*[np.shape(v) for v in (seed, *parts)])
    return ((z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))).reshape(shape)
