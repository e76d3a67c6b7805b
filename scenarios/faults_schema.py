"""The ``[faults]`` table: scheduled crashes, stalls, message loss and delay.

```toml
[faults]
crashes = [{agent = 3, step = 100, mode = "kill"}]   # "kill": SIGKILL from the launcher; "exit": the agent exits
# crashes[k].restart_after_s = T (> 0, optional): the launcher starts a fresh process for that
# sensor T s after it died, and it rejoins the running swarm (estimator "flow", no [tracking])
stalls = [{agent = 2, step = 50}]                    # the agent stays alive but stops sending
loss = 0.1                                           # probability that one round message is lost
delay_s = 0.0                                        # up to this much extra latency per round message
```
"""

from consensus.estimators.registry import get
from scenarios.estimator_schema import estimator_names
from scenarios.fields import Errors, ScenarioError, check_keys, read_choice, read_float, read_int
from scenarios.tracking_schema import check_faults

__all__ = ["FAULT_KEYS", "check_network", "read_faults"]

FAULT_KEYS = ("crashes", "stalls", "loss", "delay_s")


def read_faults(t, sc):
    """Return the resolved ``[faults]`` table (see the module docstring)."""
    n = len(sc["sensors"]["positions"])
    check_faults(sc)
    steps = _gradient_steps(sc)
    errors = Errors()
    out = {
        "crashes": errors.read(_events, t, "crashes", n, steps, modes=("kill", "exit")),
        "stalls": errors.read(_events, t, "stalls", n, steps),
        "loss": errors.read(read_float, t, "faults", "loss", default=0.0, low=0.0, high=0.9),
        "delay_s": errors.read(read_float, t, "faults", "delay_s", default=0.0, low=0.0, high=1.0),
    }
    errors.check()
    seen = {}
    for kind in ("crashes", "stalls"):
        for k, event in enumerate(out[kind]):
            if event["agent"] in seen:
                raise ScenarioError(
                    f"faults.{kind}[{k}].agent: agent {event['agent']} already has a fault in {seen[event['agent']]}"
                )
            seen[event["agent"]] = f"faults.{kind}"
    if "network" not in sc and (out["crashes"] or out["stalls"] or out["loss"] > 0):
        raise ScenarioError("faults: crashes, stalls and loss need a [network] (the all-to-all setting has no estimator to keep)")
    return out


def _gradient_steps(sc):
    """Return the gradient steps of the run: ``control.steps``, or those of ``[tracking]``."""
    t = sc.get("tracking")
    if t is None:
        return sc["control"]["steps"]
    return t["steps"] * t["gradient_steps_per_update"]


def check_network(sc):
    """Refuse what the fault-surviving estimators cannot do (called after every table is read).

    An estimator that survives departures ("flow"), and any run with ``[faults]``,
    recompute Metropolis weights from the degrees in the messages when neighbours leave:
    max-degree weights would need the largest degree of a graph nobody knows any more.
    A ``restart_after_s`` (a rejoin) needs such an estimator and no ``[tracking]``.
    """
    net = sc.get("network")
    _check_restarts(sc)
    if net is None:
        return
    robust = get(net["estimator"]).survives_departures
    if not robust and "faults" not in sc:
        return
    if net["weights"] != "metropolis":
        why = f"estimator {net['estimator']!r}" if robust else "a [faults] table"
        raise ScenarioError(f"network.weights: {net['weights']!r} is not available with {why}; "
                            "use 'metropolis' (weights from the degrees in the messages)")


def _check_restarts(sc):
    """A rejoin re-admits the sensor into an estimator that survives departures ("flow")."""
    for k, crash in enumerate(sc.get("faults", {}).get("crashes", ())):
        if "restart_after_s" not in crash:
            continue
        key = f"faults.crashes[{k}].restart_after_s"
        if "tracking" in sc:
            raise ScenarioError(f"{key}: a sensor cannot rejoin a [tracking] run")
        if not get(sc["network"]["estimator"]).survives_departures:
            raise ScenarioError(f"{key}: a sensor rejoins only with network.estimator = "
                                f"{estimator_names('survives_departures')}, got {sc['network']['estimator']!r}")


def _events(t, key, n, steps, modes=None):
    if key not in t:
        return []
    events = t[key]
    if not isinstance(events, list):
        raise ScenarioError(f"faults.{key}: expected a list of tables like {{agent = 1, step = 10}}")
    out, errors = [], Errors()
    for k, event in enumerate(events):
        prefix = f"faults.{key}[{k}]"
        allowed = ("agent", "step", "mode", "restart_after_s") if modes else ("agent", "step")
        errors.read(check_keys, event, prefix, allowed)
        if not isinstance(event, dict):
            continue
        item = {
            "agent": errors.read(read_int, event, prefix, "agent", required=True, low=0, high=n - 1),
            "step": errors.read(read_int, event, prefix, "step", required=True, low=1, high=max(steps, 1)),
        }
        if modes:
            item["mode"] = errors.read(read_choice, event, prefix, "mode", modes, default="kill")
            restart = errors.read(read_float, event, prefix, "restart_after_s", low=0.0, low_open=True,
                                  high=3600.0)
            if restart is not None:
                item["restart_after_s"] = restart
        out.append(item)
    errors.check()
    return out
