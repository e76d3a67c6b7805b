"""``swarm sweep``: combinations, rows equal to single runs, resume, invalid rows, Dask."""

import csv
import json
import os

import pytest

from agents.sweeps.grid import Combination, combinations, parse_vary, split_values
from agents.sweeps.worker import RESULT_COLUMNS
from scenarios import ScenarioError
from swarm_util import read_summary, swarm

SCENARIO = "fig4b-ellipse-2d-n3"
BASE = ["--set", "control.steps=300", "--quiet"]


def _rows(folder):
    with open(os.path.join(folder, "sweep.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


def _ok(proc):
    assert proc.returncode == 0, f"exit {proc.returncode}\nstdout: {proc.stdout}\nstderr: {proc.stderr}"


def test_values_split_on_top_level_commas_only():
    assert split_values("1, 2 ,3") == ["1", "2", "3"]
    assert split_values("[[0,1],[1,2]],[[0,2]]") == ["[[0,1],[1,2]]", "[[0,2]]"]
    assert split_values('"a,b",c') == ['"a,b"', "c"]


@pytest.mark.parametrize("flags, match", [
    (["network.graph"], "expected KEY=V1,V2"),
    (["network.graph=cycle,,path"], "empty value"),
    (["seed=0,1", "seed=2"], "varied twice"),
    ([], "at least one"),
])
def test_bad_vary_flags_name_the_flag(flags, match):
    with pytest.raises(ScenarioError, match=match):
        parse_vary(flags)


def test_the_product_has_every_combination_first_key_slowest():
    combos = combinations(parse_vary(["a.x=1,2", "b.y=p,q,r"]))
    assert [c.key for c in combos] == [(a, b) for a in "12" for b in "pqr"]
    assert combos[4].overrides() == ["a.x=2", "b.y=q"]
    assert len({c.folder() for c in combos}) == 6
    long = Combination(7, {"network.edges": "[" + ",".join(f"[{i},{i + 1}]" for i in range(60)) + "]"})
    assert len(long.folder()) < 90 and long.folder().startswith("0007-")


@pytest.mark.slow
def test_a_sweep_row_equals_the_single_run_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "sweep"
    vary = ["--vary", "network.graph=cycle,path,grid", "--vary", "seed=0,1"]
    proc = swarm("sweep", SCENARIO, *vary, *BASE, "--out", out, "--jobs", 2)
    _ok(proc)
    rows = _rows(out)
    assert list(rows[0]) == ["network.graph", "seed", *RESULT_COLUMNS]
    assert [(r["network.graph"], r["seed"]) for r in rows] == [(g, s) for g in ("cycle", "path", "grid")
                                                               for s in ("0", "1")]
    assert [r["status"] for r in rows] == ["completed"] * 6
    single = tmp_path / "single"
    _ok(swarm("run", SCENARIO, "--engine", "reference", "--no-plots", "--set", "control.steps=300",
              "--set", "network.graph=path", "--set", "seed=1", "--out", single))
    expected = read_summary(single)
    row = rows[3]
    assert int(row["steps_to_1e-6"]) == expected["steps_to_1e-6"]
    # The baseline's column is the baseline's (the path lags it), not the swarm's again.
    assert int(row["baseline_steps_to_1e-6"]) == expected["baseline"]["steps_to_1e-6"] != expected["steps_to_1e-6"]
    assert int(row["settled_steps_to_1e-6"]) == expected["settled_steps_to_1e-6"]
    assert float(row["final_optimality_error"]) == expected["final"]["optimality_error"]
    assert float(row["rho"]) == expected["network"]["rho"]
    assert read_summary(row["run"])["steps_to_1e-6"] == expected["steps_to_1e-6"]
    for name in ("steps_vs_rho.png", "optimality_error.png"):
        assert (out / name).stat().st_size > 10_000
    # Resume: drop one row as if the sweep had been killed before it; only that one runs again.
    stamps = {r["run"]: os.stat(os.path.join(r["run"], "summary.json")).st_mtime_ns for r in rows}
    with open(out / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows[:2] + rows[3:])
    _ok(swarm("sweep", SCENARIO, *vary, *BASE, "--out", out, "--jobs", 2))
    again = _rows(out)
    assert again == rows[:2] + [again[2]] + rows[3:] and again[2]["status"] == "completed"
    changed = [run for run, t in stamps.items() if os.stat(os.path.join(run, "summary.json")).st_mtime_ns != t]
    assert changed == [rows[2]["run"]]


@pytest.mark.slow
def test_invalid_combinations_are_rows_and_another_command_is_refused(tmp_path):
    out = tmp_path / "sweep"
    proc = swarm("sweep", SCENARIO, "--vary", "network.rows=1,2", "--set", "network.graph=grid", *BASE,
                 "--out", out, "--jobs", 1)
    _ok(proc)
    rows = _rows(out)
    assert rows[0]["status"] == "completed"
    assert rows[1]["status"] == "invalid" and "network.rows" in rows[1]["reason"]
    assert "2 rows (1 completed, 1 invalid)" in proc.stdout
    other = swarm("sweep", SCENARIO, "--vary", "seed=0,1", *BASE, "--out", out)
    assert other.returncode == 2 and "another command" in other.stderr
    assert other.stderr.count("\n") == 1 and "Traceback" not in other.stderr
    bad = swarm("sweep", SCENARIO, "--vary", "seed", "--out", tmp_path / "x")
    assert bad.returncode == 2 and "--vary" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_a_sweep_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        out = tmp_path / "sweep"
        proc = swarm("sweep", SCENARIO, "--vary", "network.graph=cycle,path", *BASE, "--out", out,
                     "--scheduler", cluster.scheduler_address)
        _ok(proc)
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["completed", "completed"]
    local = tmp_path / "local"
    _ok(swarm("sweep", SCENARIO, "--vary", "network.graph=cycle,path", *BASE, "--out", local, "--jobs", 1))
    for a, b in zip(rows, _rows(local)):
        assert a["steps_to_1e-6"] == b["steps_to_1e-6"] and a["final_optimality_error"] == b["final_optimality_error"]
    assert json.loads((out / "sweep.json").read_text())["engine"] == "reference"
