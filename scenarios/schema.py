"""Version-1 scenario schema: validate a TOML table into a resolved :class:`Scenario`.

The loader is the one gate: everything inside trusts what it returns. Every error
names its key, e.g. ``sensors.positions[2]: expected 3 numbers, got 2``.
"""

from dataclasses import dataclass

import numpy as np

from consensus.graphs import GRAPH_KINDS, GraphError, build_graph, graph_edges
from consensus.law import Law
from consensus.placement import MIN_RANGE
from consensus.potentials import Altitude, Ellipse, NoPotential
from scenarios.faults_schema import FAULT_KEYS, check_network, read_faults
from scenarios.output import OUTPUT_KEYS, read_output
from scenarios.sensors_schema import SENSOR_KEYS, read_sensors
from scenarios.tracking_schema import tracking_section
from scenarios.fields import (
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
    check_keys(t, "constraint", allowed[kind])
    out = {"kind": kind}
    if kind == "ellipse":
        if sc["dim"] != 2:
            raise ScenarioError(f"constraint.kind: 'ellipse' needs dim = 2, got dim = {sc['dim']}")
        out["center"] = read_vector(t, "constraint", "center", 2, default=(0.0, 0.0))
        out["semi_axes"] = read_vector(t, "constraint", "semi_axes", 2, required=True, positive=True)
    if kind == "altitude" and sc["dim"] != 3:
        raise ScenarioError(f"constraint.kind: 'altitude' needs dim = 3, got dim = {sc['dim']}")
    return out


def _control(t, sc):
    p = "control"
    return {
        "k_I": read_float(t, p, "k_I", default=1.0, low=0.0, low_open=True),
        "k_E": read_float(t, p, "k_E", default=1.0, low=0.0, low_open=True),
        "step": read_float(t, p, "step", default=0.1, low=0.0, low_open=True),
        "steps": read_int(t, p, "steps", default=1500, low=0, high=10_000_000),
        "integrator": read_choice(t, p, "integrator", ("euler", "rk4"), default="euler"),
        "tolerance": read_float(t, p, "tolerance", default=0.0, low=0.0),
    }


def _network(t, sc):
    p = "network"
    out = {
        "graph": read_choice(t, p, "graph", GRAPH_KINDS, default="complete"),
        "weights": read_choice(t, p, "weights", ("metropolis", "max_degree"), default="metropolis"),
        "rounds_per_step": read_int(t, p, "rounds_per_step", default=1, low=1, high=10_000),
        "estimator": read_choice(t, p, "estimator", ESTIMATORS, default="dac"),
        "timeout_s": read_float(t, p, "timeout_s", default=10.0, low=0.0, low_open=True),
    }
    for key, reader, kw in (
        ("radius", read_float, {"low": 0.0, "low_open": True}),
        ("p", read_float, {"low": 0.0, "high": 1.0, "low_open": True}),
        ("k", read_int, {"low": 2}),
        ("rows", read_int, {"low": 1}),
        ("cols", read_int, {"low": 1}),
    ):
        value = reader(t, p, key, **kw)
        if value is not None:
            out[key] = value
    if "edges" in t:
        out["edges"] = _edges(t["edges"])
    if out["graph"] == "edges" and "edges" not in out:
        raise ScenarioError("network.edges: required when network.graph = 'edges'")
    for key in GRAPH_PARAMS:
        if key in out and key not in GRAPH_PARAMS_OF.get(out["graph"], ()):
            raise ScenarioError(
                f"network.{key}: not a parameter of network.graph = {out['graph']!r}"
                f" (its parameters: {', '.join(GRAPH_PARAMS_OF.get(out['graph'], ())) or 'none'})"
            )
    return out


GRAPH_PARAMS = ("edges", "radius", "p", "k", "rows", "cols")
#: The parameters each graph kind reads (any other one is a mistake).
GRAPH_PARAMS_OF = {
    "edges": ("edges",),
    "random_geometric": ("radius",),
    "erdos_renyi": ("p",),
    "watts_strogatz": ("k", "p"),
    "grid": ("rows", "cols"),
}


def _edges(value):
    if not isinstance(value, list):
        raise ScenarioError("network.edges: expected a list of [i, j] pairs")
    out = []
    for e, pair in enumerate(value):
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in pair)):
            raise ScenarioError(f"network.edges[{e}]: expected a pair of integers [i, j], got {pair!r}")
        out.append((pair[0], pair[1]))
    return tuple(out)


