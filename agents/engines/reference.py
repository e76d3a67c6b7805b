"""The reference engine: one process runs the swarm and its all-to-all baseline.

It calls the same step functions as every other engine (:mod:`consensus.law` for the
all-to-all law, :mod:`consensus.estimators` for the distributed estimators "dac",
"accelerated" and "finite_time"), so a processes run can be compared with it number for
number.
"""

import time

import numpy as np

from agents.engines.reference_faults import reference_faults_block, run_faulty, run_flow
from agents.engines.reference_tracking import run_tracking_reference
from agents.results.runresult import RunResult, rate_timing
from consensus.divergence import cut_at_divergence
from consensus.estimators import RUNNERS, run_estimator
from consensus.graphs import GraphError
from consensus.law import history_from_positions, run_all_to_all
from consensus.placement import PlacementError

__all__ = ["DISTRIBUTED", "WITH_FAULTS", "cut_divergence", "run_reference"]

#: ``network.estimator`` -> the function that runs that distributed law in one process
#: (the signature of :func:`consensus.dac.run_distributed`).
DISTRIBUTED = {**RUNNERS, "flow": run_flow}
#: ``network.estimator`` -> the function ``(scenario, law)`` that runs it under ``[faults]``
#: (:func:`consensus.faults.run_with_faults`: crashes as departures, message loss).
WITH_FAULTS = {"dac": run_faulty, "flow": run_faulty}


def run_reference(scenario):
    """Return the :class:`~agents.results.runresult.RunResult` of a scenario run in this process.

    Without ``[network]`` the swarm is the paper's all-to-all law (with the scenario's
    integrator and tolerance) and the baseline is the same run. With ``[network]`` the
    swarm is the distributed law over ``scenario.graph()`` and the baseline the
    all-to-all law from the same initial placement.

    A sensor that reaches the target ends the run with status ``"failed"``; so does a
    run that leaves the finite, sane range (:mod:`consensus.divergence`): it stops
    there, keeps its finite steps and says ``"diverged at step k: lower control.step
    (now h); ..."``. Ctrl-C ends it with ``"interrupted"``. Either way the
    result holds what is known (at least the initial placement).

    Parameters
    ----------
    scenario : scenarios.Scenario

    Returns
    -------
    RunResult
    """
    if "tracking" in scenario.resolved:
        return run_tracking_reference(scenario)
    law = scenario.law()
    start = time.perf_counter()
    empty = history_from_positions(law, scenario.positions[None, :, :])
    swarm = baseline = empty
    timing, failure = {}, ""
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            swarm, failure = cut_divergence(scenario, _run_swarm(scenario, law))
            timing = rate_timing(scenario, swarm.steps, time.perf_counter() - start)
            if scenario.all_to_all:
                baseline = swarm
            else:
                t0 = time.perf_counter()
                baseline, base_failure = cut_divergence(scenario, _run_baseline(scenario, law, swarm, failure),
                                                        "the baseline ")
                failure = failure or base_failure
                timing["baseline_wall_s"] = time.perf_counter() - t0
    except (PlacementError, NotImplementedError, GraphError) as exc:
        return _ended(scenario, swarm, baseline, "failed", f"the run stopped: {exc}", start)
    except KeyboardInterrupt:
        return _ended(scenario, swarm, baseline, "interrupted", "interrupted by the user", start)
    extra = {"faults": reference_faults_block(scenario, swarm)} if "faults" in scenario.resolved else {}
    return RunResult(scenario, "reference", swarm, baseline, "failed" if failure else "completed",
                     failure, timing, extra)


def cut_divergence(scenario, history, label=""):
    """Return ``(history, reason)``: :func:`consensus.divergence.cut_at_divergence` for a scenario."""
    return cut_at_divergence(history, scenario.c, scenario.dim, scenario["control"]["step"], label)


def _run_swarm(scenario, law):
    ctl = scenario["control"]
    if scenario.all_to_all:
        return run_all_to_all(law, scenario.positions, ctl["steps"],
                              integrator=ctl["integrator"], tolerance=ctl["tolerance"])
    net = scenario["network"]
    if "faults" in scenario.resolved:
        return WITH_FAULTS[net["estimator"]](scenario, law)
    if net["estimator"] in RUNNERS:
        return run_estimator(law, scenario.positions, scenario.graph(), ctl["steps"], net,
                             tolerance=ctl["tolerance"])
    run = DISTRIBUTED.get(net["estimator"])
    if run is None:
        raise NotImplementedError(f"network.estimator = {net['estimator']!r} has no reference implementation")
    return run(law, scenario.positions, scenario.graph(), ctl["steps"],
               rounds_per_step=net["rounds_per_step"], weights=net["weights"],
               tolerance=ctl["tolerance"])


def _run_baseline(scenario, law, swarm, failure):
    """The all-to-all law from the same start: over the steps the swarm made when it failed."""
    ctl = scenario["control"]
    steps = swarm.steps if failure else ctl["steps"]
    return run_all_to_all(law, scenario.positions, steps, tolerance=ctl["tolerance"])


def _ended(scenario, swarm, baseline, status, reason, start):
    timing = {"wall_s": time.perf_counter() - start, "rounds_per_s": None}
    return RunResult(scenario, "reference", swarm, baseline, status, reason, timing)
