"""``swarm run --engine vectorized``: the same results as the reference engine, to round-off."""

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.engines.vectorized import run_vectorized
from agents.results.summary import build_summary
from scenarios import load_scenario
from swarm_util import read_summary, swarm

CASES = [
    ("fig4b-ellipse-2d-n3", []),
    ("fig5b-altitude-3d-n4", ["control.steps=700"]),
    ("swarm-uav-ugv-ring-3d", ["control.steps=300"]),
    ("swarm-grid-3d-n12", ["control.steps=300", "network.estimator=dac", "network.rounds_per_step=3"]),
    ("faults-cycle10-kill", ["control.steps=300"]),
    ("faults-cycle8-loss", ["control.steps=200"]),
    ("paper-tracking", ["tracking.duration=10"]),
]


@pytest.mark.parametrize("name, sets", CASES)
def test_the_vectorized_engine_ends_as_the_reference_does(name, sets):
    scenario = load_scenario(name, sets)
    ref, vec = build_summary(run_reference(scenario)), build_summary(run_vectorized(scenario))
    assert vec["engine"] == "vectorized" and vec["status"] == ref["status"] == "completed"
    assert vec["steps"] == ref["steps"]
    if ref["steps_to_1e-6"] is not None:
        assert abs(vec["steps_to_1e-6"] - ref["steps_to_1e-6"]) <= 1
    scale = max(abs(ref["lower_bound"]), 1.0)
    assert abs(vec["final"]["optimality_error"] - ref["final"]["optimality_error"]) <= 1e-9 * scale
    np.testing.assert_allclose(vec["final"]["positions"], ref["final"]["positions"], rtol=1e-9, atol=1e-9)
    if "tracking" in ref:
        assert vec["tracking"]["moving"]["rmse"] == pytest.approx(ref["tracking"]["moving"]["rmse"], rel=1e-9)


def test_stored_steps_reach_the_results_folder(tmp_path):
    proc = swarm("run", "swarm-uav-ugv-ring-3d", "--engine", "vectorized", "--no-plots", "--quiet",
                 "--set", "control.steps=100", "--set", "output.every=7", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    npz = np.load(tmp_path / "trajectory.npz")
    expected = sorted(set(range(0, 101, 7)) | {100})
    assert npz["stored_steps"].tolist() == expected
    assert npz["positions"].shape[0] == len(expected) and npz["G_hat"].shape[0] == len(expected)
    assert len(npz["optimality_error"]) == 101 and read_summary(tmp_path)["steps"] == 100
