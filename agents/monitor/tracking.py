"""The result of a tracking run on the processes engine, built by the monitor at the end.

- ``moving``: the swarm that ran as processes. Its placements (and ``G_hat``) are the
  agents' telemetry; its measuring placements, estimates and covariances are what the
  fusion received and computed (:class:`agents.monitor.fusion.Fusion`); the true target and
  the optimality error about it are computed here.
- ``stationary`` (with ``compare_stationary``) and ``all_to_all`` (with ``[network]``)
  run in this process with :func:`consensus.tracking.central.run_tracking`, from the same seed
  (the same noise draws), exactly as the reference engine runs them
  (:func:`agents.engines.reference_tracking.tracking_movers`). A run that did not complete has them
  over the time steps the swarm completed.

The result is an :class:`agents.engines.reference_tracking.TrackingRunResult` with the ``tracking``
summary block of :func:`agents.results.tracking.tracking_block`; the fusion's dropped
range messages are added to ``messages.dropped``.
"""

import time

import numpy as np

from agents.results.runresult import TrackingRunResult
from agents.results.tracking import tracking_block, tracking_movers
from consensus.problem.placement import PlacementError
from scenarios.tracking_schema import tracking_spec
from consensus.tracking.central import (
    TrackingRecord,
    noise_draws,
    run_tracking,
    tracking_history,
    true_optimality_error,
)

__all__ = ["finish_tracking", "moving_record", "tracking_result"]


def moving_record(fusion, collector, scenario, failure=""):
    """Return the :class:`~consensus.tracking.central.TrackingRecord` of the swarm that ran as processes."""
    spec, law = fusion.spec, scenario.law(p=fusion.spec.initial_estimate)
    truth, errors = [], []
    for k, s in enumerate(fusion.positions):
        p = spec.motion.position(k * spec.dt)
        try:
            errors.append(true_optimality_error(s, p, law.c))
        except PlacementError as exc:
            failure = failure or f"time step {k}: {exc}"
            break
        truth.append(p)
    steps = len(truth)
    n, d = scenario.n, scenario.dim
    positions, G_hat = _placements(collector, scenario, spec, min(max(collector.complete, 0),
                                                                   steps * spec.gradient_steps))
    steering = [spec.initial_estimate] + [fusion.estimates[(j - 1) // spec.gradient_steps]
                                          for j in range(1, len(positions))]
    return TrackingRecord(
        t=np.arange(steps) * spec.dt,
        truth=np.array(truth, dtype=float).reshape(-1, d),
        estimate=np.array(fusion.estimates[:steps], dtype=float).reshape(-1, d),
        P=np.array(fusion.covariances[:steps], dtype=float).reshape(-1, d, d),
        measured_from=np.array(fusion.positions[:steps], dtype=float).reshape(-1, n, d),
        optimality_error=np.array(errors[:steps], dtype=float),
        positions=positions,
        steering=np.array(steering, dtype=float),
        G_hat=G_hat,
        failure=failure,
    )


def _placements(collector, scenario, spec, last):
    """Return the placements (last + 1, n, d) and G_hat (or None) the agents reported."""
    if collector.complete >= 0:
        positions = collector.positions[:last + 1].copy()
        G_hat = None if scenario.all_to_all else collector.G_hat[:last + 1].copy()
        return positions, G_hat
    mover = tracking_movers(scenario)["moving"]
    state = mover.start(scenario.positions, spec.initial_estimate, scenario.law().c)
    G_hat = mover.G_hat(state)
    return mover.positions(state)[None], None if G_hat is None else G_hat[None]


def tracking_result(fusion, result, collector):
    """Return the :class:`~agents.engines.reference_tracking.TrackingRunResult` of a processes run.

    Parameters
    ----------
    fusion : agents.monitor.fusion.Fusion
        Ended.
    result : agents.results.runresult.RunResult
        The monitor's result: status, reason, timing and the ``messages`` block are kept.
    collector : agents.monitor.collector.Collector
        The agents' telemetry.
    """
    failure = ""
    if result.status != "completed":
        failure = fusion.stopped or f"time step {len(fusion.estimates)}: {result.reason}"
    moving = moving_record(fusion, collector, result.scenario, failure)
    return finish_tracking(result, moving, fusion.drops)


def finish_tracking(result, moving, drops=None):
    """Return the :class:`~agents.results.runresult.TrackingRunResult` around the ``moving`` record.

    The other runs of :func:`agents.results.tracking.tracking_movers` (``central`` of a
    consensus-fusion run, ``all_to_all``, ``stationary``) run in this process over the time
    steps the swarm completed (all of them for a completed run); ``drops`` (the fusion's
    dropped range messages, if any) are added to ``messages.dropped``.
    """
    scenario, spec = result.scenario, tracking_spec(result.scenario)
    status, reason = result.status, result.reason
    if moving.failure and status == "completed":  # the true target reached a sensor
        status, reason = "failed", f"the moving run stopped at {moving.failure}"
    records, timing = {"moving": moving}, dict(result.timing)
    steps = spec.steps if result.status == "completed" else len(moving.t)
    law = scenario.law(p=spec.initial_estimate)
    z = noise_draws(scenario.seed, scenario.n, steps)
    sigmas = np.array(scenario["sensors"]["sigmas"], dtype=float)
    t_base = time.perf_counter()
    for label, mover in tracking_movers(scenario).items():
        if label == "moving":
            continue
        t0 = time.perf_counter()
        records[label] = run_tracking(law, scenario.positions, spec.motion, z, sigmas, *spec.filter_start(),
                                      dt=spec.dt, q=spec.process_noise, gradient_steps=spec.gradient_steps,
                                      mover=mover, model=spec.process_model, update=spec.update)
        timing[f"{label}_wall_s"] = time.perf_counter() - t0
    records.setdefault("all_to_all", moving)
    swarm = tracking_history(law, moving)
    baseline = swarm if records["all_to_all"] is moving else tracking_history(law, records["all_to_all"])
    timing["baseline_wall_s"] = time.perf_counter() - t_base
    extra = dict(result.extra)
    extra["messages"] = _with_fusion_drops(extra.get("messages"), drops or {})
    extra["tracking"] = tracking_block(scenario, spec, records)
    return TrackingRunResult(scenario, result.engine, swarm, baseline, status, reason, timing, extra,
                             records=records)


def _with_fusion_drops(block, drops):
    dropped = dict((block or {}).get("dropped", {}))
    for reason, count in drops.items():
        dropped[reason] = dropped.get(reason, 0) + count
    return {**(block or {}), "dropped": dropped, "dropped_total": int(sum(dropped.values()))}
