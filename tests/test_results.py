"""The results folder: summary.json, timeseries.csv, trajectory.npz, plots, for good and bad runs."""

import csv
import io
import json

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.results.console import print_summary
from agents.results.folder import default_out_dir, write_results
from agents.results.runresult import RunResult
from consensus.problem.placement import bearings, fisher_G
from scenarios import load_scenario

PATH4 = ['network.graph="path"', 'network.estimator="dac"', "control.steps=400"]


def _strict_json(path):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def distributed(tmp_path_factory):
    """A distributed run on a 4-node path graph, written with plots."""
    sc = load_scenario("fig4c-ellipse-2d-n4", PATH4)
    result = run_reference(sc)
    out = write_results(result, tmp_path_factory.mktemp("dist"), plots=True)
    return result, out


def test_network_block_has_the_graph_and_the_spectral_rate(distributed):
    _, out = distributed
    net = _strict_json(out / "summary.json")["network"]
    assert net["graph"] == "path" and net["rounds_per_step"] == 1
    assert net["edges"] == [[0, 1], [1, 2], [2, 3]]
    # Metropolis weights of the path 0-1-2-3 by hand: degrees 1, 2, 2, 1.
    W = np.array([[2, 1, 0, 0], [1, 1, 1, 0], [0, 1, 1, 1], [0, 0, 1, 2]]) / 3.0
    expected = np.sort(np.abs(np.linalg.eigvalsh(W)))[-2]  # W symmetric, top eigenvalue 1
    assert net["rho"] == pytest.approx(expected, rel=1e-12)
    assert 0 < net["rho"] < 1


def test_consensus_error_is_the_worst_relative_estimate_error(distributed):
    result, out = distributed
    summary = _strict_json(out / "summary.json")
    with np.load(out / "trajectory.npz") as npz:
        s, G_hat = npz["positions"], npz["G_hat"]
    assert G_hat.shape == (401, 4, 2, 2)
    G = fisher_G(bearings(s[-1], result.scenario.target), result.scenario.c)
    expected = max(np.linalg.norm(G_hat[-1, i] - G) for i in range(4)) / np.linalg.norm(G)
    assert summary["final"]["consensus_error"] == pytest.approx(expected, rel=1e-12)
    rows = _csv(out / "timeseries.csv")
    assert float(rows[-1]["consensus_error"]) == pytest.approx(expected, rel=1e-12)
    G0 = fisher_G(bearings(s[0], result.scenario.target), result.scenario.c)
    first = max(np.linalg.norm(G_hat[0, i] - G0) for i in range(4)) / np.linalg.norm(G0)
    assert float(rows[0]["consensus_error"]) == pytest.approx(first, rel=1e-12)


def test_summary_has_every_documented_key(distributed):
    _, out = distributed
    summary = _strict_json(out / "summary.json")
    for key in ("scenario", "engine", "dim", "n", "k0", "lower_bound", "steps", "steps_to_1e-6",
                "initial", "final", "min_separation", "network", "baseline", "timing", "status", "reason"):
        assert key in summary, key
    assert set(summary["initial"]) == {"objective", "optimality_error", "constraint_residual"}
    assert set(summary["final"]) == {"objective", "optimality_error", "constraint_residual",
                                     "positions", "angles_deg", "angle_stats", "consensus_error",
                                     "min_separation"}
    s = np.load(out / "trajectory.npz")["positions"]  # every step kept: the minimum by hand, pair by pair
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    by_step = [min(np.linalg.norm(p[i] - p[j]) for i, j in pairs) for p in s]
    assert summary["min_separation"] == pytest.approx(min(by_step), rel=1e-12)
    assert summary["final"]["min_separation"] == pytest.approx(by_step[-1], rel=1e-12)
    assert len(summary["final"]["angles_deg"]) == 6 and len(summary["final"]["positions"]) == 4
    assert set(summary["baseline"]) >= {"final", "steps_to_1e-6"}
    assert set(summary["timing"]) >= {"wall_s", "rounds_per_s"}
    assert summary["final"]["objective"] == pytest.approx(summary["final"]["optimality_error"]
                                                          + summary["lower_bound"], abs=1e-12)


def test_timeseries_has_one_row_per_step_and_the_baseline_beside(distributed):
    result, out = distributed
    rows = _csv(out / "timeseries.csv")
    assert list(rows[0]) == ["step", "objective", "optimality_error", "constraint_residual",
                             "consensus_error", "baseline_optimality_error", "bytes"]
    assert [int(r["step"]) for r in rows] == list(range(401))
    # dac, 4 sensors, 1 round a step, a 2 x 2 state: 4 messages of 40 + 8 * 4 bytes a step
    assert [int(r["bytes"]) for r in rows] == [4 * 72 * k for k in range(401)]
    np.testing.assert_array_equal([float(r["optimality_error"]) for r in rows],
                                  result.swarm.optimality_error)
    np.testing.assert_array_equal([float(r["baseline_optimality_error"]) for r in rows],
                                  result.baseline.optimality_error)


