"""``swarm sweep``: a scenario run over the Cartesian product of varied keys, in parallel.

- :mod:`agents.sweeps.grid` — the ``--vary`` values and their combinations;
- :mod:`agents.sweeps.worker` — one combination run in a worker process, as one row;
- :mod:`agents.sweeps.table` — ``sweep.csv`` (written as rows complete; read to resume);
- :mod:`agents.sweeps.runner` — local worker processes or a Dask cluster, the progress line;
- :mod:`agents.sweeps.plots` — ``steps_vs_rho.png``, ``optimality_error.png`` and one
  ``steps_ratio_vs_<key>.png`` per varied key.

The keys of another choice of a choosing key (``network.radius`` in a row with
``network.graph = "cycle"``) are found by :mod:`scenarios.foreign`.

From Python, :func:`agents.sweep` runs a sweep and returns its rows.
"""
