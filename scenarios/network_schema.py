"""The ``[network]`` table: the communication graph, its weights and the estimator of G_hat.

``graph = "proximity"`` is a radio range: an edge between two sensors whose initial
positions are within ``radius`` (scenario units) of each other. ``"random_geometric"``
ignores where the sensors are: its nodes are random points of the unit square (seeded
by ``seed``) and ``radius`` is in the square's units.
"""

from consensus.network.graphs import GRAPH_KINDS, WEIGHT_KINDS
from consensus.estimators.registry import available, get
from scenarios.estimator_schema import (default_estimator, read_compress, read_error_feedback,
                                       read_estimator_options, read_momentum, read_trigger,
                                       read_trigger_shape)
from scenarios.links_schema import LINK_KEYS, read_links
from scenarios.fields import Errors, ScenarioError, read_choice, read_float, read_int

__all__ = ["GRAPH_PARAMS", "GRAPH_PARAMS_OF", "NETWORK_KEYS", "default_estimator", "graph_params",
           "read_network"]

GRAPH_PARAMS = ("edges", "radius", "p", "k", "rows", "cols")
#: The parameters each graph kind reads (any other one is a mistake).
GRAPH_PARAMS_OF = {
    "edges": ("edges",),
    "random_geometric": ("radius",),
    "proximity": ("radius",),
    "erdos_renyi": ("p",),
    "watts_strogatz": ("k", "p"),
    "grid": ("rows", "cols"),
}
#: The parameters a graph kind cannot do without.
REQUIRED_PARAMS = {"edges": ("edges",), "proximity": ("radius",)}
NETWORK_KEYS = ("graph", "edges", "radius", "p", "k", "rows", "cols", "weights",
                "rounds_per_step", "estimator", "momentum", "timeout_s", "estimator_options", "trigger",
                "compress", "error_feedback", "trigger_initial", "trigger_decay", "deadband", *LINK_KEYS)
_NUMBERS = (
    ("radius", read_float, {"low": 0.0, "low_open": True}),
    ("p", read_float, {"low": 0.0, "high": 1.0, "low_open": True}),
    ("k", read_int, {"low": 2}),
    ("rows", read_int, {"low": 1}),
    ("cols", read_int, {"low": 1}),
)


def read_network(t, sc, fusion=None):
    """Return the resolved ``[network]`` table; every independent key's error in one pass.

    ``fusion`` is the raw ``tracking.fusion`` (see :func:`default_estimator`).
    """
    p, errors = "network", Errors()
    weights = errors.read(read_choice, t, p, "weights", WEIGHT_KINDS, default="metropolis")
    estimator = errors.read(read_choice, t, p, "estimator", available(),
                            default=default_estimator(weights, fusion))
    graph_rounds = estimator is not None and get(estimator).graph_rounds
    out = {
        "graph": errors.read(read_choice, t, p, "graph", GRAPH_KINDS, default="complete"),
        "weights": weights,
        # an estimator whose rounds the graph sets: None until then (scenarios.estimator_schema)
        "rounds_per_step": errors.read(read_int, t, p, "rounds_per_step", low=1, high=10_000,
                                       default=None if graph_rounds else 1),
        "estimator": estimator,
        "timeout_s": errors.read(read_float, t, p, "timeout_s", default=10.0, low=0.0, low_open=True),
    }
    if estimator is not None:
        momentum = errors.read(read_momentum, t, estimator)
        if momentum is not None:
            out["momentum"] = momentum
        options = errors.read(read_estimator_options, t, estimator)
        if options is not None:
            out["estimator_options"] = options
        for key, reader in (("trigger", read_trigger), ("compress", read_compress),
                            ("error_feedback", read_error_feedback),
                            *((key, read_trigger_shape(key)) for key in ("trigger_initial", "trigger_decay", "deadband"))):
            value = errors.read(reader, t, estimator)
            if value is not None:
                out[key] = value
    for key, reader, kw in _NUMBERS:
        value = errors.read(reader, t, p, key, **kw)
        if value is not None:
            out[key] = value
    if "edges" in t:
        out["edges"] = errors.read(_edges, t["edges"])
    if out["graph"] is not None:
        errors.read(_check_params, t, out["graph"])
    out.update(errors.read(read_links, t, out) or {})
    errors.check()
    return out


def _check_params(t, graph):
    errors = Errors()
    own = GRAPH_PARAMS_OF.get(graph, ())
    for key in REQUIRED_PARAMS.get(graph, ()):
        if key not in t:
            errors.add(ScenarioError(f"network.{key}: required when network.graph = {graph!r}"))
    for key in GRAPH_PARAMS:
        if key in t and key not in own:
            errors.add(ScenarioError(f"network.{key}: not a parameter of network.graph = {graph!r}"
                                     f" (its parameters: {', '.join(own) or 'none'})"))
    errors.check()


def _edges(value):
    if not isinstance(value, list):
        raise ScenarioError("network.edges: expected a list of [i, j] pairs")
    errors, out = Errors(), []
    for e, pair in enumerate(value):
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in pair)):
            errors.add(ScenarioError(f"network.edges[{e}]: expected a pair of integers [i, j], got {pair!r}"))
        else:
            out.append((pair[0], pair[1]))
    errors.check()
    return tuple(out)


def graph_params(resolved):
    """Return the keyword arguments of :func:`consensus.network.graphs.graph_edges` for a resolved scenario.

    The ``[network]`` graph parameters, and ``positions`` (the initial placement) for
    ``graph = "proximity"``; all-to-all (no ``[network]``) is ``{"kind": "complete"}``.
    """
    net = resolved.get("network", {"graph": "complete"})
    out = {"kind": net["graph"], "seed": resolved["seed"], **{k: net[k] for k in GRAPH_PARAMS if k in net}}
    if net["graph"] == "proximity":
        out["positions"] = resolved["sensors"]["positions"]
    return out
