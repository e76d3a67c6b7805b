"""The ``[output]`` table: how much of the trajectory a run keeps.

```toml
[output]
every = 10     # store positions and G_hat every 10th step (and always the last one)
```

The per-step measures (objective, optimality error, V_E, consensus error) are kept at
every step whatever ``every`` is. Without ``[output]`` (or without ``every``) the value
is :func:`default_every` of the run's size: every step while ``n x steps`` is at most
:data:`STORED_BUDGET` sensor-steps, and above that the smallest ``every`` that keeps
``n x steps / every`` within it (about 190 MB of positions and ``G_hat`` in 3D).
"""

from scenarios.fields import read_int
from scenarios.tracking_schema import gradient_step_count

__all__ = ["OUTPUT_KEYS", "STORED_BUDGET", "default_every", "output_every", "read_output"]

OUTPUT_KEYS = ("every",)
#: Sensor-steps of positions and G_hat a run keeps by default.
STORED_BUDGET = 2_000_000


def default_every(n, steps):
    """Return the smallest ``every >= 1`` with ``n * steps / every <= STORED_BUDGET``.

    Examples
    --------
    >>> default_every(30, 1500), default_every(1000, 2000), default_every(100_000, 1000)
    (1, 1, 50)
    """
    return max(1, -(-n * steps // STORED_BUDGET))


def read_output(t, sc):
    """Return the resolved ``[output]`` table: ``every`` as given, or its default by size."""
    every = read_int(t, "output", "every", low=1, high=10_000_000)
    if every is None:
        steps = sc["tracking"]["steps"] * sc["tracking"]["gradient_steps_per_update"] \
            if "tracking" in sc else sc["control"]["steps"]
        every = default_every(len(sc["sensors"]["positions"]), steps)
    return {"every": every}


def output_every(scenario):
    """Return the ``every`` of a scenario: ``output.every``, or :func:`default_every` of its size."""
    table = scenario.resolved.get("output")
    if table is not None:
        return table["every"]
    return default_every(scenario.n, gradient_step_count(scenario))
