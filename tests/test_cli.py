"""The installed ``swarm`` console script, run as a real subprocess.

The subprocesses of this module are started together on a thread pool (each one is mostly
interpreter start-up), then every test checks its own finished run. Every bad scenario
file is also refused by the command line's ``main`` in this interpreter (exit code 2, one
line naming the key); two of them, and a bad flag, go through the real script too.
"""

import csv
import json
import os
import subprocess
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from agents.cli import main
from agents.engines.reference import run_reference
from scenarios import list_shipped, load_scenario
from swarm_util import swarm_script
from test_loader import BAD_FILES, bad_case

E2E = "fig4b-ellipse-2d-n3"
TIMEOUT_S = 120
#: The bad scenario files that the real script refuses too: the first (a plain scenario
#: error) and the first with extra flags (``# args:``), so both paths cross the process boundary.
SCRIPT_BAD = sorted({BAD_FILES[0], next((p for p in BAD_FILES if bad_case(p)[1]), BAD_FILES[0])})


def _bad_argv(path, out):
    return ["run", str(path), "--engine", "reference", "--out", str(out), "--no-plots", *bad_case(path)[1]]


def _run(args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([swarm_script(), *args], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=TIMEOUT_S, start_new_session=True)
    return proc


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run every command of this module at once; return {label: (CompletedProcess, out dir)}."""
    root = tmp_path_factory.mktemp("cli")
    jobs = {}
    for path in SCRIPT_BAD:
        out = root / f"bad-{path.stem}"
        jobs[f"bad:{path.stem}"] = (_bad_argv(path, out), out)
    jobs["e2e"] = (["run", E2E, "--engine", "reference", "--out", str(root / "e2e")], root / "e2e")
    jobs["list"] = (["list"], None)
    jobs["bad-flag"] = (["run", E2E, "--engine", "warp"], None)
    jobs["diverges"] = (["run", E2E, "--engine", "reference", "--no-plots", "--out",
                         str(root / "diverges"), "--set", "control.step=50"], root / "diverges")
    (root / "a-file").write_text("not a folder")
    jobs["out-is-a-file"] = (["run", E2E, "--engine", "reference", "--out", str(root / "a-file")], None)
    jobs["default-out"] = (["run", "fig4a-ellipse-2d-n2", "--engine", "reference", "--no-plots",
                            "--set", "control.steps=20"], root)
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        futures = {label: pool.submit(_run, args, root) for label, (args, _) in jobs.items()}
        return {label: (futures[label].result(), jobs[label][1]) for label in jobs}


@pytest.mark.parametrize("path", SCRIPT_BAD, ids=lambda p: p.stem)
def test_bad_scenario_exits_2_with_one_line_naming_the_key(runs, path):
    key, _ = bad_case(path)
    proc, out = runs[f"bad:{path.stem}"]
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert key in lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.stem)
def test_main_refuses_every_bad_scenario_with_exit_2_and_one_line_naming_the_key(path, tmp_path, capsys):
    key, _ = bad_case(path)
    out = tmp_path / "out"
    assert main(_bad_argv(path, out)) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert key in lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not (out / "summary.json").exists()


def test_a_bad_flag_exits_2_with_one_line(runs):
    proc, _ = runs["bad-flag"]
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "--engine" in proc.stderr and "Traceback" not in proc.stderr


def test_an_out_folder_that_cannot_be_made_exits_2_before_the_run(runs):
    proc, _ = runs["out-is-a-file"]
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--out" in proc.stderr and proc.stdout == ""


def test_list_names_every_shipped_scenario(runs):
    proc, _ = runs["list"]
    assert proc.returncode == 0, proc.stderr
    listed = [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
    assert listed == [name for name, _ in list_shipped()]
    assert len(listed) >= 7


def test_end_to_end_run_writes_the_results_folder(runs):
    proc, out = runs["e2e"]
    assert proc.returncode == 0, proc.stderr
    assert str(out) in proc.stdout and "completed" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == E2E and summary["engine"] == "reference"
    assert summary["status"] == "completed" and summary["reason"] == ""
    assert (summary["n"], summary["dim"], summary["k0"]) == (3, 2, 0)
    assert summary["lower_bound"] == pytest.approx(4.5, rel=1e-15)  # (sum c^2)^2 / d = 9 / 2
    assert summary["final"]["optimality_error"] < 1e-9
    assert summary["final"]["constraint_residual"] < 1e-10
    assert sorted(summary["final"]["angles_deg"]) == pytest.approx([60, 60, 120], abs=1e-6)
    assert summary["final"]["consensus_error"] is None and summary["network"] is None
    k = summary["steps_to_1e-6"]
    assert isinstance(k, int) and 0 < k < summary["steps"] == 1500
    assert summary["baseline"]["steps_to_1e-6"] == k
    assert summary["timing"]["wall_s"] > 0 and summary["timing"]["rounds_per_s"] > 0
    for name in ("trajectories.png", "optimality_error.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "timeseries.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1501 and rows[0]["step"] == "0" and rows[-1]["step"] == "1500"
    errors = np.array([float(r["optimality_error"]) for r in rows])
    assert errors[k] < 1e-6 <= errors[k - 1]
    assert all(r["consensus_error"] == "" for r in rows)
    assert float(rows[-1]["optimality_error"]) == summary["final"]["optimality_error"]


def test_reloading_the_written_scenario_reproduces_the_run(runs):
    _, out = runs["e2e"]
    sc = load_scenario(str(out / "scenario.toml"))
    assert sc.resolved == load_scenario(E2E).resolved
    again = run_reference(sc)
    with np.load(out / "trajectory.npz") as npz:
        np.testing.assert_array_equal(again.swarm.positions, npz["positions"])
        np.testing.assert_array_equal(again.baseline.positions, npz["baseline_positions"])
        assert "G_hat" not in npz.files


def test_a_diverging_run_exits_1_and_still_writes_a_readable_folder(runs):
    proc, out = runs["diverges"]
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "control.step" in summary["reason"]
    assert summary["reason"].startswith("diverged at step") and summary["steps_to_1e-6"] is None
    # The finite steps before the divergence are kept.
    assert summary["steps"] >= 1 and summary["final"]["optimality_error"] is not None


def test_default_results_folder_is_runs_name_timestamp(runs):
    proc, root = runs["default-out"]
    assert proc.returncode == 0, proc.stderr
    folders = list((root / "runs").glob("fig4a-ellipse-2d-n2-*"))
    assert len(folders) == 1
    stamp = folders[0].name[len("fig4a-ellipse-2d-n2-"):]
    assert len(stamp) == 15 and stamp[8] == "-" and stamp.replace("-", "").isdigit()
    assert json.loads((folders[0] / "summary.json").read_text())["steps"] == 20
