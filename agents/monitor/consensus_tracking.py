"""The result of a consensus-fusion tracking run on the processes engine, from telemetry alone.

In a run with ``tracking.fusion = "consensus"`` the monitor runs no filter: every agent
reports, per gradient step, its position, ``G_hat_i`` and its own ``x_i`` and ``P_i``
(:mod:`agents.agent.consensus_tracking`). At the end the monitor turns the rows into the
:class:`~consensus.tracking.fusion.ConsensusTrackingRecord` that
:func:`~consensus.tracking.fusion.run_consensus_tracking` returns in the reference engine
(the same array arithmetic for the means over the sensors), with:

- row ``(k + 1) g`` of sensor ``i`` (``g`` gradient steps per update): its posterior of time
  step ``k``; the sensors taking part in that fusion are those that reported that row;
- the estimate that steered gradient step ``j``: the sensor's ``x_i`` of row ``j`` (the
  prior is the last posterior, ``F = I``);
- the measuring placement of time step ``k``: row ``k g``; the true target and the
  optimality error about it (over the sensors taking part) computed here.

A sensor that left keeps its last report; ``departures`` maps it to its last reported
gradient step (the first in which it took no part). The other runs (central EKF on the same
graph, all-to-all, stationary) run in this process (:func:`agents.monitor.tracking.finish_tracking`).
"""

import numpy as np

from agents.monitor.tracking import finish_tracking
from consensus.tracking.fusion import ConsensusTrackingRecord, survivor_optimality_error
from consensus.problem.placement import PlacementError
from scenarios.tracking_schema import tracking_spec

__all__ = ["consensus_record", "consensus_tracking_result"]


def _filled(rows, collector, last):
    """Return ``rows[:last + 1]`` with every departed agent held at its last report."""
    out = np.array(rows[:last + 1])
    for i, gone in collector.gone_after.items():
        if 0 <= gone < last:
            out[gone + 1:, i] = out[gone, i]
    return out


def consensus_record(collector, scenario, failure=""):
    """Return the :class:`ConsensusTrackingRecord` of the agents' telemetry (complete steps only)."""
    spec, law = tracking_spec(scenario), scenario.law()
    g, d = spec.gradient_steps, scenario.dim
    K = max(collector.complete_steps, 0) // g
    last = K * g
    if collector.complete < 0:
        last, K = 0, 0
    positions = _filled(collector.positions, collector, last)
    G_hat = _filled(collector.G_hat, collector, last)
    x = _filled(collector.estimates, collector, last)
    P = _filled(collector.covariances, collector, last)
    in_run = collector.alive_mask(last + 1)
    if collector.complete < 0:  # not even step 0: the initial state
        positions = scenario.positions[None].copy()
        x = np.tile(spec.initial_estimate, (1, scenario.n, 1))
        G_hat, P = np.full((1, scenario.n, d, d), np.nan), np.tile(spec.initial_covariance, (1, scenario.n, 1, 1))
    truth, errors = [], []
    for k in range(K):
        p = spec.motion.position(k * spec.dt)
        try:
            errors.append(survivor_optimality_error(positions[k * g], p, law.c, in_run[k * g + 1]))
        except PlacementError as exc:
            failure = failure or f"time step {k}: {exc}"
            break
        truth.append(p)
    K = len(truth)
    alive = in_run[g:K * g + 1:g] if K else np.zeros((0, scenario.n), dtype=bool)
    sensor_x, sensor_P = x[g:K * g + 1:g], P[g:K * g + 1:g]
    steer = np.concatenate([x[:1], x[:last]])
    if collector.steering is not None and collector.complete >= 0:  # a velocity state: the prior steered
        steer = _filled(collector.steering, collector, last)
    w = alive[..., None] / alive.sum(axis=1)[:, None, None]
    w_steer = in_run[..., None] / in_run.sum(axis=1)[:, None, None]
    return ConsensusTrackingRecord(
        t=(np.arange(K) * spec.dt).astype(float), truth=np.array(truth, dtype=float).reshape(-1, d),
        estimate=(w * sensor_x).sum(axis=1), P=(w[..., None] * sensor_P).sum(axis=1),
        measured_from=positions[0:K * g:g].reshape(-1, scenario.n, d),
        optimality_error=np.array(errors[:K], dtype=float), positions=positions,
        steering=(w_steer * steer).sum(axis=1), G_hat=G_hat, failure=failure,
        sensor_estimate=sensor_x, sensor_P=sensor_P, sensor_steering=steer, alive=alive,
        departures={i: gone for i, gone in sorted(collector.gone_after.items()) if gone >= 0},
        lost=collector.agent_drops().get("lost", 0))


def consensus_tracking_result(result, collector):
    """Return the tracking result of a consensus-fusion run (see the module)."""
    failure = "" if result.status == "completed" else f"time step {collector.complete_steps}: {result.reason}"
    moving = consensus_record(collector, result.scenario, failure)
    return finish_tracking(result, moving)
