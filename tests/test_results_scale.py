"""Results at scale: angles as statistics, rho from sparse eigenvalues, small summaries, fast writes."""

import json
import os
import time

import numpy as np
import pytest

from agents.results import angles as result_angles
from agents.results.folder import write_results
from agents.engines.reference import run_reference
from consensus.network import spectral
from consensus.problem import angles
from consensus.network.graphs import build_graph
from consensus.problem.placement import pairwise_angles
from swarm_util import make_scenario, read_summary, swarm


def _sphere(n, d, seed):
    s = np.random.default_rng(seed).normal(size=(n, d))
    return 5.0 * s / np.linalg.norm(s, axis=1, keepdims=True)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("mean_max_n", [10 ** 6, 10])   # exact blocks, then nearest neighbours
def test_angle_stats_agree_with_every_pairwise_angle(d, mean_max_n, monkeypatch):
    monkeypatch.setattr(angles, "MEAN_MAX_N", mean_max_n)
    monkeypatch.setattr(angles, "BLOCK_PAIRS", 97)        # many blocks, ragged last one
    s, p = _sphere(157, d, seed=d), np.array([0.3, -0.2, 0.1][:d])
    every = pairwise_angles(s, p)
    stats = angles.angle_stats(s, p)
    assert stats["pairs"] == len(every) == 157 * 156 // 2
    # arccos loses digits near 0 and 180 deg; the chord formula does not.
    assert stats["min"] == pytest.approx(every.min(), abs=1e-7)
    assert stats["max"] == pytest.approx(every.max(), abs=1e-7)
    if mean_max_n > 157:
        assert stats["mean"] == pytest.approx(every.mean(), rel=1e-12)
    else:
        assert stats["mean"] is None


def test_angle_stats_of_a_hand_placement():
    # Bearings at 0, 90 and 180 deg: pairs 90, 180, 90.
    s = np.array([[2.0, 1.0], [1.0, 2.0], [0.0, 1.0]])
    assert angles.angle_stats(s, np.array([1.0, 1.0])) == {"pairs": 3, "min": 90.0, "max": 180.0, "mean": 120.0}


@pytest.mark.parametrize("kind, params", [("cycle", {}), ("path", {}), ("grid", {}), ("star", {}),
                                          ("random_geometric", {"radius": 0.15})])
@pytest.mark.parametrize("weights", ["metropolis", "max_degree"])
def test_sparse_rho_is_the_dense_two_norm(kind, params, weights, monkeypatch):
    graph = build_graph(kind, 420, seed=3, **params)
    monkeypatch.setattr(spectral, "DENSE_MAX_N", 10 ** 6)
    dense = spectral.graph_rho(graph, kind=weights)           # the 2-norm of the dense matrix
    monkeypatch.setattr(spectral, "DENSE_MAX_N", 0)
    assert spectral.graph_rho(graph, kind=weights) == pytest.approx(dense, abs=1e-12)


def test_sparse_rho_of_a_ring_of_ten_thousand_is_its_cosine():
    # Metropolis on a cycle: W = I/3 + (shift + shift^T)/3, eigenvalues 1/3 + 2/3 cos(2 pi k / n).
    n = 10_000
    t0 = time.perf_counter()
    r = spectral.graph_rho(build_graph("cycle", n, seed=0))
    assert time.perf_counter() - t0 < 10.0
    assert r == pytest.approx(1 / 3 + 2 / 3 * np.cos(2 * np.pi / n), abs=1e-12)


@pytest.mark.slow
def test_summary_of_two_thousand_sensors_is_under_a_megabyte(tmp_path):
    n = 2000
    sc = make_scenario("n2000", _sphere(n, 3, seed=1), [0.0, 0.0, 0.0],
                       network={"graph": "cycle"}, control={"step": 0.01, "steps": 2})
    result = run_reference(sc)
    t0 = time.perf_counter()
    write_results(result, tmp_path, plots=True)
    wrote = time.perf_counter() - t0
    size = os.path.getsize(tmp_path / "summary.json")
    assert size < 1_000_000, size
    s = read_summary(tmp_path)
    final = s["final"]
    assert final["angles_deg"] is None and final["angle_stats"]["pairs"] == n * (n - 1) // 2
    assert s["network"]["edge_count"] == n and s["network"]["edges"] is not None
    assert "trajectories.png" in s["plots_skipped"] and "trajectories.png" not in s["files"]
    npz = np.load(tmp_path / "trajectory.npz")
    assert "angles_deg" not in npz.files   # above NPZ_MAX_N
    assert wrote < 30.0, wrote


def test_a_few_sensors_keep_the_angle_lists(tmp_path):
    sc = make_scenario("n4", _sphere(4, 2, seed=2), [0.0, 0.0], control={"steps": 3})
    write_results(run_reference(sc), tmp_path, plots=False)
    s = read_summary(tmp_path)
    npz = np.load(tmp_path / "trajectory.npz")
    assert len(s["final"]["angles_deg"]) == 6 and s["final"]["angle_stats"]["pairs"] == 6
    assert np.array_equal(npz["angles_deg"], s["final"]["angles_deg"])
    assert min(s["final"]["angles_deg"]) == s["final"]["angle_stats"]["min"]
    assert result_angles.LISTED_MAX_N >= 4


@pytest.mark.slow
def test_ten_thousand_sensors_run_and_write_their_folder(tmp_path):
    n = 10_000
    sc = make_scenario("n10000", _sphere(n, 3, seed=4), [0.0, 0.0, 0.0],
                       network={"graph": "cycle"}, control={"step": 0.01, "steps": 50})
    from scenarios import dump_toml

    path = tmp_path / "n10000.toml"
    path.write_text(dump_toml(sc.resolved))
    t0 = time.perf_counter()
    done = swarm("run", path, "--engine", "reference", "--out", tmp_path / "out", timeout=900)
    took = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr
    s = read_summary(tmp_path / "out")
    assert s["status"] == "completed" and s["steps"] == 50 and s["n"] == n
    print(f"n = {n}: swarm run took {took:.1f} s, of which the run {s['timing']['wall_s']:.1f} s")
