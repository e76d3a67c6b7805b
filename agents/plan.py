"""The run plan: the facts a scenario asks of the processes engine, computed once.

Every role (launcher, monitor, agent) used to derive these facts itself; now
:func:`plan_run` computes them once from the scenario and every role reads the same
:class:`RunPlan`: the graph's neighbour lists and degrees, which estimator and which
sensor loop run, whether departures are survived, the start-up allowance, the link
lease and the monitor's silence bound.

Nothing here opens a session or a file: the plan is pure, so the agent processes,
which compute it from the same resolved scenario file, all get the same one.
"""

from dataclasses import dataclass

from consensus.estimators.base import Setup
from consensus.estimators.registry import get as get_estimator
from consensus.estimators.sparse import sparse_form
from consensus.estimators.sparse_loss import lossy_form
from consensus.network.graphs import local_weight_table, local_weights, neighbour_lists
from consensus.tracking.weighted import block_size
from scenarios.fields import ScenarioError
from scenarios.tracking_schema import gradient_step_count

__all__ = ["RunPlan", "check_supported", "estimator_of", "estimator_setup", "faults_of", "plan_run", "range_of"]

#: The resolved ``[faults]`` table of a scenario without one.
NO_FAULTS = {"crashes": [], "stalls": [], "loss": 0.0, "delay_s": 0.0}


@dataclass(frozen=True)
class RunPlan:
    """What the processes engine needs to know of a scenario, for every role.

    Attributes
    ----------
    n, dim : int
    neighbours : tuple of tuple of int
        ``neighbours[i]``: the sorted ids whose round messages sensor ``i`` uses (every
        other sensor without ``[network]``).
    degrees : tuple of int
        ``degrees[i] = len(neighbours[i])``.
    estimator : str or None
        ``network.estimator``, None for the all-to-all law.
    tracking : bool
        The scenario has ``[tracking]``.
    survives_departures : bool
        The agents run the fault-surviving loop (estimator ``"flow"`` or a ``[faults]``
        table, with ``[network]``).
    steps : int
        Gradient steps of the run (``tracking.steps x gradient_steps_per_update`` for a
        tracking run).
    timeout_s : float
        ``network.timeout_s``: the longest any wait may take.
    startup_s : float
        The longest the start-up (imports, connections, handshakes) may take.
    lease_ms : int
        The link lease of an agent's or the monitor's session, longer than any wait, so a
        frozen process keeps its token and is found as a silent agent.
    monitor_timeout_s : float
        The monitor's silence bound: a little over ``timeout_s``, so the agents that wait
        for a silent neighbour report it first.
    fusion : str or None
        ``tracking.fusion`` (``"central"`` or ``"consensus"``), None without ``[tracking]``.
    """

    n: int
    dim: int
    neighbours: tuple
    degrees: tuple
    estimator: str | None
    tracking: bool
    survives_departures: bool
    steps: int
    timeout_s: float
    startup_s: float
    lease_ms: int
    monitor_timeout_s: float
    fusion: str | None = None
    #: ``tracking.consensus`` of a consensus-fusion run (what its information block holds).
    consensus: str = "measurements"
    #: ``tracking.process_model`` of a tracking run (the length of its filter state).
    process_model: str = "random_walk"
    #: ``(network.radius, network.hysteresis)`` of a run with ``network.links = "range"``
    #: (the links of each step follow the positions, :mod:`agents.agent.range_sensor`), else None.
    range_links: tuple | None = None

    @property
    def moving_links(self):
        """Return True for a run whose links follow the positions (``network.links = "range"``)."""
        return self.range_links is not None

    @property
    def consensus_fusion(self):
        """Return True for a tracking run whose sensors fuse by consensus (no central filter)."""
        return self.fusion == "consensus"

    @property
    def round_size(self):
        """Return the numbers in one round state: ``d*d`` (G_hat's), plus the filter information
        block of a consensus-fusion run (:mod:`consensus.tracking.info_rounds`): ``d*d + d``,
        twice that with ``tracking.consensus = "hybrid"``, ``d*d + d`` plus ``2 + 2 d + d*d`` with
        ``"squared_ranges"`` and ``"common_point"`` (:func:`consensus.tracking.weighted.block_size`)."""
        d = self.dim
        if not self.consensus_fusion:
            return d * d
        return d * d + block_size(d, self.consensus, self.process_model)

    @property
    def telemetry_extra(self):
        """Return the numbers a telemetry row carries after ``s_i`` and ``G_hat_i``: the
        sensor's own estimate ``x_i`` (d) and ``P_i`` (d*d) in a consensus-fusion run (their position
        parts), with ``tracking.process_model = "constant_velocity"`` also the position that steered
        the gradient step (d; with the random walk it is the last reported ``x_i``)."""
        d = self.dim
        if not self.consensus_fusion:
            return 0
        return d + d * d + (d if self.process_model == "constant_velocity" else 0)

    @property
    def max_degree(self):
        """Return the largest degree of the graph."""
        return max(self.degrees)

    @property
    def rejoins(self):
        """Return True when a departed sensor may rejoin (an estimator that survives departures, no ``[tracking]``,
        no range links)."""
        return (self.survives_departures and get_estimator(self.estimator).survives_departures
                and not self.tracking and not self.moving_links)

    def degree_map(self):
        """Return ``{j: degree of j}`` for every sensor."""
        return dict(enumerate(self.degrees))

    def weights_of(self, i, kind):
        """Return sensor ``i``'s ``(w_ii, {j: w_ij})`` of weight ``kind``, what
        :func:`consensus.network.graphs.local_weight_table` gives it, from the plan's own lists.

        Metropolis and max-degree weights need only ``i``'s neighbours and the degrees (no
        table of all n sensors in every agent); optimal weights need the whole graph.
        """
        if kind == "optimal":
            return local_weight_table(self.edges(), self.n, kind)[i]
        return local_weights(i, self.degree_map(), self.neighbours[i], kind=kind, max_degree=self.max_degree)

    def edges(self):
        """Return the graph's edges ``(i, j)``, ``i < j``, sorted (what the weight tables take)."""
        return tuple((i, j) for i, nb in enumerate(self.neighbours) for j in nb if i < j)


