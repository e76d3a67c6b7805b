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

from agents.engines.reference import Runners, distributed_runner, run_in_process
from agents.engines.reference_faults import run_faulty
from agents.engines.reference_tracking import run_tracking_reference
from consensus import vectorized
from consensus.estimators.runners import estimator_options
from scenarios.fields import ScenarioError
from scenarios.output import output_every

__all__ = ["ESTIMATORS", "check_vectorized", "run_vectorized"]

#: ``network.estimator`` values the vectorized engine runs.
ESTIMATORS = ("dac", "flow", "accelerated", "finite_time")


def check_vectorized(scenario):
    """Raise :class:`ScenarioError` for what the vectorized engine does not run."""
    net = scenario.resolved.get("network")
    if net is not None and net["estimator"] not in ESTIMATORS:
        raise ScenarioError(f"network.estimator: {net['estimator']!r} is not available on the vectorized engine "
                            f"(expected one of: {', '.join(ESTIMATORS)}); use --engine reference or processes")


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
        {"dac": distributed_runner(vectorized.run_distributed, every=every),
         "flow": distributed_runner(vectorized.run_flow, every=every),
         "accelerated": partial(_faster, run=vectorized.run_accelerated, every=every),
         "finite_time": partial(_faster, run=vectorized.run_finite_time, every=every)},
        partial(run_faulty, run=vectorized.run_with_faults, every=every),
        partial(run_tracking_reference, run=partial(vectorized.run_tracking, every=every), engine="vectorized",
                consensus_run=vectorized.run_consensus_tracking),
    )
    return run_in_process(scenario, runners)


def _faster(scenario, law, *, run, every):
    """Run a faster estimator with the options the reference reads (:func:`consensus.estimators.runners.estimator_options`)."""
    ctl = scenario["control"]
    return run(law, scenario.positions, scenario.graph(), ctl["steps"], tolerance=ctl["tolerance"], every=every,
               **estimator_options(scenario["network"]))
