"""The figures of a run say what happened: first crossing and settled step, the baseline's own
numbers, a failed run never converged, and a sweep row that only a finished run fills (issue 23,
parts 4 and 5). Expected steps are found here by plain loops over the run's errors."""

import csv
from pathlib import Path

import numpy as np
import pytest

from agents.engines.reference import run_reference
from agents.results.console import summary_lines
from agents.results.summary import build_summary
from agents.sweeps import worker
from consensus.problem.law import run_all_to_all
from scenarios import load_scenario
from swarm_util import read_summary, swarm

TOL = 1e-6


def _first_below(errors):
    for k, e in enumerate(errors):
        if e < TOL:
            return k
    return None


def _settled(errors):
    """The first step from which every later error is <= TOL, scanning back from the end."""
    k = None
    for j in range(len(errors) - 1, -1, -1):
        if not errors[j] <= TOL:
            break
        k = j
    return k


@pytest.fixture(scope="module")
def killed():
    """faults-cycle10-kill on the reference engine: agent 4 leaves after step 150."""
    result = run_reference(load_scenario("faults-cycle10-kill"))
    return result, build_summary(result)


def test_a_departure_after_the_first_crossing_gives_a_later_settled_step(killed):
    result, s = killed
    errors = [float(e) for e in result.swarm.optimality_error]
    first, settled = _first_below(errors), _settled(errors)
    assert first < 151 < settled      # crossed before the kill, went back up, settled after it
    assert s["steps_to_1e-6"] == first and s["settled_steps_to_1e-6"] == settled
    base = [float(e) for e in result.baseline.optimality_error]
    assert s["baseline"]["steps_to_1e-6"] == _first_below(base)
    assert s["baseline"]["settled_steps_to_1e-6"] == _settled(base)


def test_the_console_labels_both_steps_and_tells_the_survivors_recovery(killed):
    _, s = killed
    text = "\n".join(summary_lines(s, "out"))
    first, settled = s["steps_to_1e-6"], s["settled_steps_to_1e-6"]
    assert f"steps to 1e-6: {first} first, {settled} settled (baseline {s['baseline']['steps_to_1e-6']})" in text
    assert (f"optimality recovered: the survivors' error at or below 1e-6 from step {settled} on "
            f"({settled - 151} steps after step 151)") in text


def test_the_console_gives_one_number_when_they_agree_and_the_messages_lost():
    result = run_reference(load_scenario("faults-cycle8-loss"))
    s = build_summary(result)
    lost = int(result.swarm.lost)
    assert lost > 0 and s["faults"]["dropped"]["lost"] == lost
    text = "\n".join(summary_lines(s, "out"))
    if s["steps_to_1e-6"] == s["settled_steps_to_1e-6"]:
        assert f"steps to 1e-6: {s['steps_to_1e-6']} (baseline" in text and "settled" not in text
    assert f"messages: {lost} lost" in text


def test_a_networked_run_reports_its_baseline_not_its_swarm():
    # The cycle of 3 lags the all-to-all law: the baseline, run here on its own, is earlier.
    sc = load_scenario("fig4b-ellipse-2d-n3", ["network.graph=cycle", "control.steps=300"])
    s = build_summary(run_reference(sc))
    alone = run_all_to_all(sc.law(), sc.positions, 300)
    expected = _first_below([float(e) for e in alone.optimality_error])
    assert s["baseline"]["steps_to_1e-6"] == expected
    assert s["baseline"]["settled_steps_to_1e-6"] == _settled([float(e) for e in alone.optimality_error])
    assert s["steps_to_1e-6"] is not None and s["steps_to_1e-6"] > expected


@pytest.mark.slow
def test_a_run_that_failed_after_going_below_1e6_has_no_steps_to(tmp_path):
    # A path of 3 whose middle agent is killed at step 250, long after the error fell below
    # 1e-6 (about step 160): the survivors are cut in two and the run fails.
    out = tmp_path / "run"
    done = swarm("run", "fig4b-ellipse-2d-n3", "--engine", "processes", "--set", "network.graph=path",
                 "--set", "control.steps=300", "--set", 'faults.crashes=[{agent=1, step=250, mode="kill"}]',
                 "--set", "network.timeout_s=60", "--out", out, "--no-plots", "--quiet", timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    s = read_summary(out)
    assert s["status"] == "failed" and "disconnected" in s["reason"]
    (gone,) = s["faults"]["departed"]
    assert gone["agent"] == 1 and gone["last_step"] == gone["killed_at_step"] == 250, gone
    with open(out / "timeseries.csv", newline="") as fh:
        errors = [float(r["optimality_error"]) for r in csv.DictReader(fh)]
    assert _first_below(errors) is not None and _first_below(errors) < 250   # it had converged
    assert s["steps_to_1e-6"] is None and s["settled_steps_to_1e-6"] is None


@pytest.mark.parametrize("where", ["run_scenario", "write_results"])
def test_a_worker_whose_run_raises_leaves_a_failed_row(where, monkeypatch, tmp_path):
    def boom(*args, **kwargs):
        raise (RuntimeError("boom") if where == "run_scenario" else OSError(28, "No space left on device"))

    monkeypatch.setattr(worker, where, boom)
    key, row = worker.run_task(("k", ("fig4b-ellipse-2d-n3", ["control.steps=5"], "reference",
                                      str(tmp_path / "r"))))
    assert key == "k" and row["status"] == "failed" and row["status"] != "completed"
    assert ("RuntimeError: boom" if where == "run_scenario" else "OSError") in row["reason"]
    assert row["steps_to_1e-6"] is None and row["settled_steps_to_1e-6"] is None and row["run"] is None


@pytest.mark.slow
def test_a_resumed_sweep_runs_again_its_failed_by_raising_and_interrupted_rows(tmp_path):
    out = tmp_path / "sweep"
    cmd = ["sweep", "fig4b-ellipse-2d-n3", "--vary", "seed=0,1,2", "--set", "control.steps=200", "--quiet",
           "--out", out, "--jobs", 1]
    assert swarm(*cmd, timeout=300).returncode == 0
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["completed"] * 3
    assert rows[0]["settled_steps_to_1e-6"] == str(read_summary(rows[0]["run"])["settled_steps_to_1e-6"])
    stamp = Path(rows[2]["run"], "summary.json").stat().st_mtime_ns
    planted = [dict(rows[0], status="failed", reason="RuntimeError: boom", run=""),
               dict(rows[1], status="interrupted", reason="interrupted by the user"), rows[2]]
    planted[0]["steps_to_1e-6"] = ""
    with open(out / "sweep.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows([{k: r[k] for k in rows[0]} for r in planted])
    assert swarm(*cmd, timeout=300).returncode == 0
    with open(out / "sweep.csv", newline="") as fh:
        again = list(csv.DictReader(fh))
    assert [r["status"] for r in again] == ["completed"] * 3
    for old, new in zip(rows, again):
        assert new["steps_to_1e-6"] == old["steps_to_1e-6"] and new["final_optimality_error"] == old[
            "final_optimality_error"]
    assert Path(rows[2]["run"], "summary.json").stat().st_mtime_ns == stamp   # kept
    assert np.isfinite(float(again[0]["final_optimality_error"]))