def plan_run(scenario):
    """Return the :class:`RunPlan` of a validated scenario."""
    n, timeout_s = scenario.n, scenario.timeout_s
    ranged = range_of(scenario)
    if scenario.all_to_all:
        lists = [tuple(j for j in range(n) if j != i) for i in range(n)]
        estimator = None
    else:
        lists = [tuple(nb) for nb in neighbour_lists(scenario.graph_edges(), n)]
        estimator = scenario["network"]["estimator"]
    return RunPlan(
        n=n, dim=scenario.dim, neighbours=tuple(lists), degrees=tuple(len(nb) for nb in lists),
        estimator=estimator, tracking="tracking" in scenario.resolved,
        survives_departures=estimator is not None and (get_estimator(estimator).survives_departures
                                                       or "faults" in scenario.resolved or ranged is not None),
        steps=gradient_step_count(scenario), timeout_s=timeout_s,
        startup_s=timeout_s + 30.0 + 0.6 * n,
        lease_ms=int(1000 * (2.0 * timeout_s + 1.0)),
        monitor_timeout_s=timeout_s + max(1.0, 0.5 * timeout_s),
        fusion=scenario.resolved["tracking"].get("fusion", "central") if "tracking" in scenario.resolved else None,
        consensus=scenario.resolved.get("tracking", {}).get("consensus", "measurements"),
        process_model=scenario.resolved.get("tracking", {}).get("process_model", "random_walk"),
        range_links=ranged,
    )


def range_of(scenario):
    """Return ``(radius, hysteresis)`` of a scenario with ``network.links = "range"``, else None.

    Such a run survives departures (heard-degree Metropolis weights, ``node.forget`` and
    ``node.admit`` as links go down and come up).
    """
    net = scenario.resolved.get("network") or {}
    if net.get("links") != "range":
        return None
    return float(net["radius"]), float(net.get("hysteresis", 0.0))


def check_supported(scenario):
    """Raise :class:`ScenarioError` for what the processes engine does not run."""
    ctl = scenario["control"]
    if ctl["integrator"] != "euler":
        raise ScenarioError(f"control.integrator: {ctl['integrator']!r} is not available on the "
                            "processes engine (euler only); use --engine reference")


def estimator_setup(scenario, plan):
    """Return ``(estimator, setup)``: the run's :class:`~consensus.estimators.base.Estimator` (its sparse
    form with ``network.trigger``, :func:`consensus.estimators.sparse.sparse_form`) and what
    every sensor knows of the run before round 0 (:class:`~consensus.estimators.base.Setup`)."""
    net = scenario["network"]
    estimator = estimator_of(scenario)
    setup = Setup(n=plan.n, dim=plan.dim, edges=plan.edges(), weights=net["weights"],
                  rounds_per_step=net["rounds_per_step"], options=estimator.options_of(net),
                  robust=plan.survives_departures)
    return estimator, setup


def estimator_of(scenario):
    """Return the run's :class:`~consensus.estimators.base.Estimator`: ``network.estimator``, or its
    sparse form with ``network.trigger`` or ``network.compress`` (the one that survives loss
    under ``faults.loss``, :func:`consensus.estimators.sparse_loss.lossy_form`)."""
    net = scenario["network"]
    form = lossy_form if faults_of(scenario)["loss"] > 0.0 else sparse_form
    return form(get_estimator(net["estimator"]), net)


def faults_of(scenario):
    """Return the resolved ``[faults]`` table (the defaults when there is none)."""
    return scenario.resolved.get("faults", NO_FAULTS)

