"""Every shipped scenario ends on the vectorized engine as on the reference runners."""

import numpy as np
import pytest

from agents.engines.reference_tracking import run_consensus_moving
from consensus import vectorized
from consensus.faults import runs as faults
from consensus.problem import law as law_module
from consensus.tracking.fusion import run_consensus_tracking
from consensus.estimators.dac import run_distributed
from consensus.tracking.central import AllToAll, Dac, noise_draws, run_tracking, tracking_history
from scenarios import list_shipped, load_scenario
from scenarios.tracking_schema import tracking_spec

SHIPPED = [name for name, _ in list_shipped()]
#: Scenarios whose run takes over a second here: left to the whole suite (marked slow). The
#: 60 s of consensus-tracking-cycle8 (over 2 s) are compared in the quick suite on their first
#: 2 s, every sensor's filter bit for bit (tests/test_vectorized_consensus_tracking.py).
HEAVY = {"study-ellipse-2d", "swarm-rgg-3d-n30", "consensus-tracking-cycle8"}
#: Scenarios that the quick suite compares on both engines already, as shipped or on their
#: first 200-700 steps (tests/test_vectorized_engine.py): whole suite only.
ENGINE_CASES = {"faults-cycle8-loss", "faults-cycle10-kill", "swarm-uav-ugv-ring-3d", "fig4b-ellipse-2d-n3",
                "fig5b-altitude-3d-n4", "paper-tracking"}


def _swarm(sc, engine):
    """Run the scenario's swarm as the reference engine does, on ``engine`` (a module of runners)."""
    ctl, law = sc["control"], sc.law()
    if sc.all_to_all:
        return engine.run_all_to_all(law, sc.positions, ctl["steps"], integrator=ctl["integrator"],
                                     tolerance=ctl["tolerance"])
    net = sc["network"]
    if "faults" in sc.resolved:
        departures = {c["agent"]: c["step"] for c in sc["faults"]["crashes"]}
        return engine.run_with_faults(law, sc.positions, sc.graph(), ctl["steps"],
                                      rounds_per_step=net["rounds_per_step"], estimator=net["estimator"],
                                      departures=departures, loss=sc["faults"]["loss"], seed=sc.seed,
                                      tolerance=ctl["tolerance"])
    run = engine.run_distributed if net["estimator"] == "dac" else engine.run_flow
    return run(law, sc.positions, sc.graph(), ctl["steps"], rounds_per_step=net["rounds_per_step"],
               weights=net["weights"], tolerance=ctl["tolerance"])


class _Reference:
    run_all_to_all = staticmethod(law_module.run_all_to_all)
    run_distributed = staticmethod(run_distributed)
    run_with_faults = staticmethod(faults.run_with_faults)

    @staticmethod
    def run_flow(law, s0, graph, steps, *, rounds_per_step, weights, tolerance):
        return faults.run_with_faults(law, s0, graph, steps, rounds_per_step=rounds_per_step,
                                      estimator="flow", tolerance=tolerance)


def _tracking(sc, run, consensus_run):
    """The ``moving`` run of a tracking scenario (its fusion) and its RMSE."""
    spec = tracking_spec(sc)
    law = sc.law(p=spec.initial_estimate)
    z, sigmas = noise_draws(sc.seed, sc.n, spec.steps), np.array(sc["sensors"]["sigmas"], dtype=float)
    if spec.fusion == "consensus":
        record = run_consensus_moving(sc, spec, law, z, sigmas, run=consensus_run)
        return tracking_history(law, record), _rmse(record)
    mover = AllToAll(sc["control"]["integrator"]) if sc.all_to_all else Dac(
        sc.graph(), sc["network"]["rounds_per_step"], sc["network"]["weights"])
    record = run(law, sc.positions, spec.motion, z, sigmas, spec.initial_estimate,
                 spec.initial_covariance, dt=spec.dt, q=spec.process_noise,
                 gradient_steps=spec.gradient_steps, mover=mover)
    return tracking_history(law, record), _rmse(record)


def _rmse(record):
    return float(np.sqrt(np.mean(np.sum((record.estimate - record.truth) ** 2, axis=1))))


def _steps_to(history, threshold=1e-6):
    below = np.flatnonzero(np.asarray(history.optimality_error) < threshold)
    return int(below[0]) if below.size else None


@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow) if name in HEAVY | ENGINE_CASES
                                  else name for name in SHIPPED])
def test_shipped_scenario_ends_as_on_the_reference(name):
    sc = load_scenario(name)
    if sc.links == "range":
        pytest.skip("range scenarios stop short of the optimum on purpose; engines compared in tests/range_links")
    if "tracking" in sc.resolved:
        (theirs, rmse), (ours, our_rmse) = (_tracking(sc, run_tracking, run_consensus_tracking),
                                            _tracking(sc, vectorized.run_tracking, vectorized.run_consensus_tracking))
        assert our_rmse == pytest.approx(rmse, rel=1e-9)
    else:
        theirs, ours = _swarm(sc, _Reference), _swarm(sc, vectorized)
    assert ours.steps == theirs.steps
    scale = max(1.0, abs(float(theirs.objective[-1])))
    assert abs(ours.optimality_error[-1] - theirs.optimality_error[-1]) <= 1e-9 * scale
    assert abs(ours.constraint_residual[-1] - theirs.constraint_residual[-1]) <= 1e-9 * scale
    mine, ref = _steps_to(ours), _steps_to(theirs)
    assert (mine is None) == (ref is None) and (ref is None or abs(mine - ref) <= 1)
    np.testing.assert_allclose(ours.positions[-1], theirs.positions[-1], rtol=1e-9, atol=1e-9)
