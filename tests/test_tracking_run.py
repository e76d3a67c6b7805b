"""Tracking runs on the reference engine: the paper's comparison and the results folder."""

import csv
import json
import subprocess

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.results.folder import write_results
from agents.results.runresult import TrackingRunResult
from scenarios import load_scenario
from swarm_util import swarm_script

#: Seeds of the paper's comparison: three in the quick suite, all six in the whole suite.
SEEDS = [pytest.param(range(3), id="seeds-0-2"), pytest.param(range(6), id="seeds-0-5", marks=pytest.mark.slow)]
#: Moving sensors must beat stationary ones by at least this fraction of the RMSE.
MARGIN = 0.3


_RUNS = {}


def _paper_runs(seeds):
    """The paper's tracking runs of ``seeds``, each run once in this module."""
    for seed in seeds:
        if seed not in _RUNS:
            _RUNS[seed] = run_reference(load_scenario("paper-tracking", [f"seed={seed}"]))
    return {seed: _RUNS[seed] for seed in seeds}


@pytest.fixture(scope="module")
def paper_runs():
    return _paper_runs(range(2))


@pytest.mark.parametrize("seeds", SEEDS)
def test_moving_sensors_track_better_than_stationary_ones(seeds):
    paper_runs = _paper_runs(seeds)
    moving = np.array([r.extra["tracking"]["moving"]["rmse"] for r in paper_runs.values()])
    still = np.array([r.extra["tracking"]["stationary"]["rmse"] for r in paper_runs.values()])
    assert all(r.status == "completed" for r in paper_runs.values())
    assert (moving < (1 - MARGIN) * still).all(), (moving, still)
    assert moving.mean() < (1 - MARGIN) * still.mean()
    # the moving placement is much closer to optimal about the true target
    opt_m = [r.extra["tracking"]["moving"]["mean_optimality_error"] for r in paper_runs.values()]
    opt_s = [r.extra["tracking"]["stationary"]["mean_optimality_error"] for r in paper_runs.values()]
    assert max(opt_m) < 0.5 * min(opt_s)


@pytest.mark.parametrize("seeds", SEEDS)
def test_moving_sensors_approach_right_angles_at_the_true_target(seeds):
    """The paper's Fig. 7: three sensors try to subtend 90 deg pairwise at the target."""
    paper_runs = _paper_runs(seeds)
    angles = np.array([r.extra["tracking"]["moving"]["final_angles_deg"] for r in paper_runs.values()])
    still = np.array([r.extra["tracking"]["stationary"]["final_angles_deg"] for r in paper_runs.values()])
    assert np.abs(angles - 90.0).mean() < 20.0
    assert np.abs(still - 90.0).mean() > 60.0


def test_tracking_result_shapes_and_history(paper_runs):
    result = paper_runs[0]
    assert isinstance(result, TrackingRunResult)
    assert result.swarm is result.baseline  # all-to-all: the baseline is the run itself
    assert result.swarm.steps == 400 and result.swarm.G_hat is None
    rec = result.records["moving"]
    np.testing.assert_array_equal(result.swarm.positions, rec.positions)
    assert abs(result.swarm.constraint_residual[-1]) < 0.05  # the UAVs hold their altitude
    block = result.extra["tracking"]
    assert block["time_steps"] == 400 and block["all_to_all"] is None
    assert block["rmse_reduction"] == pytest.approx(
        1 - block["moving"]["rmse"] / block["stationary"]["rmse"])


def test_dac_tracking_over_a_network_reports_the_all_to_all_run():
    sc = load_scenario("paper-tracking", ["network.graph=path", "network.rounds_per_step=2",
                                          "tracking.duration=10.0", "tracking.compare_stationary=false"])
    result = run_reference(sc)
    block = result.extra["tracking"]
    assert result.status == "completed"
    assert block["stationary"] is None and block["all_to_all"] is not None
    assert result.swarm.G_hat.shape == (101, 3, 3, 3)
    assert result.swarm is not result.baseline and result.baseline.G_hat is None
    assert not np.array_equal(result.swarm.positions, result.baseline.positions)
    # both runs measure the same first ranges with the same streams: same first estimate
    np.testing.assert_array_equal(result.records["moving"].estimate[0], result.records["all_to_all"].estimate[0])
    assert block["moving"]["rmse"] < 6.0 and block["all_to_all"]["rmse"] < 6.0


def test_results_folder_has_the_tracking_csv(tmp_path, paper_runs):
    out = write_results(paper_runs[1], tmp_path / "run", plots=False)
    summary = json.loads((out / "summary.json").read_text())
    assert "tracking.csv" in summary["files"] and "tracking_paths.png" not in summary["files"]
    with open(out / "tracking.csv") as fh:
        rows = list(csv.reader(fh))
    header, rows = rows[0], rows[1:]
    assert header[:4] == ["t", "true_x", "true_y", "true_z"]
    assert "moving_error" in header and "stationary_trace_P" in header and "all_to_all_x" not in header
    assert len(rows) == 400
    col = {name: k for k, name in enumerate(header)}
    errors = np.array([float(r[col["moving_error"]]) for r in rows])
    assert np.sqrt(np.mean(errors ** 2)) == pytest.approx(summary["tracking"]["moving"]["rmse"], rel=1e-12)


@pytest.mark.slow
def test_swarm_run_paper_tracking_end_to_end(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([swarm_script(), "run", "paper-tracking", "--engine", "reference", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    block = summary["tracking"]
    assert summary["status"] == "completed" and block["motion"] == "paper"
    assert block["moving"]["rmse"] < (1 - MARGIN) * block["stationary"]["rmse"]
    for name in ("tracking.csv", "tracking_paths.png", "tracking_error.png"):
        assert name in summary["files"] and (out / name).stat().st_size > 0
