"""``[network]`` keys of the estimator: its name, its own keys, its options, what the graph resolves.

Every estimator comes from the registry (:func:`consensus.estimators.available`,
:func:`consensus.estimators.get`): the built-in ones and those that installed packages add.

* ``estimator``: one of the registry's names (default: :func:`default_estimator`).
* ``momentum`` (estimator ``"accelerated"``, a number in [0, 1)) is resolved, when absent,
  to the tracking momentum of the scenario's weights and rounds a step; a key of
  ``[network]`` that the estimator does not declare (``network_keys``) is an error.
* ``[network.estimator_options]``: the keys the estimator declares (``options``), checked
  by its own declaration; an unknown key or a bad value is a one-line error naming the key.
* An estimator whose rounds the graph sets (``graph_rounds``: "finite_time") resolves
  ``rounds_per_step`` to that number; one given in the file must equal it.
* An estimator that does not declare ``runs_with_faults`` is refused with ``[faults]``.
* ``trigger`` (a number >= 0; 0, sending every round, when absent), ``compress`` (one of
  :data:`consensus.network.compress.COMPRESS_CHOICES`, "none" when absent) and
  ``error_feedback`` (true when absent): event-triggered and compressed rounds
  (:mod:`consensus.estimators.sparse`), for an estimator that declares ``sparse_rounds``;
  they run without ``[tracking]``, and with ``[faults]`` crashes (departures) but not
  ``restart_after_s``; with ``faults.loss`` only with an estimator that survives loss and
  no ``deadband``. ``trigger_initial``, ``trigger_decay``
  and ``deadband`` (numbers >= 0, 0 when absent) shape the trigger, only with ``trigger`` > 0.
"""

from consensus.estimators.registry import available, get
from consensus.estimators.sparse_loss import lossy_form
from consensus.network.compress import parse_compress
from scenarios.fields import ScenarioError, read_bool, read_float

__all__ = ["default_estimator", "estimator_names", "read_estimator_options", "read_momentum",
           "read_compress", "read_error_feedback", "read_trigger", "read_trigger_shape", "resolve_estimator"]


def default_estimator(weights, fusion=None):
    """Return the default ``network.estimator``: "flow", or "dac" where "flow" cannot run.

    "flow" survives departures and lost messages and equals "dac" to round-off without
    faults, so a scenario that says nothing is crash-tolerant. "dac" (the paper's plain
    iteration) stays the default where "flow" is not available: weights other than
    Metropolis, and a ``[tracking]`` run with the central fusion (``fusion``: the raw
    ``tracking.fusion``, "central" when a ``[tracking]`` table does not say, None without one).
    """
    return "flow" if weights == "metropolis" and fusion in (None, "consensus") else "dac"


def estimator_names(capability):
    """Return the estimators that declare ``capability``, quoted, e.g. ``"'dac' or 'flow'"``."""
    names = [name for name in available() if getattr(get(name), capability)]
    return " or ".join(repr(name) for name in names) or "none"


def read_momentum(t, estimator):
    """Return ``network.momentum`` (None if absent), or raise naming the key."""
    value = read_float(t, "network", "momentum")
    if value is None:
        return None
    if not 0.0 <= value < 1.0:
        raise ScenarioError(f"network.momentum: expected a number in [0, 1), got {value:g}")
    if "momentum" not in get(estimator).network_keys:
        takers = [name for name in available() if "momentum" in get(name).network_keys]
        raise ScenarioError(f"network.momentum: only allowed with network.estimator = "
                            f"{' or '.join(repr(n) for n in takers)} (estimator is {estimator!r})")
    return value


def read_trigger(t, estimator):
    """Return ``network.trigger`` (None if absent), or raise naming the key."""
    value = read_float(t, "network", "trigger", low=0.0)
    if value and not get(estimator).sparse_rounds:
        raise ScenarioError(f"network.trigger: only allowed with network.estimator = "
                            f"{estimator_names('sparse_rounds')} (estimator is {estimator!r})")
    return value


def read_trigger_shape(key):
    """Return the reader of ``network.<key>``, a number >= 0 that shapes ``network.trigger``
    (``trigger_initial``, ``trigger_decay``, ``deadband``: only with ``network.trigger`` > 0)."""

    def read(t, estimator):
        value = read_float(t, "network", key, low=0.0)
        trigger = t.get("trigger")
        if value and not (isinstance(trigger, (int, float)) and not isinstance(trigger, bool) and trigger > 0):
            raise ScenarioError(f"network.{key}: only allowed with network.trigger > 0 (it shapes the trigger)")
        return value

    return read


def read_compress(t, estimator):
    """Return ``network.compress`` (None if absent), checked; the state's size is checked later."""
    value = t.get("compress")
    if value is None:
        return None
    try:
        codec = parse_compress(value)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if codec is not None and not get(estimator).sparse_rounds:
        raise ScenarioError(f"network.compress: only allowed with network.estimator = "
                            f"{estimator_names('sparse_rounds')} (estimator is {estimator!r})")
    return value


def read_error_feedback(t, estimator):
    """Return ``network.error_feedback`` (None if absent)."""
    return read_bool(t, "network", "error_feedback")


def read_estimator_options(t, estimator):
    """Return the resolved ``[network.estimator_options]`` (None when the file has no such table)."""
    table = t.get("estimator_options")
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ScenarioError("network.estimator_options: expected a table of the estimator's options")
    try:
        return get(estimator).resolve(table)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


def _check_sparse(sc, net):
    """Refuse event-triggered or compressed rounds where they do not run, naming the key."""
    codec = parse_compress(net.get("compress", "none"))
    key = "network.trigger" if net.get("trigger") else "network.compress" if codec is not None else None
    if key is None:
        return
    if "tracking" in sc:
        raise ScenarioError(f"{key}: event-triggered and compressed rounds do not run with a [tracking] "
                            f"table (the information block has no public copy); remove {key} or [tracking]")
    _check_sparse_faults(sc.get("faults"), net, key)
    if codec is not None:
        dim = sc["dim"]
        try:
            codec.check(dim * dim, "network.compress")
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None


def _check_sparse_faults(faults, net, key):
    """Departures are survived (both ends drop the edge), lost messages with "flow" and no deadband
    (:func:`consensus.estimators.sparse_loss.lossy_form`); rejoins are not."""
    if faults is None:
        return
    if faults.get("loss", 0.0) > 0.0:
        try:
            lossy_form(get(net["estimator"]), net)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
    for k, crash in enumerate(faults.get("crashes", ())):
        if "restart_after_s" in crash:
            raise ScenarioError(f"faults.crashes[{k}].restart_after_s: a sensor cannot rejoin event-triggered or "
                                "compressed rounds (its copies of its neighbours would start at zero); "
                                f"remove it or {key}")


def resolve_estimator(sc, edges):
    """Fill in the graph-dependent keys of the estimator in ``sc["network"]``.

    Parameters
    ----------
    sc : dict
        The scenario being validated, every table read.
    edges : tuple of (int, int)
        Its communication graph's edges (:func:`consensus.network.graphs.graph_edges`).
    """
    net = sc.get("network")
    if net is None:
        return
    estimator = get(net["estimator"])
    if "faults" in sc and not estimator.runs_with_faults:
        raise ScenarioError(f"network.estimator: {net['estimator']!r} does not run with a [faults] table "
                            f"(it needs every message of a fixed graph); use {estimator_names('runs_with_faults')}, "
                            "or remove [faults]")
    _check_sparse(sc, net)
    try:
        estimator.resolve_network(net, edges, len(sc["sensors"]["positions"]))
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
