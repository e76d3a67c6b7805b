"""``swarm sweep``: a scenario run over the Cartesian product of varied keys, in parallel.

- :mod:`agents.sweep.grid` — the ``--vary`` values and their combinations;
- :mod:`agents.sweep.worker` — one combination run in a worker process, as one row;
- :mod:`agents.sweep.table` — ``sweep.csv`` (written as rows complete; read to resume);
- :mod:`agents.sweep.runner` — local worker processes or a Dask cluster, the progress line;
- :mod:`agents.sweep.plots` — ``steps_vs_rho.png`` and ``optimality_error.png``.

The package is callable: ``agents.sweep(scenario, vary, ...)`` is :func:`agents.api.sweep`.
"""

import sys as _sys
import types as _types


class _CallableModule(_types.ModuleType):
    """This package, callable: ``agents.sweep(scenario, vary, ...)`` is :func:`agents.api.sweep`."""

    def __call__(self, scenario, vary, **options):
        from agents.api import sweep

        return sweep(scenario, vary, **options)


_sys.modules[__name__].__class__ = _CallableModule
