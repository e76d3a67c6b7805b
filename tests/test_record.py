"""MCAP recordings of a run: ``swarm run --record`` and ``swarm export``, read back with the ``mcap`` reader.

Expected values come from the results folder itself (``trajectory.npz``, ``timeseries.csv``)
and from the scenario (its links, its ellipse); the recording is decoded with the schema the
file carries (protobuf descriptors), not with the writer's code.
"""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap")
pytest.importorskip("google.protobuf")

from mcap.reader import make_reader

from agents.cli import main
from agents.record.readback import read_messages
from agents.record.scene import ellipsoid, quaternion
from agents.view.folder import load_run
from swarm_util import explain, swarm

SCHEMAS = {"/swarm/scene": ("foxglove.SceneUpdate", "protobuf", "protobuf"),
           "/swarm/tf": ("foxglove.FrameTransforms", "protobuf", "protobuf"),
           "/swarm/figures": ("swarm.Figures", "jsonschema", "json")}


def _xyz(p):
    return list(p) + [0.0] * (3 - len(p))


def _scenes(path):
    return [(t, m) for _, t, m in read_messages(path, topics=["/swarm/scene"])]


def _check_recording(path, folder, h):
    run = load_run(folder)
    positions = run.trajectory()["positions"]
    K = len(positions) - 1
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    found = {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding, c.message_encoding)
             for c in summary.channels.values()}
    assert found == SCHEMAS
    counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
    assert counts == {topic: K + 1 for topic in SCHEMAS}  # one message of each a step
    scenes = _scenes(path)
    for k in (0, 1, K // 2, K):
        t, scene = scenes[k]
        assert t == round(k * h * 1e9)
        sensors = {e.id: e for e in scene.entities}["sensors"]
        got = np.array([[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in sensors.spheres])
        assert np.array_equal(got, np.array([_xyz(p) for p in positions[k]]))  # bit for bit
    return run, scenes


def test_record_of_fig4b_has_the_folders_positions_and_figures(tmp_path):
    out = tmp_path / "run"
    proc = swarm("run", "fig4b-ellipse-2d-n3", "--engine", "reference", "--set", "control.steps=40",
                 "--out", out, "--no-plots", "--quiet", "--record")
    assert proc.returncode == 0, explain(proc)
    run, scenes = _check_recording(out / "run.mcap", out, h=0.1)
    assert "run.mcap" in json.loads((out / "summary.json").read_text())["files"]
    entities = {e.id: e for e in scenes[5][1].entities}
    assert set(entities) == {"sensors", "target", "links", "constraint"}
    tp = entities["target"].spheres[0].pose.position
    assert (tp.x, tp.y, tp.z) == (1.0, 0.5, 0.0)
    # the all-to-all law: every pair of the 3 sensors linked, a line list of 2 points a link
    assert len(entities["links"].lines[0].points) == 2 * 3
    ellipse = np.array([[p.x, p.y] for p in entities["constraint"].lines[0].points])
    assert np.allclose((ellipse[:, 0] / 4.0) ** 2 + (ellipse[:, 1] / 3.0) ** 2, 1.0)
    series = run.timeseries()
    figures = [m for _, _, m in read_messages(out / "run.mcap", topics=["/swarm/figures"])]
    assert [f["step"] for f in figures] == list(range(41))
    assert [f["optimality_error"] for f in figures] == series["optimality_error"].tolist()
    assert [f["V_E"] for f in figures] == series["constraint_residual"].tolist()
    assert all(f["consensus_error"] is None and f.get("bytes") is None for f in figures)  # all-to-all: no rounds


@pytest.mark.parametrize("engine", ["reference", pytest.param("vectorized", marks=pytest.mark.slow)])
def test_export_of_a_networked_folder_draws_the_runs_links(tmp_path, engine):
    out = tmp_path / "run"
    proc = swarm("run", "swarm-star-ellipse-2d-n7", "--engine", engine, "--set", "control.steps=30",
                 "--out", out, "--no-plots", "--quiet")
    assert proc.returncode == 0, explain(proc)
    target = tmp_path / "elsewhere.mcap"
    proc = swarm("export", out, "--mcap", target)
    assert proc.returncode == 0, explain(proc)
    assert "31 steps" in proc.stdout
    run, scenes = _check_recording(target, out, h=load_run(out).scenario()["control"]["step"])
    edges = run.summary["network"]["edges"]
    positions = run.trajectory()["positions"]
    links = {e.id: e for e in scenes[7][1].entities}["links"].lines[0].points
    pairs = np.array([[p.x, p.y, p.z] for p in links]).reshape(-1, 2, 3)
    expect = np.array([[_xyz(positions[7][i]), _xyz(positions[7][j])] for i, j in edges])
    assert np.array_equal(pairs, expect)
    figures = [m for _, _, m in read_messages(target, topics=["/swarm/figures"])]
    assert figures[3]["consensus_error"] == run.timeseries()["consensus_error"][3]


@pytest.mark.slow
def test_tracking_recording_moves_the_target_and_draws_the_estimate(tmp_path):
    out = tmp_path / "run"
    proc = swarm("run", "paper-tracking", "--engine", "reference", "--set", "tracking.duration=2.0",
                 "--out", out, "--no-plots", "--quiet", "--record")
    assert proc.returncode == 0, explain(proc)
    truth, estimate = load_run(out).tracking_truth()
    scenes = _scenes(out / "run.mcap")
    for j in (0, 5, len(truth) - 1):  # one gradient step a time step of dt = 0.1 s
        t, scene = scenes[j]
        assert t == round(j * 0.1 * 1e9)
        ent = {e.id: e for e in scene.entities}
        p = ent["target"].spheres[0].pose.position
        assert [p.x, p.y, p.z] == truth[j].tolist()
        q = ent["estimate"].spheres[0].pose.position
        assert [q.x, q.y, q.z] == estimate[j].tolist()
        assert len(ent["constraint"].lines) == 1  # three sensors on one altitude plane
        assert {pt.z for pt in ent["constraint"].lines[0].points} == {10.0}
    # the picture of the docs, drawn from the decoded recording alone
    from agents.record.picture import render

    png = tmp_path / "scene.png"
    assert render(out / "run.mcap", png, step=10) == 10
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_covariance_ellipsoid_has_the_covariances_axes():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    P = A @ A.T + 0.1 * np.eye(3)
    diam, (x, y, z, w) = ellipsoid(P, 3)
    # rotation matrix of the quaternion (hand formula), then R diag((d/2)^2) R^T must be P
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(R @ np.diag((diam / 2) ** 2) @ R.T, P, atol=1e-12)
    assert np.allclose(quaternion(np.eye(3)), (0, 0, 0, 1))


def test_export_of_what_is_not_a_results_folder_is_bad_input(tmp_path, capsys):
    assert main(["export", str(tmp_path / "nothing"), "--mcap", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0, err
    assert "no such folder" in err and "Traceback" not in err
    assert not Path(tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("flags, word", [(["--foxglove-port", "9000"], "--foxglove-port: only with --foxglove"),
                                         (["--foxglove", "--engine", "reference"], "--foxglove"),
                                         (["--run-id", "a/b"], "--run-id"),
                                         (["--run-id", "x", "--engine", "vectorized"], "--run-id")])
def test_run_flags_refused_before_anything_starts(tmp_path, flags, word, capsys):
    assert main(["run", "fig4b-ellipse-2d-n3", *flags, "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm: error: ") and word in err and err.count("\n") == 1, err
