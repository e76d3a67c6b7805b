"""The vectorized engine: every sensor at once on arrays (:mod:`consensus.vectorized`), in this process.

It runs what the reference engine runs — the all-to-all law (Euler and RK4, tolerance),
the estimators dac, flow, accelerated and finite_time with any weights the reference
takes, ``[faults]`` (the same stateless loss draws, crashes by step) and ``[tracking]``
with the central filter or the consensus fusion — through the same
orchestration (:func:`agents.engines.reference.run_in_process`), so it differs from the
reference engine by round-off only. Positions and ``G_hat`` are kept every
``output.every``-th step (:func:`scenarios.output.output_every`: by default as many as fit
the stored budget); every step's measures are exact.
"""

from functools import partial

from agents.engines.reference import Runners, run_in_process
from agents.engines.reference_faults import run_faulty
from agents.engines.reference_tracking import run_tracking_reference
from consensus import vectorized
from consensus.estimators.registry import get as get_estimator
from consensus.estimators.sparse import sparse_form
from consensus.estimators.swarm import setup_of
from consensus.estimators.base import Setup
from consensus.network.traffic import periodic_traffic
from consensus.vectorized.range_runs import RANGE_ESTIMATORS, link_traffic, run_range
from scenarios.fields import ScenarioError
from scenarios.spacing_schema import spacing_of
from scenarios.output import output_every

__all__ = ["check_vectorized", "count_traffic", "run_vectorized"]


def check_vectorized(scenario):
    """Raise :class:`ScenarioError` for what the vectorized engine does not run."""
    net = scenario.resolved.get("network")
    if scenario.links == "range":
        if net["estimator"] not in RANGE_ESTIMATORS:
            raise ScenarioError(f"network.estimator: {net['estimator']!r} has no range-links form on the vectorized "
                                f"engine ({' or '.join(map(repr, RANGE_ESTIMATORS))}); use --engine reference")
    if net is not None and get_estimator(net["estimator"]).batched is None:
        raise ScenarioError(f"network.estimator: {net['estimator']!r} has no batched form for the vectorized "
                            "engine; it runs on the reference and processes engines (--engine reference or processes)")


def run_vectorized(scenario):
    """Return the :class:`~agents.results.runresult.RunResult` of ``scenario`` on the vectorized engine.

    Raises
    ------
    ScenarioError
        For what this engine does not run (:func:`check_vectorized`).
    """
    check_vectorized(scenario)
    every = output_every(scenario)
    runners = Runners(
        "vectorized",
        partial(vectorized.run_all_to_all, every=every),
        partial(_distributed, every=every),
        _counted(partial(run_faulty, run=_range_faults if scenario.links == "range" else vectorized.run_with_faults,
                         every=every)),
        partial(run_tracking_reference, run=partial(vectorized.run_tracking, every=every), engine="vectorized",
                consensus_run=vectorized.run_consensus_tracking),
    )
    return run_in_process(scenario, runners)


def _distributed(scenario, law, *, every):
    """Run the estimator's batched form with the options the reference reads (``options_of``)."""
    ctl, net = scenario["control"], scenario["network"]
    if scenario.links == "range":
        history = _range_faults(law, scenario.positions, None, ctl["steps"], rounds_per_step=net["rounds_per_step"],
                                estimator=net["estimator"], tolerance=ctl["tolerance"], every=every,
                                links=scenario.range_links(), spacing=spacing_of(scenario))
        return count_traffic(scenario, history)
    estimator = sparse_form(get_estimator(net["estimator"]), net)
    history = vectorized.run_batched(estimator, law, scenario.positions, scenario.graph(), ctl["steps"],
                                     rounds_per_step=net["rounds_per_step"], weights=net["weights"],
                                     options=estimator.batched_options(net), tolerance=ctl["tolerance"], every=every)
    return count_traffic(scenario, history)


def _range_faults(law, s0, graph, steps, *, links, **options):
    """:func:`consensus.vectorized.range_runs.run_range` with the arguments of a run with faults (``graph`` unused)."""
    return run_range(law, s0, steps, radius=links.radius, hysteresis=links.hysteresis, **options)


def _counted(run):
    """Return ``run`` (``(scenario, law) -> History``) with its history's traffic counted."""
    def counted(scenario, law):
        return count_traffic(scenario, run(scenario, law))
    return counted


def count_traffic(scenario, history):
    """Set the history's ``messages_sent`` and ``bytes_sent``: every sensor alive sends every round.

    What the processes engine puts on the wire, by the estimator's own message
    (:func:`consensus.network.traffic.periodic_traffic`); the batched forms send every round.
    """
    if history.messages_sent is not None:
        return history
    net = scenario["network"]
    estimator = get_estimator(net["estimator"])
    if history.links is not None:
        setup = Setup(n=scenario.n, dim=scenario.dim, edges=(), weights="metropolis",
                      rounds_per_step=net["rounds_per_step"], robust=True)
        history.messages_sent, history.bytes_sent = link_traffic(estimator, setup, history.links, history.alive)
        return history
    robust = "faults" in scenario.resolved or estimator.survives_departures
    setup = setup_of(estimator, scenario.graph(), scenario.dim, rounds_per_step=net["rounds_per_step"],
                     weights=net["weights"], options=estimator.options_of(net), robust=robust)
    history.messages_sent, history.bytes_sent = periodic_traffic(
        estimator, setup, estimator.prepare(setup), scenario.graph(), history.steps,
        alive=getattr(history, "alive", None))
    return history
