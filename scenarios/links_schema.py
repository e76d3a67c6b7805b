"""``[network]`` keys of range links: ``links``, ``hysteresis``, ``keep_connected``.

* ``links = "fixed" | "range"`` ("fixed" when absent: the graph of the initial placement
  for the whole run). ``"range"`` needs ``graph = "proximity"``: the links of each step are
  decided by the positions at its start (:mod:`consensus.network.range_links`).
* ``hysteresis`` (a number >= 0, 0 when absent) and ``keep_connected`` (true when absent)
  only with ``links = "range"``.
* Range links run with an estimator that declares ``survives_link_changes`` ("dac",
  "flow"), Metropolis weights, every message of every round (no ``trigger``, no
  ``compress``), no ``[tracking]`` and no rejoin (``restart_after_s``).

The resolved ``[network]`` table holds ``links``, ``hysteresis`` and ``keep_connected``
only for a range run, so a fixed-links scenario resolves as it did before these keys.
"""

from consensus.estimators.registry import get
from scenarios.estimator_schema import estimator_names
from scenarios.fields import Errors, ScenarioError, read_bool, read_choice, read_float

__all__ = ["LINK_CHOICES", "LINK_KEYS", "check_links", "read_links"]

LINK_CHOICES = ("fixed", "range")
LINK_KEYS = ("links", "hysteresis", "keep_connected")
_RANGE = 'network.links = "range"'


def read_links(t, net):
    """Return the range keys of a ``[network]`` table ``t`` whose other keys resolved to ``net``.

    An empty dict for fixed links; ``{"links": "range", "hysteresis": h, "keep_connected": b}``
    for range links. Raises :class:`ScenarioError` naming the key.
    """
    p, errors = "network", Errors()
    links = errors.read(read_choice, t, p, "links", LINK_CHOICES, default="fixed")
    hysteresis = errors.read(read_float, t, p, "hysteresis", default=0.0, low=0.0)
    keep = errors.read(read_bool, t, p, "keep_connected", default=True)
    errors.check()
    if links != "range":
        for key in ("hysteresis", "keep_connected"):
            if key in t:
                errors.add(ScenarioError(f"network.{key}: only allowed with {_RANGE} (links are fixed)"))
        errors.check()
        return {}
    if net.get("graph") not in (None, "proximity"):
        errors.add(ScenarioError('network.links: "range" needs network.graph = "proximity" '
                                 "(the radio range decides the links)"))
    errors.read(_check_rounds, net)
    errors.check()
    return {"links": "range", "hysteresis": hysteresis, "keep_connected": keep}


def _check_rounds(net):
    """The estimator, its weights and its rounds must survive links that go down and come up."""
    name = net.get("estimator")
    if name is None:
        return
    if not get(name).survives_link_changes:
        raise ScenarioError(f"network.estimator: {name!r} does not run with {_RANGE} (a link that goes down "
                            f"or comes up would bias it); use {estimator_names('survives_link_changes')}")
    if net.get("weights") not in (None, "metropolis"):
        raise ScenarioError(f"network.weights: {net['weights']!r} is not available with {_RANGE}; use "
                            "'metropolis' (weights from the degrees in the messages)")
    for key in ("trigger", "compress"):
        if net.get(key) not in (None, 0.0, "none"):
            raise ScenarioError(f"network.{key}: event-triggered and compressed rounds do not run with {_RANGE} "
                                "(a new neighbour holds no copy)")


def check_links(sc):
    """Refuse the tables a range run does not go with (called once every table is read)."""
    if sc.get("network", {}).get("links") != "range":
        return
    if "tracking" in sc:
        raise ScenarioError(f"network.links: \"range\" does not run with a [tracking] table; remove "
                            f"[tracking] or network.links")
    for k, crash in enumerate(sc.get("faults", {}).get("crashes", ())):
        if "restart_after_s" in crash:
            raise ScenarioError(f"faults.crashes[{k}].restart_after_s: a sensor cannot rejoin a run with {_RANGE}")
