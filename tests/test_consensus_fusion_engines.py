"""tracking.fusion = "consensus" in the engines: the reference run, the results, the wire widths.

The processes engine against the reference is tests/test_processes_consensus_tracking.py.
"""

import csv
import json

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.plan import plan_run
from agents.results.folder import write_results
from agents.transport import wire
from agents.transport.flowcodec import pack_flow, pick_flow
from agents.transport.telemetry import TELEMETRY_BYTES, telemetry_batch
from consensus.tracking.fusion import ConsensusTrackingRecord, run_consensus_tracking
from consensus.tracking.ranging import noise_draws
from consensus.tracking.central import Dac, run_tracking
from scenarios import load_scenario
from scenarios.tracking_schema import tracking_spec

SHORT = ["tracking.duration=2.0"]


def _direct(sc, **extra):
    """The consensus run of a scenario, called here with the scenario's numbers."""
    spec, net = tracking_spec(sc), sc["network"]
    return run_consensus_tracking(
        sc.law(p=spec.initial_estimate), sc.positions, sc.graph(), spec.motion,
        noise_draws(sc.seed, sc.n, spec.steps), np.array(sc["sensors"]["sigmas"]), spec.initial_estimate,
        spec.initial_covariance, dt=spec.dt, q=spec.process_noise, gradient_steps=spec.gradient_steps,
        rounds_per_step=net["rounds_per_step"], weights=net["weights"], estimator=net["estimator"],
        consensus=spec.consensus, **extra)


@pytest.fixture(scope="module")
def cycle8():
    sc = load_scenario("consensus-tracking-cycle8", SHORT)
    return sc, run_reference(sc)


def test_the_reference_engine_runs_every_sensors_own_filter(cycle8):
    sc, result = cycle8
    assert result.status == "completed", result.reason
    moving = result.records["moving"]
    assert isinstance(moving, ConsensusTrackingRecord)
    direct = _direct(sc)
    for name in ("sensor_estimate", "sensor_P", "positions", "G_hat", "estimate"):
        assert np.array_equal(getattr(moving, name), getattr(direct, name)), name
    # the central EKF on the same graph and rounds, the same noise: the comparison
    spec, net = tracking_spec(sc), sc["network"]
    central = run_tracking(sc.law(p=spec.initial_estimate), sc.positions, spec.motion,
                           noise_draws(sc.seed, sc.n, spec.steps), np.array(sc["sensors"]["sigmas"]),
                           spec.initial_estimate, spec.initial_covariance, dt=spec.dt, q=spec.process_noise,
                           mover=Dac(sc.graph(), net["rounds_per_step"], net["weights"]))
    assert np.array_equal(result.records["central"].estimate, central.estimate)
    assert not np.array_equal(moving.estimate, central.estimate)
    assert np.array_equal(result.swarm.positions, moving.positions)


