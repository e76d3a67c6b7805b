"""The registry of estimators: the one list of their names, and the outside ones.

The built-in estimators are :data:`BUILTIN`; a package adds one by declaring an entry
point in the group :data:`ENTRY_POINT_GROUP`, whose object is an
:class:`~consensus.estimators.base.Estimator` (or its class) with the same name::

    [project.entry-points."sensor_swarm.estimators"]
    lazy_dac = "lazy_dac:LazyDac"

Every reader of ``network.estimator`` (the schema, the plan, the engines, the summary,
the view) asks here. Definitions are imported on first use, so the registry itself is light.
"""

import importlib

from consensus.estimators.base import Estimator

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "EstimatorNotFound", "available", "get"]

#: The built-in estimators: ``network.estimator`` -> ``"module:attribute"`` of its definition.
BUILTIN = {
    "accelerated": "consensus.estimators.accelerated:ACCELERATED",
    "dac": "consensus.estimators.dac:DAC",
    "finite_time": "consensus.estimators.finite_time:FINITE_TIME",
    "flow": "consensus.estimators.flow:FLOW",
}
#: The entry-point group of outside estimators.
ENTRY_POINT_GROUP = "sensor_swarm.estimators"

_loaded: dict = {}
_outside: dict | None = None


class EstimatorNotFound(ValueError):
    """``network.estimator`` names no estimator of the registry."""


def _entry_points() -> dict:
    """Return ``{name: entry point}`` of the outside estimators (read once per process)."""
    global _outside
    if _outside is None:
        from importlib.metadata import entry_points

        _outside = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name not in BUILTIN}
    return _outside


def available() -> list:
    """Return the sorted names of every estimator: the built-in ones and the installed outside ones.

    Examples
    --------
    >>> {"accelerated", "dac", "finite_time", "flow"} <= set(available())
    True
    """
    return sorted({*BUILTIN, *_entry_points()})


def get(name: str) -> Estimator:
    """Return the :class:`~consensus.estimators.base.Estimator` called ``name``.

    Raises
    ------
    EstimatorNotFound
        If no built-in or installed estimator has that name.

    Examples
    --------
    >>> get("flow").survives_departures
    True
    """
    hit = _loaded.get(name)
    if hit is not None:
        return hit
    if name in BUILTIN:
        module, attr = BUILTIN[name].split(":")
        value = getattr(importlib.import_module(module), attr)
    elif isinstance(name, str) and name in _entry_points():
        value = _entry_points()[name].load()
    else:
        raise EstimatorNotFound(f"network.estimator: expected one of {', '.join(available())}, got {name!r}")
    estimator = value() if isinstance(value, type) else value
    if not isinstance(estimator, Estimator) or estimator.name != name:
        raise EstimatorNotFound(f"network.estimator: the entry point {name!r} gives {value!r}, not an "
                                f"Estimator named {name!r}")
    _loaded[name] = estimator
    return estimator