#: Estimators of G_hat known to the engines ("dac" is the default of DESIGN.md).
ESTIMATORS = ["dac", "flow"]

#: Table name -> (validator, allowed keys or None to let the validator check).
SECTIONS = {
    "target": (_target, ("position",)),
    "sensors": (read_sensors, SENSOR_KEYS),
    "constraint": (_constraint, None),
    "control": (_control, ("k_I", "k_E", "step", "steps", "integrator", "tolerance")),
    "network": (_network, ("graph", "edges", "radius", "p", "k", "rows", "cols", "weights",
                           "rounds_per_step", "estimator", "timeout_s")),
}
REQUIRED = ("target", "sensors")
#: Tables whose absence means something (no [network]: all-to-all communication).
OPTIONAL_ABSENT = ["network", "faults", "tracking"]
SECTIONS["faults"] = (read_faults, FAULT_KEYS)
SECTIONS["tracking"] = (tracking_section, None)
SECTIONS["output"] = (read_output, OUTPUT_KEYS)
OPTIONAL_ABSENT.append("output")
#: The order the tables are read in (``[sensors]`` may draw positions on the constraint);
#: the resolved scenario keeps the order of :data:`SECTIONS`.
READ_ORDER = ("target", "constraint", "sensors")


def validate(raw):
    """Return the :class:`Scenario` of a parsed TOML table, or raise :class:`ScenarioError`."""
    check_keys(raw, "", TOP_KEYS + tuple(SECTIONS))
    sc = {
        "name": read_str(raw, "", "name", required=True),
        "description": read_str(raw, "", "description", default="", allow_empty=True),
        "dim": read_int(raw, "", "dim", required=True),
        "seed": read_int(raw, "", "seed", default=0, low=0),
    }
    if sc["dim"] not in (2, 3):
        raise ScenarioError(f"dim: expected 2 or 3, got {sc['dim']}")
    for section in READ_ORDER + tuple(s for s in SECTIONS if s not in READ_ORDER):
        reader, allowed = SECTIONS[section]
        if section not in raw and section in REQUIRED:
            raise ScenarioError(f"{section}: required table is missing")
        if section not in raw and section in OPTIONAL_ABSENT:
            continue
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{section}: expected a table [{section}], got {describe(table)}")
        if allowed is not None:
            check_keys(table, section, allowed)
        sc[section] = reader(table, sc)
    _cross_checks(sc)
    return Scenario({key: sc[key] for key in TOP_KEYS + tuple(SECTIONS) if key in sc})


def _cross_checks(sc):
    n = len(sc["sensors"]["positions"])
    kind = sc["constraint"]["kind"]
    if kind == "altitude" and "altitudes" not in sc["sensors"]:
        raise ScenarioError("sensors.altitudes: required when constraint.kind = 'altitude'")
    if kind != "altitude" and "altitudes" in sc["sensors"]:
        raise ScenarioError(
            f"sensors.altitudes: only allowed with constraint.kind = 'altitude' (kind is {kind!r})"
        )
    ranges = np.linalg.norm(np.array(sc["sensors"]["positions"]) - np.array(sc["target"]["position"]), axis=1)
    for i in np.flatnonzero(ranges < MIN_RANGE)[:1]:
        raise ScenarioError(f"sensors.positions[{i}]: the sensor is at the target; its bearing is undefined")
    if sc["control"]["integrator"] == "rk4" and "network" in sc:
        raise ScenarioError(
            "control.integrator: 'rk4' runs the all-to-all law only; use 'euler' with a [network]"
        )
    net = sc.get("network", {"graph": "complete"})
    try:
        graph_edges(net["graph"], n, seed=sc["seed"], **_graph_params(net))
    except GraphError as exc:
        raise ScenarioError(str(exc)) from None
    check_network(sc)


def _graph_params(net):
    return {k: net[k] for k in GRAPH_PARAMS if k in net}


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
        """Return the gradient :class:`~consensus.law.Law` (target ``p`` if given)."""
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
        net = self.resolved.get("network", {"graph": "complete"})
        return build_graph(net["graph"], self.n, seed=self.seed, **_graph_params(net))
