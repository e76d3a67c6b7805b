"""Keys that belong to another choice of a choosing key: ``network.radius`` under ``graph = "cycle"``.

A scenario is one choice of each choosing key (``network.graph``, ``tracking.motion``);
the parameters of the other choices are mistakes there. A sweep that varies the choice
meets them on every row that picks another one: :func:`foreign_keys` names them in the raw
(not yet validated) table, :func:`drop_foreign` removes them.
"""

from consensus.network.graphs import GRAPH_KINDS
from consensus.tracking.motion import MOTIONS
from scenarios.network_schema import GRAPH_PARAMS, GRAPH_PARAMS_OF

__all__ = ["drop_foreign", "foreign_keys"]


def _choices():
    """Yield ``(table, choosing key, default, {choice: own keys}, every choice's keys)``."""
    yield ("network", "graph", "complete", {kind: GRAPH_PARAMS_OF.get(kind, ()) for kind in GRAPH_KINDS},
           GRAPH_PARAMS)
    motion_keys = tuple(dict.fromkeys(k for _, names in MOTIONS.values() for k in names))
    yield "tracking", "motion", None, {kind: names for kind, (_, names) in MOTIONS.items()}, motion_keys


def foreign_keys(raw):
    """Return ``[(dotted key, message)]`` of the keys of ``raw`` that another choice reads.

    A choice the schema does not know (or a table that is no table) gives nothing here:
    validation names it.

    Examples
    --------
    >>> foreign_keys({"network": {"graph": "cycle", "radius": 0.3}})
    [('network.radius', "network.radius: not a parameter of network.graph = 'cycle' (its parameters: none)")]
    >>> foreign_keys({"network": {"graph": "random_geometric", "radius": 0.3}})
    []
    """
    out = []
    for table, chooser, default, own_of, every in _choices():
        t = raw.get(table)
        if not isinstance(t, dict):
            continue
        choice = t.get(chooser, default)
        if not isinstance(choice, str) or choice not in own_of:
            continue
        own = own_of[choice]
        for key in every:
            if key in t and key not in own:
                out.append((f"{table}.{key}", f"{table}.{key}: not a parameter of {table}.{chooser} = "
                                              f"{choice!r} (its parameters: {', '.join(own) or 'none'})"))
    return out


def drop_foreign(raw):
    """Remove the keys :func:`foreign_keys` names from ``raw`` in place; return their dotted names."""
    dropped = [key for key, _ in foreign_keys(raw)]
    for key in dropped:
        table, last = key.split(".")
        del raw[table][last]
    return dropped
