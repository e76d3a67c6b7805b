"""The distributed estimators of G_hat (Remark 1), each defined once, and their registry.

:func:`available` lists every estimator's name (the built-in ``accelerated``, ``dac``,
``finite_time`` and ``flow``, and those that installed packages add through the entry-point
group ``sensor_swarm.estimators``); :func:`get` returns one's definition
(:class:`~consensus.estimators.base.Estimator`). Each built-in estimator's module holds
its per-sensor form (what one sensor keeps, sends and does) and the runner of the whole
swarm in one process is :mod:`consensus.estimators.swarm`.

>>> from consensus import estimators
>>> estimators.available()[:4]
['accelerated', 'dac', 'finite_time', 'flow']
"""

import importlib

_EXPORTS = {
    "available": "registry", "get": "registry", "BUILTIN": "registry", "ENTRY_POINT_GROUP": "registry",
    "EstimatorNotFound": "registry",
    "Estimator": "base", "Hood": "base", "Node": "base", "Option": "base", "Setup": "base",
    "run_estimator": "swarm",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'consensus.estimators' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"consensus.estimators.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
