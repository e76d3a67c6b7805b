"""Version-1 scenario schema: validate a TOML table into a resolved :class:`Scenario`.

The loader is the one gate: everything inside trusts what it returns. Every error
names its key, e.g. ``sensors.positions[2]: expected 3 numbers, got 2``.
"""

from dataclasses import dataclass

import numpy as np

from consensus.network.graphs import GraphError, build_graph, graph_edges
from consensus.problem.law import Law
from consensus.problem.placement import MIN_RANGE
from consensus.problem.potentials import Altitude, Ellipse, NoPotential
from scenarios.estimator_schema import resolve_estimator
from scenarios.faults_schema import FAULT_KEYS, check_network, read_faults
from scenarios.links_schema import check_links
from scenarios.network_schema import NETWORK_KEYS, graph_params, read_network
from scenarios.output import OUTPUT_KEYS, read_output
from scenarios.sensors_schema import SENSOR_KEYS, read_sensors
from scenarios.tracking_schema import tracking_section
from scenarios.fields import (
    Errors,
    ScenarioError,
    describe,
    check_keys,
    read_choice,
    read_float,
    read_int,
    read_str,
    read_vector,
)

__all__ = ["SECTIONS", "Scenario", "validate"]

TOP_KEYS = ("name", "description", "dim", "seed")


def _target(t, sc):
    return {"position": read_vector(t, "target", "position", sc["dim"], required=True)}


def _constraint(t, sc):
    kind = read_choice(t, "constraint", "kind", ("none", "ellipse", "altitude"), default="none")
    allowed = {"none": ("kind",), "ellipse": ("kind", "center", "semi_axes"), "altitude": ("kind",)}
    errors = Errors()
    errors.read(check_keys, t, "constraint", allowed[kind])
    out = {"kind": kind}
    if kind == "ellipse" and sc["dim"] != 2:
        errors.add(ScenarioError(f"constraint.kind: 'ellipse' needs dim = 2, got dim = {sc['dim']}"))
    elif kind == "ellipse":
        out["center"] = errors.read(read_vector, t, "constraint", "center", 2, default=(0.0, 0.0))
        out["semi_axes"] = errors.read(read_vector, t, "constraint", "semi_axes", 2, required=True,
                                       positive=True)
    if kind == "altitude" and sc["dim"] != 3:
        errors.add(ScenarioError(f"constraint.kind: 'altitude' needs dim = 3, got dim = {sc['dim']}"))
    errors.check()
    return out


def _control(t, sc):
    p, errors = "control", Errors()
    out = {
        "k_I": errors.read(read_float, t, p, "k_I", default=1.0, low=0.0, low_open=True),
        "k_E": errors.read(read_float, t, p, "k_E", default=1.0, low=0.0, low_open=True),
        "step": errors.read(read_float, t, p, "step", default=0.1, low=0.0, low_open=True),
        "steps": errors.read(read_int, t, p, "steps", default=1500, low=0, high=10_000_000),
        "integrator": errors.read(read_choice, t, p, "integrator", ("euler", "rk4"), default="euler"),
        "tolerance": errors.read(read_float, t, p, "tolerance", default=0.0, low=0.0),
    }
    errors.check()
    return out


#: Table name -> (validator, allowed keys or None to let the validator check).
SECTIONS = {
    "target": (_target, ("position",)),
    "sensors": (read_sensors, SENSOR_KEYS),
    "constraint": (_constraint, None),
    "control": (_control, ("k_I", "k_E", "step", "steps", "integrator", "tolerance")),
    "network": (read_network, NETWORK_KEYS),
}
REQUIRED = ("target", "sensors")
#: Tables whose absence means something (no [network]: all-to-all communication).
OPTIONAL_ABSENT = ["network", "faults", "tracking"]
SECTIONS["tracking"] = (tracking_section, None)
SECTIONS["faults"] = (read_faults, FAULT_KEYS)  # after [tracking]: its steps bound the fault steps


#: The tables a table's reader needs: a table whose need failed is not read (its errors
#: would be consequences of the first).
NEEDS = {"sensors": ("target", "constraint"),  # a generated swarm (sensors.n) only
         "tracking": ("target", "sensors", "network"),
         "faults": ("sensors", "control", "network", "tracking")}
