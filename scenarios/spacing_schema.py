"""``[control] safety_distance``: the distance a sensor keeps from the sensors it hears.

``safety_distance = d`` (a number > 0, optional) needs ``network.links = "range"`` and
``d < network.radius``. The resolved ``[control]`` table holds it only when given, so a
scenario without it resolves as before the key. :func:`spacing_of` builds the run's
:class:`~consensus.problem.spacing.Spacing` filter (``keep_connected`` and the safety distance).
"""

from scenarios.fields import ScenarioError, read_float

__all__ = ["SPACING_KEYS", "check_safety", "read_safety", "spacing_of"]

SPACING_KEYS = ("safety_distance",)


def read_safety(t):
    """Return ``{"safety_distance": d}`` from a ``[control]`` table ``t``, or ``{}`` when it has none."""
    if "safety_distance" not in t:
        return {}
    return {"safety_distance": read_float(t, "control", "safety_distance", low=0.0, low_open=True)}


def check_safety(sc):
    """Refuse a safety distance without range links, or not below the radius (once every table is read)."""
    d = sc["control"].get("safety_distance")
    if d is None:
        return
    net = sc.get("network", {})
    if net.get("links") != "range":
        raise ScenarioError('control.safety_distance: needs network.links = "range" (a sensor keeps its '
                            "distance from the sensors it hears)")
    if not d < net["radius"]:
        raise ScenarioError(f"control.safety_distance: expected a number < network.radius = {net['radius']:g}, "
                            f"got {d:g}")


def spacing_of(scenario):
    """Return the run's :class:`~consensus.problem.spacing.Spacing`, or None when it changes no step.

    None for fixed links, and for range links with ``keep_connected = false`` and no
    ``control.safety_distance``.
    """
    if scenario.links != "range":
        return None
    from consensus.problem.spacing import Spacing

    spacing = Spacing(scenario["network"]["radius"], scenario.hysteresis, scenario.keep_connected,
                      scenario["control"].get("safety_distance"))
    return spacing if spacing.active else None