def test_the_summary_block_of_a_consensus_run(cycle8, tmp_path):
    sc, result = cycle8
    write_results(result, tmp_path, plots=False)
    with open(tmp_path / "summary.json") as fh:
        block = json.load(fh)["tracking"]
    moving = result.records["moving"]
    assert block["fusion"] == "consensus" and block["time_steps"] == 20
    err = moving.sensor_estimate - moving.truth[:, None, :]          # (K, n, d)
    by_hand = np.sqrt((err ** 2).sum(axis=2).mean(axis=0))
    np.testing.assert_allclose(block["moving"]["per_sensor_rmse"], by_hand, rtol=1e-12)
    mean = moving.sensor_estimate.mean(axis=1)
    np.testing.assert_allclose(block["moving"]["rmse"],
                               np.sqrt(((mean - moving.truth) ** 2).sum(axis=1).mean()), rtol=1e-12)
    spread = np.linalg.norm(moving.sensor_estimate - mean[:, None, :], axis=2).max(axis=1)
    assert block["moving"]["disagreement"] == pytest.approx(spread.mean(), rel=1e-12)
    assert block["moving"]["departures"] == [] and block["moving"]["lost_messages"] == 0
    central = result.records["central"]
    rmse_c = np.sqrt(((central.estimate - central.truth) ** 2).sum(axis=1).mean())
    assert block["central"]["rmse"] == pytest.approx(rmse_c, rel=1e-12)
    assert block["rmse_ratio_to_central"] == pytest.approx(block["moving"]["rmse"] / rmse_c, rel=1e-12)
    assert block["stationary"] is not None and block["all_to_all"] is not None
    with open(tmp_path / "tracking.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 20
    own = np.array([[[float(r[f"sensor{i}_{a}"]) for a in "xyz"] for i in range(sc.n)] for r in rows])
    assert np.array_equal(own, moving.sensor_estimate)
    np.testing.assert_allclose([float(r["disagreement"]) for r in rows], spread, rtol=1e-12)
    assert "central_x" in rows[0] and "moving_x" in rows[0]


def test_a_central_run_says_so_and_has_no_consensus_columns(tmp_path):
    result = run_reference(load_scenario("paper-tracking", ["tracking.duration=1.0"]))
    write_results(result, tmp_path, plots=False)
    with open(tmp_path / "summary.json") as fh:
        block = json.load(fh)["tracking"]
    assert block["fusion"] == "central" and "central" not in block
    assert "per_sensor_rmse" not in block["moving"]
    with open(tmp_path / "tracking.csv") as fh:
        assert not any(name.startswith("sensor") for name in next(csv.reader(fh)))


def test_a_crash_is_a_departure_at_its_gradient_step_and_the_summary_says_who_left():
    sets = SHORT + ["network.estimator=flow", "faults.crashes=[{agent=3, step=12}]"]
    sc = load_scenario("consensus-tracking-cycle8", sets)
    result = run_reference(sc)
    assert result.status == "completed", result.reason
    moving = result.records["moving"]
    assert moving.departures == {3: 12}
    assert np.array_equal(moving.sensor_estimate, _direct(sc, departures={3: 12}).sensor_estimate)
    assert moving.alive[:12, 3].all() and not moving.alive[12:, 3].any()
    block = result.extra["tracking"]["moving"]
    assert block["departures"] == [{"agent": 3, "gradient_step": 12, "time_step": 12, "t": 1.2}]
    assert block["per_sensor_rmse"][3] is not None
    faults = result.extra["faults"]
    assert faults["survivors"] == [0, 1, 2, 4, 5, 6, 7]
    assert [(e["agent"], e["last_step"]) for e in faults["departed"]] == [(3, 12)]


@pytest.mark.slow
def test_plots_of_a_consensus_run(cycle8, tmp_path):
    _, result = cycle8
    write_results(result, tmp_path, plots=True)
    for name in ("tracking_paths.png", "tracking_error.png"):
        assert (tmp_path / name).stat().st_size > 10_000


# ------------------------------------------------------------- the wire's widths

def test_the_plan_gives_the_stacked_round_size_and_the_wider_telemetry_row():
    # the default "common_point": G's 9, the prior information 9 + 3, the squared-range moments 2 + 2 * 3 + 9
    plan = plan_run(load_scenario("consensus-tracking-cycle8"))
    assert plan.consensus_fusion and plan.round_size == 9 + 12 + 17 and plan.telemetry_extra == 3 + 9
    weighted = plan_run(load_scenario("consensus-tracking-cycle8", ["tracking.consensus=information_weighted"]))
    assert weighted.round_size == 2 * 9 + 3 and weighted.telemetry_extra == 3 + 9
    central = plan_run(load_scenario("paper-tracking", ["network.graph=path"]))
    assert not central.consensus_fusion and central.round_size == 9 and central.telemetry_extra == 0


def test_telemetry_batches_stay_under_the_byte_cap():
    drops = len(wire.DROP_REASONS) + len(wire.TRAFFIC)
    assert telemetry_batch(3 + 9 + drops) == 64                     # 192 bytes a row: 64 rows
    wide = 3 + 9 + 3 + 9 + drops                                    # with x_i and P_i
    assert telemetry_batch(wide) == TELEMETRY_BYTES // (8 * wide) == 42
    assert 8 * wide * telemetry_batch(wide) <= TELEMETRY_BYTES
    assert telemetry_batch(10_000) == 1


def test_pick_flow_takes_the_block_width():
    d, size = 3, 21
    rng = np.random.default_rng(0)
    sent = {2: rng.standard_normal(size), 5: rng.standard_normal(size)}
    payload = pack_flow(sent)
    assert len(payload) == 2 * (1 + size)
    assert np.array_equal(pick_flow(payload, 2, 5, d, size), sent[5])
    assert pick_flow(payload, 2, 5, d) is None                      # blocks of 1 + d*d: wrong width
    assert pick_flow(payload, 2, 4, d, size) is None                # no block for 4
    square = pack_flow({1: np.arange(9.0).reshape(3, 3)})
    assert pick_flow(square, 1, 1, d).shape == (3, 3)