SECTIONS["output"] = (read_output, OUTPUT_KEYS)
OPTIONAL_ABSENT.append("output")
#: The order the tables are read in (``[sensors]`` may draw positions on the constraint);
#: the resolved scenario keeps the order of :data:`SECTIONS`.
READ_ORDER = ("target", "constraint", "sensors")


def validate(raw):
    """Return the :class:`Scenario` of a parsed TOML table, or raise :class:`ScenarioError`.

    The error lists every independent mistake found in one pass, one line each.
    """
    errors = Errors()
    errors.read(check_keys, raw, "", TOP_KEYS + tuple(SECTIONS))
    sc = {
        "name": errors.read(read_str, raw, "", "name", required=True),
        "description": errors.read(read_str, raw, "", "description", default="", allow_empty=True),
        "dim": errors.read(read_int, raw, "", "dim", required=True),
        "seed": errors.read(read_int, raw, "", "seed", default=0, low=0),
    }
    if sc["dim"] not in (2, 3):
        if sc["dim"] is not None:
            errors.add(ScenarioError(f"dim: expected 2 or 3, got {sc['dim']}"))
        errors.check()  # every table is read in dim dimensions
    failed = {key for key in TOP_KEYS if sc[key] is None}
    for section in READ_ORDER + tuple(s for s in SECTIONS if s not in READ_ORDER):
        errors.read(_read_section, raw, section, sc, failed)
    for needs, check in CROSS_CHECKS:
        if not failed.intersection(needs):
            errors.read(check, sc)
    errors.check()
    return Scenario({key: sc[key] for key in TOP_KEYS + tuple(SECTIONS) if key in sc})


def _read_section(raw, section, sc, failed):
    """Read one table into ``sc``; on an error, add ``section`` to ``failed`` and raise it."""
    reader, allowed = SECTIONS[section]
    if section not in raw and (section in REQUIRED or section in OPTIONAL_ABSENT):
        if section in REQUIRED:
            failed.add(section)
            raise ScenarioError(f"{section}: required table is missing")
        return
    needs = NEEDS.get(section, ())
    if section == "sensors" and not (isinstance(raw.get(section), dict) and "n" in raw[section]):
        needs = ()  # written positions read neither the target nor the constraint
    if failed.intersection(needs):
        failed.add(section)
        return
    table = raw.get(section, {})
    if not isinstance(table, dict):
        failed.add(section)
        raise ScenarioError(f"{section}: expected a table [{section}], got {describe(table)}")
    errors = Errors()
    if allowed is not None:
        errors.read(check_keys, table, section, allowed)
    extra = {"fusion": _fusion(raw)} if section == "network" else {}
    value = errors.read(reader, table, sc, **extra)
    if errors:
        failed.add(section)
    else:
        sc[section] = value
    errors.check()


def _fusion(raw):
    """Return the raw ``tracking.fusion`` ("central" if unsaid), or None without ``[tracking]``."""
    tracking = raw.get("tracking")
    if not isinstance(tracking, dict):
        return None
    return tracking.get("fusion", "central")


def _altitudes(sc):
    kind = sc["constraint"]["kind"]
    if kind == "altitude" and "altitudes" not in sc["sensors"]:
        raise ScenarioError("sensors.altitudes: required when constraint.kind = 'altitude'")
    if kind != "altitude" and "altitudes" in sc["sensors"]:
        raise ScenarioError(
            f"sensors.altitudes: only allowed with constraint.kind = 'altitude' (kind is {kind!r})"
        )


def _off_target(sc):
    ranges = np.linalg.norm(np.array(sc["sensors"]["positions"]) - np.array(sc["target"]["position"]), axis=1)
    for i in np.flatnonzero(ranges < MIN_RANGE)[:1]:
        raise ScenarioError(f"sensors.positions[{i}]: the sensor is at the target; its bearing is undefined")


def _integrator(sc):
    if sc["control"]["integrator"] == "rk4" and "network" in sc:
        raise ScenarioError(
            "control.integrator: 'rk4' runs the all-to-all law only; use 'euler' with a [network]"
        )


