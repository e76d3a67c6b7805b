"""``[network]`` keys of the faster estimators: ``momentum``, and what the graph resolves.

* ``estimator = "accelerated"``: ``momentum`` (a number in [0, 1)) is resolved, when
  absent, to the tracking momentum of the scenario's weights and rounds a step
  (:func:`consensus.estimators.accelerated.momentum_for`); ``momentum`` with any other estimator is
  an error.
* ``estimator = "finite_time"``: the graph sets the rounds a step takes (distinct
  eigenvalues of W minus one); ``rounds_per_step`` is resolved to that number, and a
  ``rounds_per_step`` given in the file must equal it.
* Neither runs with ``[faults]`` (departures, loss, stalls): the memory register of
  "accelerated" and the fixed spectrum of "finite_time" both assume every message of a
  fixed graph; a tracking run takes "dac" only (:mod:`scenarios.tracking_schema`).
"""

from consensus.estimators.accelerated import momentum_for
from consensus.estimators.finite_time import plan_for
from scenarios.fields import ScenarioError, read_float

__all__ = ["FAST_ESTIMATORS", "read_momentum", "resolve_estimator"]

#: Estimators added by this module (the others: "dac", "flow").
FAST_ESTIMATORS = ("accelerated", "finite_time")


def read_momentum(t, estimator):
    """Return ``network.momentum`` (None if absent), or raise naming the key."""
    value = read_float(t, "network", "momentum")
    if value is None:
        return None
    if not 0.0 <= value < 1.0:
        raise ScenarioError(f"network.momentum: expected a number in [0, 1), got {value:g}")
    if estimator != "accelerated":
        raise ScenarioError(f"network.momentum: only allowed with network.estimator = 'accelerated' "
                            f"(estimator is {estimator!r})")
    return value


def resolve_estimator(sc, edges):
    """Fill in the graph-dependent keys of the faster estimators in ``sc["network"]``.

    Parameters
    ----------
    sc : dict
        The scenario being validated, every table read.
    edges : tuple of (int, int)
        Its communication graph's edges (:func:`consensus.network.graphs.graph_edges`).
    """
    n = len(sc["sensors"]["positions"])
    net = sc.get("network")
    if net is None or net["estimator"] not in FAST_ESTIMATORS:
        return
    if "faults" in sc:
        raise ScenarioError(f"network.estimator: {net['estimator']!r} does not run with a [faults] table "
                            "(it needs every message of a fixed graph); use 'flow' or 'dac', or remove [faults]")
    if net["estimator"] == "accelerated":
        if net.get("momentum") is None:
            net["momentum"] = momentum_for(edges, n, net["weights"], net["rounds_per_step"])
        return
    try:
        rounds = plan_for(edges, n, net["weights"]).rounds
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if net["rounds_per_step"] is not None and net["rounds_per_step"] != rounds:
        raise ScenarioError(f"network.rounds_per_step: estimator 'finite_time' takes this graph's {rounds} "
                            f"rounds a step, got {net['rounds_per_step']}; remove the key or set it to {rounds}")
    net["rounds_per_step"] = rounds
