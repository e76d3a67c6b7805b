"""The reference engine: one process runs the swarm and its all-to-all baseline.

It calls the same step functions as every other engine (:mod:`consensus.problem.law` for the
all-to-all law; for the distributed law, :func:`consensus.estimators.swarm.run_estimator`,
which runs the estimator's per-sensor definition for every sensor, as each agent process
does for its own), so a processes run can be compared with it number for number.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agents.engines.reference_faults import reference_faults_block, run_faulty
from agents.engines.reference_tracking import run_tracking_reference
from agents.results.runresult import RunResult, rate_timing
from consensus.problem.divergence import cut_at_divergence
from consensus.estimators.registry import get as get_estimator
from consensus.estimators.sparse import sparse_form
from consensus.estimators.swarm import run_estimator
from consensus.network.graphs import GraphError
from consensus.problem.law import history_from_positions, run_all_to_all
from consensus.problem.placement import PlacementError

__all__ = ["REFERENCE", "Runners", "cut_divergence", "run_distributed_reference", "run_in_process", "run_reference",
           "split_of"]


@dataclass(frozen=True)
class Runners:
    """The functions an in-process engine runs a scenario with.

    Attributes
    ----------
    engine : str
        The engine's name in the summary.
    all_to_all : callable
        ``(law, s0, steps, *, integrator, tolerance) -> History``.
    distributed : callable
        ``(scenario, law) -> History`` of the distributed law, whatever ``network.estimator``.
    with_faults : callable
        ``(scenario, law) -> FaultHistory`` under ``[faults]``.
    tracking : callable
        ``(scenario) -> TrackingRunResult`` for a ``[tracking]`` scenario.
    """

    engine: str
    all_to_all: Callable
    distributed: dict
    with_faults: Callable
    tracking: Callable


def run_distributed_reference(scenario, law):
    """Return the History of the scenario's distributed law without ``[faults]``, in this process.

    Every sensor runs the estimator's per-sensor definition
    (:func:`consensus.estimators.swarm.run_estimator`); an estimator that survives
    departures runs as under faults (with none), its measures over the survivors.
    """
    ctl, net = scenario["control"], scenario["network"]
    estimator = sparse_form(get_estimator(net["estimator"]), net)
    links = scenario.range_links()
    return run_estimator(estimator, law, scenario.positions, scenario.graph(), ctl["steps"],
                         rounds_per_step=net["rounds_per_step"], weights=net["weights"],
                         options=estimator.options_of(net), robust=estimator.survives_departures or links is not None,
                         tolerance=ctl["tolerance"], links=links)


#: The reference engine: every sensor's per-sensor definition, one at a time, in this process.
REFERENCE = Runners("reference", run_all_to_all, run_distributed_reference, run_faulty, run_tracking_reference)


def run_reference(scenario):
    """Return the :class:`~agents.results.runresult.RunResult` of ``scenario`` on the reference engine."""
    return run_in_process(scenario, REFERENCE)


def run_in_process(scenario, runners):
    """Return the :class:`~agents.results.runresult.RunResult` of a scenario run in this process.

    Without ``[network]`` the swarm is the paper's all-to-all law (with the scenario's
    integrator and tolerance) and the baseline is the same run. With ``[network]`` the
    swarm is the distributed law over ``scenario.graph()`` and the baseline the
    all-to-all law from the same initial placement.

    A sensor that reaches the target ends the run with status ``"failed"``; so does a
    run that leaves the finite, sane range (:mod:`consensus.problem.divergence`): it stops
    there, keeps its finite steps and says ``"diverged at step k: lower control.step
    (now h); ..."``. Ctrl-C ends it with ``"interrupted"``. Either way the
    result holds what is known (at least the initial placement).

    Parameters
    ----------
    scenario : scenarios.Scenario
    runners : Runners
        The engine's functions (:data:`REFERENCE`, or the vectorized engine's).

    Returns
    -------
    RunResult
    """
    if "tracking" in scenario.resolved:
        return runners.tracking(scenario)
    law = scenario.law()
    start = time.perf_counter()
    empty = history_from_positions(law, scenario.positions[None, :, :])
    swarm = baseline = empty
    timing, failure = {}, ""
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            swarm, failure = cut_divergence(scenario, _run_swarm(scenario, law, runners))
            failure = failure or split_of(swarm)
            timing = rate_timing(scenario, swarm.steps, time.perf_counter() - start)
            if scenario.all_to_all:
                baseline = swarm
            else:
                t0 = time.perf_counter()
                baseline, base_failure = cut_divergence(scenario, _run_baseline(scenario, law, swarm, failure, runners),
                                                        "the baseline ")
                failure = failure or base_failure
                timing["baseline_wall_s"] = time.perf_counter() - t0
    except (PlacementError, NotImplementedError, GraphError) as exc:
        return _ended(scenario, runners.engine, swarm, baseline, "failed", f"the run stopped: {exc}", start)
    except KeyboardInterrupt:
        return _ended(scenario, runners.engine, swarm, baseline, "interrupted", "interrupted by the user", start)
    extra = {"faults": reference_faults_block(scenario, swarm)} if "faults" in scenario.resolved else {}
    return RunResult(scenario, runners.engine, swarm, baseline, "failed" if failure else "completed",
                     failure, timing, extra)


def split_of(history):
    """Return the failure reason of a range run whose links split (:attr:`LinkRecord.split`), else ""."""
    links = getattr(history, "links", None)
    return "" if links is None else links.split


def cut_divergence(scenario, history, label=""):
    """Return ``(history, reason)``: :func:`consensus.problem.divergence.cut_at_divergence` for a scenario."""
    law = scenario.law()
    return cut_at_divergence(history, scenario.c, scenario.dim, scenario["control"]["step"], label,
                             (law.k_I, law.k_E))


def _run_swarm(scenario, law, runners):
    ctl = scenario["control"]
    if scenario.all_to_all:
        return runners.all_to_all(law, scenario.positions, ctl["steps"],
                                  integrator=ctl["integrator"], tolerance=ctl["tolerance"])
    if "faults" in scenario.resolved:
        return runners.with_faults(scenario, law)
    return runners.distributed(scenario, law)


def _run_baseline(scenario, law, swarm, failure, runners):
    """The all-to-all law from the same start: over the steps the swarm made when it failed."""
    ctl = scenario["control"]
    steps = swarm.steps if failure else ctl["steps"]
    return runners.all_to_all(law, scenario.positions, steps, integrator="euler", tolerance=ctl["tolerance"])


def _ended(scenario, engine, swarm, baseline, status, reason, start):
    timing = {"wall_s": time.perf_counter() - start, "rounds_per_s": None}
    return RunResult(scenario, engine, swarm, baseline, status, reason, timing)
