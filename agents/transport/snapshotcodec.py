"""The SNAPSHOT message: one complete step of a run, as the monitor sends it to the live Foxglove server.

Its header is the monitor's (sender ``MONITOR``) with ``step`` the gradient step k; its
payload, float64, is the step's figures (:data:`FIGURES`, NaN where a figure is not defined:
an all-to-all run has no consensus error and no bytes), then every sensor's position s_i
(n rows of d, NaN for a sensor that has not reported the step: one that departed), then in a
tracking run the target estimate the sensors used at that time step (d, NaN before the
fusion's first one), then in a range run (``network.links = "range"``) the links of the step,
``i, j`` for each (2 numbers a link, ``i < j``, sorted). The positions are the agents' own bits.
"""

from typing import NamedTuple

import numpy as np

from agents.transport import wire

__all__ = ["FIGURES", "Snapshot", "decode_snapshot", "encode_snapshot"]

#: The figures a snapshot carries first, in this order (the names of the figures channel).
FIGURES = ("optimality_error", "consensus_error", "V_E", "bytes")


class Snapshot(NamedTuple):
    """A decoded SNAPSHOT: ``figures`` maps :data:`FIGURES` to a float or None."""

    step: int
    figures: dict
    positions: np.ndarray
    estimate: np.ndarray | None
    links: np.ndarray | None = None


def encode_snapshot(run, step, figures, positions, estimate=None, links=None):
    """Return the bytes of the SNAPSHOT of ``step``.

    Parameters
    ----------
    run : int
        The run's :func:`agents.transport.wire.run_hash`.
    step : int
    figures : dict
        Values of :data:`FIGURES` (None or missing: not defined).
    positions : ndarray, shape (n, d)
    estimate : ndarray, shape (d,), optional
        A tracking run's estimate; None: not a tracking run (nothing is sent).
    links : array_like, shape (e, 2), optional
        A range run's links of the step; None: not a range run (nothing is sent).
    """
    numbers = [np.nan if figures.get(name) is None else float(figures[name]) for name in FIGURES]
    parts = [np.asarray(numbers, dtype=float), np.asarray(positions, dtype=float).ravel()]
    if estimate is not None:
        parts.append(np.asarray(estimate, dtype=float).ravel())
    if links is not None:
        parts.append(np.asarray(links, dtype=float).reshape(-1))
    return wire.encode(wire.SNAPSHOT, run, wire.MONITOR, step, -1, 0, np.concatenate(parts))


def decode_snapshot(msg, n, d, tracking, links=False):
    """Return the :class:`Snapshot` of a decoded message, or raise :class:`agents.transport.wire.Dropped`.

    ``n``, ``d``: the run's sensors and dimension; ``tracking``: whether it carries an estimate;
    ``links``: whether it carries the step's links (a range run).
    """
    if msg.kind != wire.SNAPSHOT:
        raise wire.Dropped("unexpected", f"kind {msg.kind} on the snapshot key")
    if msg.sender != wire.MONITOR:
        raise wire.Dropped("unknown_sender", f"sender {msg.sender}")
    p, head = msg.payload, len(FIGURES)
    fixed = head + n * d + (d if tracking else 0)
    extra = len(p) - fixed
    if msg.step < 0 or extra < 0 or (extra and not links) or extra % 2:
        raise wire.Dropped("wrong_shape", f"{len(p)} numbers")
    pairs = None
    if links:
        pairs = np.array(p[fixed:]).reshape(-1, 2)
        if not np.all((pairs >= 0) & (pairs < n) & (pairs == np.floor(pairs))):
            raise wire.Dropped("wrong_shape", "links that are not pairs of sensors")
        pairs = pairs.astype(np.int64)
    figures = {name: (float(v) if np.isfinite(v) else None) for name, v in zip(FIGURES, p[:head])}
    estimate = None
    if tracking:
        estimate = np.array(p[head + n * d:fixed])
        estimate = estimate if np.isfinite(estimate).all() else None
    return Snapshot(int(msg.step), figures, np.array(p[head:head + n * d]).reshape(n, d), estimate, pairs)
