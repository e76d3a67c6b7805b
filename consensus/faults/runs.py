"""The distributed law with faults: sensors that leave and messages that are lost.

A single-process simulation of what the agent processes do when ``[faults]`` is set,
for the estimators ``"dac"`` (first-order dynamic average consensus, biased by faults)
and ``"flow"`` (edge flows with running sums, see :mod:`consensus.estimators.flow`). Sensor ``k``
leaving at step ``K`` takes no part from step ``K`` on; its neighbours drop it at once.
The message from ``j`` to ``i`` of (step, round) is lost when
``loss_draw(seed, i, j, step, round) < loss``; ``"dac"`` then reuses the last ``x_j``
that arrived (its own ``x_i`` if none has yet: the edge adds nothing that round),
``"flow"`` keeps the last flow and the last degree heard (the next message carries the
running sum). Every measure is taken over the sensors alive at that step.

A sensor that left may rejoin at a given step (``rejoins``, estimator ``"flow"``): it
starts afresh from its initial position with ``x = phi`` and no flow, and each of its
neighbours alive then takes it in with no flow on their edge (:meth:`consensus.estimators.flow.FlowNode.admit`),
so ``sum x = sum phi`` over the sensors in the run holds through the re-admission.

The run itself is :func:`consensus.estimators.swarm.run_estimator` with ``robust=True``:
every sensor runs its estimator's per-sensor definition; the measures are
:mod:`consensus.faults.measures`'.
"""

from consensus.estimators.registry import get
from consensus.estimators.swarm import run_estimator
from consensus.faults.measures import (FaultHistory, consensus_errors, fault_history, survivor_bound,
                                       survivor_components, survivor_measures)

__all__ = ["FaultHistory", "consensus_errors", "fault_history", "run_with_faults", "survivor_bound",
           "survivor_components", "survivor_measures"]


def run_with_faults(law, s0, graph, steps, *, rounds_per_step=1, estimator="flow",
                    departures=None, loss=0.0, seed=0, tolerance=0.0, rejoins=None, links=None):
    """Return the :class:`FaultHistory` of the distributed law under faults.

    Parameters
    ----------
    law : Law
    s0 : ndarray, shape (n, d)
    graph : networkx.Graph
        Connected, nodes ``0..n-1``.
    steps : int
    rounds_per_step : int
    estimator : {"flow", "dac"}
    departures : mapping int -> int, optional
        Sensor -> the step from which it takes no part.
    loss : float
        Probability that one message is lost.
    seed : int
        Root of the loss draws.
    tolerance : float, optional
        Stop before the first step whose placement already has the survivors' optimality
        error and V_E both below it (0: never), as :func:`consensus.estimators.dac.run_distributed`.
    rejoins : mapping int -> int, optional
        Sensor that left -> the step from which it takes part again (estimator "flow"):
        it stands at its initial position, ``x = phi``, and the recorded step counts it in.
    links : RangeLinks, optional
        Range links (see :func:`consensus.estimators.swarm.run_estimator`).

    A step whose positions or estimates are not finite is not kept: the run stops
    before it and the history's ``diverged_at`` says which step it was.

    Raises
    ------
    GraphError
        If the survivors' graph is disconnected.
    """
    est = get(estimator)
    rejoins = dict(rejoins or {})
    if rejoins and not est.survives_departures:
        raise ValueError(f"run_with_faults: rejoins need estimator 'flow' (one that survives departures), "
                         f"got {estimator!r}")
    for i, when in rejoins.items():
        if (departures or {}).get(i, when) >= when:
            raise ValueError(f"run_with_faults: sensor {i} rejoins at step {when} but does not leave before")
    return run_estimator(est, law, s0, graph, steps, rounds_per_step=rounds_per_step, robust=True,
                         departures=departures, rejoins=rejoins, loss=loss, seed=seed, tolerance=tolerance,
                         links=links)