def _graph(sc):
    n = len(sc["sensors"]["positions"])
    try:
        edges = graph_edges(n=n, **graph_params(sc))
    except GraphError as exc:
        raise ScenarioError(str(exc)) from None
    check_network(sc)
    if sc.get("network", {}).get("estimator") is not None:
        resolve_estimator(sc, edges)


#: (tables a check reads, the check): a check runs only when none of its tables failed.
CROSS_CHECKS = (
    (("sensors", "constraint"), _altitudes),
    (("sensors", "target"), _off_target),
    (("control", "network"), _integrator),
    (("seed", "sensors", "network", "faults", "tracking"), _graph),
    (("network", "faults", "tracking"), check_links),
)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``resolved`` holds every key with its default filled in."""

    resolved: dict

    def __getitem__(self, section):
        return self.resolved[section]

    @property
    def name(self):
        return self.resolved["name"]

    @property
    def dim(self):
        return self.resolved["dim"]

    @property
    def seed(self):
        return self.resolved["seed"]

    @property
    def n(self):
        return len(self.resolved["sensors"]["positions"])

    @property
    def positions(self):
        """Return the initial placement, ndarray shape (n, dim)."""
        return np.array(self.resolved["sensors"]["positions"], dtype=float)

    @property
    def target(self):
        """Return the (initial) target estimate p, ndarray shape (dim,)."""
        return np.array(self.resolved["target"]["position"], dtype=float)

    @property
    def c(self):
        """Return the weights ``c_i = 1 / sigma_i``, ndarray shape (n,)."""
        return 1.0 / np.array(self.resolved["sensors"]["sigmas"], dtype=float)

    def potential(self):
        """Return the external potential of ``[constraint]``."""
        con = self.resolved["constraint"]
        if con["kind"] == "ellipse":
            return Ellipse(tuple(con["center"]), tuple(con["semi_axes"]))
        if con["kind"] == "altitude":
            return Altitude(tuple(self.resolved["sensors"]["altitudes"]))
        return NoPotential()

    def law(self, p=None):
        """Return the gradient :class:`~consensus.problem.law.Law` (target ``p`` if given)."""
        ctl = self.resolved["control"]
        return Law(
            p=self.target if p is None else np.asarray(p, dtype=float),
            c=self.c,
            potential=self.potential(),
            k_I=ctl["k_I"],
            k_E=ctl["k_E"],
            h=ctl["step"],
        )

    @property
    def timeout_s(self):
        """Return the longest any wait may take, in seconds (``network.timeout_s``)."""
        return self.resolved.get("network", {}).get("timeout_s", 10.0)

    @property
    def all_to_all(self):
        """Return True when the scenario has no ``[network]`` (the paper's all-to-all setting)."""
        return "network" not in self.resolved

    def graph(self):
        """Return the communication graph of ``[network]`` (complete if absent), nodes 0..n-1."""
        return build_graph(n=self.n, **graph_params(self.resolved))

    def graph_edges(self):
        """Return the edges ``(i, j)``, ``i < j``, sorted, of :meth:`graph`, without networkx."""
        return graph_edges(n=self.n, **graph_params(self.resolved))

    @property
    def links(self):
        """Return ``network.links``: "range" (links follow the positions) or "fixed" (also without [network])."""
        return self.resolved.get("network", {}).get("links", "fixed")

    @property
    def hysteresis(self):
        """Return ``network.hysteresis`` (0.0 for fixed links)."""
        return self.resolved.get("network", {}).get("hysteresis", 0.0)

    @property
    def keep_connected(self):
        """Return ``network.keep_connected``: True or False with range links, always False with fixed ones."""
        return self.resolved.get("network", {}).get("keep_connected", False)

    def range_links(self):
        """Return a :class:`~consensus.network.range_links.RangeLinks` at the initial placement, or None for fixed links."""
        if self.links != "range":
            return None
        from consensus.network.range_links import RangeLinks

        return RangeLinks(self.positions, self["network"]["radius"], self.hysteresis)
