"""The reference engine for a scenario with ``[tracking]``: Algorithm 1 in one process.

Three runs share the same range-noise streams (sensor ``i``'s stream is
``SeedSequence(seed, spawn_key=(i,))``, one standard normal per time step):

- ``moving``: the swarm of the scenario (all-to-all law, or the dac law over
  ``[network]``) steered by the EKF estimate;
- ``all_to_all``: the all-to-all law steered the same way (the baseline; the same run as
  ``moving`` when the scenario has no ``[network]``);
- ``stationary`` (with ``compare_stationary``): the sensors held at their initial placement.

The swarm :class:`~consensus.law.History` holds the placement after every gradient step;
its objective and optimality error are measured about the estimate that steered that
step (row 0: about ``tracking.initial_estimate``).
"""

import time

import numpy as np

from agents.results.runresult import TrackingRunResult, rate_timing
from agents.results.tracking import tracking_block, tracking_movers
from consensus.law import history_from_positions
from consensus.tracking import noise_draws, run_tracking, tracking_history
from scenarios.tracking_schema import tracking_spec

__all__ = ["run_tracking_reference"]


def run_tracking_reference(scenario):
    """Return the :class:`TrackingRunResult` of a ``[tracking]`` scenario run in this process.

    A run stops early (status ``"failed"``) if the estimate or the true target reaches a
    sensor (no bearing, no range derivative); Ctrl-C gives ``"interrupted"``.
    """
    spec = tracking_spec(scenario)
    law = scenario.law(p=spec.initial_estimate)
    z = noise_draws(scenario.seed, scenario.n, spec.steps)
    sigmas = np.array(scenario["sensors"]["sigmas"], dtype=float)
    records, timing, status, reason = {}, {}, "completed", ""
    start = time.perf_counter()
    try:
        for label, mover in tracking_movers(scenario).items():
            t0 = time.perf_counter()
            records[label] = run_tracking(
                law, scenario.positions, spec.motion, z, sigmas, spec.initial_estimate,
                spec.initial_covariance, dt=spec.dt, q=spec.process_noise,
                gradient_steps=spec.gradient_steps, mover=mover)
            timing[f"{label}_wall_s"] = time.perf_counter() - t0
            if records[label].failure and status == "completed":
                status, reason = "failed", f"the {label} run stopped at {records[label].failure}"
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user"
    records.setdefault("all_to_all", records.get("moving"))
    swarm = _history(law, records.get("moving"), scenario)
    baseline = swarm if records["all_to_all"] is records.get("moving") else _history(
        law, records["all_to_all"], scenario)
    timing.update(rate_timing(scenario, swarm.steps, timing.get("moving_wall_s", time.perf_counter() - start)))
    extra = {"tracking": tracking_block(scenario, spec, records)}
    return TrackingRunResult(scenario, "reference", swarm, baseline, status, reason, timing,
                             extra, records=records)


def _history(law, record, scenario):
    if record is None:
        return history_from_positions(law, scenario.positions[None, :, :])
    return tracking_history(law, record)