def test_baseline_cells_are_empty_where_the_baseline_stopped_earlier(tmp_path):
    sc = load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"', "control.tolerance=1e-9"])
    result = run_reference(sc)
    assert result.baseline.steps < result.swarm.steps
    rows = _csv(write_results(result, tmp_path, plots=False) / "timeseries.csv")
    assert len(rows) == result.swarm.steps + 1
    filled = [r["baseline_optimality_error"] != "" for r in rows]
    assert filled == [k <= result.baseline.steps for k in range(len(rows))]


def test_plots_are_pngs_and_listed(distributed):
    _, out = distributed
    summary = _strict_json(out / "summary.json")
    for name in ("trajectories.png", "optimality_error.png"):
        assert name in summary["files"]
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert not list(out.glob(".*tmp*")), "temporary files left behind"


@pytest.mark.slow
def test_3d_run_plots(tmp_path):
    result = run_reference(load_scenario("fig5a-altitude-3d-n3", ["control.steps=100"]))
    out = write_results(result, tmp_path, plots=True)
    assert {"trajectories.png", "optimality_error.png"} <= set(_strict_json(out / "summary.json")["files"])


def _short_result(steps, status, reason, baseline="same"):
    sc = load_scenario("fig5b-altitude-3d-n4", ['network.graph="cycle"'])
    full = run_reference(load_scenario("fig5b-altitude-3d-n4", ['network.graph="cycle"',
                                                                f"control.steps={max(steps, 0)}"]))
    swarm = full.swarm if steps >= 0 else None
    base = {"same": full.baseline, "none": None}[baseline]
    return RunResult(sc, "processes", swarm, base, status, reason, {"wall_s": 0.5})


@pytest.mark.slow
@pytest.mark.parametrize("steps, baseline", [(0, "same"), (3, "none"), (-1, "none")])
def test_an_interrupted_run_with_few_or_no_steps_still_gives_a_readable_folder(tmp_path, steps, baseline):
    result = _short_result(steps, "interrupted", "interrupted by the user", baseline)
    out = write_results(result, tmp_path / "run", plots=True)
    summary = _strict_json(out / "summary.json")
    assert summary["status"] == "interrupted" and summary["reason"] == "interrupted by the user"
    assert summary["steps"] == max(steps, 0)
    assert summary["network"]["graph"] == "cycle"
    rows = _csv(out / "timeseries.csv")
    assert len(rows) == (steps + 1 if steps >= 0 else 0)
    if steps >= 0:
        assert summary["initial"]["optimality_error"] > 0
        assert summary["final"]["consensus_error"] > 0
    else:
        assert summary["initial"] is None and summary["final"] is None
    if baseline == "none":
        assert summary["baseline"]["final"] is None and summary["baseline"]["steps_to_1e-6"] is None
    else:
        assert summary["baseline"]["final"]["positions"] == summary["final"]["positions"]
    assert (out / "scenario.toml").exists() and (out / "trajectory.npz").exists()
    assert "trajectories.png" in summary["files"]
    text = io.StringIO()
    print_summary(result, out, file=text)
    assert "interrupted" in text.getvalue() and str(out) in text.getvalue()


def test_extra_blocks_are_merged_at_the_top_level_and_may_not_replace_standard_keys(tmp_path):
    result = run_reference(load_scenario("fig4a-ellipse-2d-n2", ["control.steps=10"]))
    result.extra = {"faults": {"crashed": [2], "lost": np.int64(3), "rate": np.float64(np.nan)}}
    summary = _strict_json(write_results(result, tmp_path, plots=False) / "summary.json")
    assert summary["faults"] == {"crashed": [2], "lost": 3, "rate": None}
    result.extra = {"final": {}}
    with pytest.raises(ValueError, match="final"):
        write_results(result, tmp_path / "again", plots=False)


def test_default_out_dir_is_unique(tmp_path):
    sc = load_scenario("fig4a-ellipse-2d-n2")
    first, second = default_out_dir(sc, root=tmp_path), default_out_dir(sc, root=tmp_path)
    assert first != second and first.is_dir() and second.is_dir()
    assert first.parent == tmp_path and first.name.startswith("fig4a-ellipse-2d-n2-")


def test_print_summary_reports_the_numbers(capsys):
    result = run_reference(load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"']))
    print_summary(result, "somewhere")
    text = capsys.readouterr().out
    for piece in ("completed", "lower bound 4.5", "k0 = 0", "60.00 120.00 60.00", "consensus error",
                  "steps to 1e-6", "baseline", "somewhere"):
        assert piece in text, piece
