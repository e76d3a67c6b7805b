"""``swarm sweep``: a scenario run over the Cartesian product of varied keys, in parallel.

- :mod:`agents.sweeps.grid` — the ``--vary`` values and their combinations;
- :mod:`agents.sweeps.worker` — one combination run in a worker process, as one row;
- :mod:`agents.sweeps.table` — ``sweep.csv`` (written as rows complete; read to resume);
- :mod:`agents.sweeps.runner` — local worker processes or a Dask cluster, the progress line;
- :mod:`agents.sweeps.plots` — ``steps_vs_rho.png`` and ``optimality_error.png``.

From Python, :func:`agents.sweep` runs a sweep and returns its rows.
"""
