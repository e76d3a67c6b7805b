"""The reference engine for a scenario with ``[tracking]``: Algorithm 1 in one process.

Three runs share the same range-noise streams (sensor ``i``'s stream is
``SeedSequence(seed, spawn_key=(i,))``, one standard normal per time step):

- ``moving``: the swarm of the scenario (all-to-all law, or the dac law over
  ``[network]``) steered by the EKF estimate;
- ``all_to_all``: the all-to-all law steered the same way (the baseline; the same run as
  ``moving`` when the scenario has no ``[network]``);
- ``stationary`` (with ``compare_stationary``): the sensors held at their initial placement.

With ``tracking.fusion = "consensus"`` the ``moving`` run is
:func:`consensus.tracking.fusion.run_consensus_tracking` (every sensor its own filter;
``[faults]`` crashes are departures at their gradient step, ``faults.loss`` the lost round
messages, ``network.estimator`` dac or flow), and ``central`` is Algorithm 1's EKF with
the dac law over the same graph and rounds, the comparison.

The swarm :class:`~consensus.problem.law.History` holds the placement after every gradient step;
its objective and optimality error are measured about the estimate that steered that
step (row 0: about ``tracking.initial_estimate``).
"""

import time

import numpy as np

from agents.plan import faults_of
from agents.results.runresult import TrackingRunResult, rate_timing
from agents.results.tracking import tracking_block, tracking_movers
from consensus.tracking.fusion import run_consensus_tracking
from consensus.problem.law import history_from_positions
from consensus.tracking.central import noise_draws, run_tracking, tracking_history
from scenarios.tracking_schema import tracking_spec

__all__ = ["run_consensus_moving", "run_tracking_reference"]


def run_tracking_reference(scenario, *, run=run_tracking, engine="reference",
                           consensus_run=run_consensus_tracking):
    """Return the :class:`TrackingRunResult` of a ``[tracking]`` scenario run in this process.

    ``run`` is the runner of :func:`consensus.tracking.central.run_tracking`'s signature and
    ``consensus_run`` that of :func:`consensus.tracking.fusion.run_consensus_tracking`
    (the vectorized engine passes its own); ``engine`` is the name in the result. A run
    stops early (status ``"failed"``) if the estimate or the true target reaches a sensor
    (no bearing, no range derivative); Ctrl-C gives ``"interrupted"``.
    """
    spec = tracking_spec(scenario)
    law = scenario.law(p=spec.initial_estimate)
    z = noise_draws(scenario.seed, scenario.n, spec.steps)
    sigmas = np.array(scenario["sensors"]["sigmas"], dtype=float)
    records, timing, status, reason = {}, {}, "completed", ""
    start = time.perf_counter()
    try:
        if spec.fusion == "consensus":
            t0 = time.perf_counter()
            records["moving"] = run_consensus_moving(scenario, spec, law, z, sigmas, run=consensus_run)
            timing["moving_wall_s"] = time.perf_counter() - t0
            if records["moving"].failure:
                status, reason = "failed", f"the moving run stopped at {records['moving'].failure}"
        x0, P0 = spec.filter_start()
        for label, mover in tracking_movers(scenario).items():
            t0 = time.perf_counter()
            records[label] = run(
                law, scenario.positions, spec.motion, z, sigmas, x0, P0, dt=spec.dt, q=spec.process_noise,
                gradient_steps=spec.gradient_steps, mover=mover, model=spec.process_model,
                update=spec.update)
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
    if "faults" in scenario.resolved and records.get("moving") is not None:
        extra["faults"] = _faults_block(scenario, records["moving"])
    return TrackingRunResult(scenario, engine, swarm, baseline, status, reason, timing,
                             extra, records=records)


def run_consensus_moving(scenario, spec, law, z, sigmas, *, run=run_consensus_tracking):
    """Return the :class:`~consensus.tracking.fusion.ConsensusTrackingRecord` of the swarm (``run``: the runner)."""
    net, faults = scenario["network"], faults_of(scenario)
    x0, P0 = spec.filter_start()
    return run(
        law, scenario.positions, scenario.graph(), spec.motion, z, sigmas, x0, P0,
        dt=spec.dt, q=spec.process_noise, model=spec.process_model, gradient_steps=spec.gradient_steps,
        rounds_per_step=net["rounds_per_step"], weights=net["weights"], estimator=net["estimator"],
        departures={c["agent"]: c["step"] for c in faults["crashes"]}, loss=faults["loss"], seed=scenario.seed,
        consensus=spec.consensus)


def _faults_block(scenario, record):
    """Return the ``faults`` block of a consensus-tracking run: departures at their gradient step."""
    faults = faults_of(scenario)
    departed = [{"agent": i, "cause": next(c["mode"] for c in faults["crashes"] if c["agent"] == i),
                 "step": step + 1, "last_step": step, "detection_s": 0.0, "silence_s": 0.0}
                for i, step in sorted(record.departures.items(), key=lambda item: item[1])]
    return {
        "survives_departures": True,
        "injected": {k: faults.get(k) for k in ("crashes", "stalls", "loss", "delay_s")},
        "departed": departed,
        "survivors": [i for i in range(scenario.n) if i not in record.departures],
        "dropped": {"lost": int(record.lost)},
        "note": "reference engine: departures take effect at their scheduled gradient step",
    }


def _history(law, record, scenario):
    if record is None:
        return history_from_positions(law, scenario.positions[None, :, :])
    return tracking_history(law, record)
