"""The command line around a run: --out into an existing folder, a closed pipe, start-up messages."""

import subprocess
import sys

import pytest

from agents.cli import main
from agents.engines.children import Children
from agents.monitor.startup import startup_failure
from agents.results.console import summary_lines
from agents.results.ids import agent_ids
from swarm_util import read_summary, swarm_script

NAME = "fig4b-ellipse-2d-n3"


def _run(out, *extra, name=NAME):
    return main(["run", name, "--engine", "reference", "--set", "control.steps=5", "--out", str(out), *extra])


def test_out_into_a_folder_of_other_files_is_refused_with_one_line(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert _run(tmp_path) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0] and "--out" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_out_into_a_result_of_another_scenario_is_refused(tmp_path, capsys):
    assert _run(tmp_path, name="fig4a-ellipse-2d-n2") == 0
    capsys.readouterr()
    assert _run(tmp_path) == 2
    assert "fig4a-ellipse-2d-n2" in capsys.readouterr().err
    assert read_summary(tmp_path)["scenario"] == "fig4a-ellipse-2d-n2"


def test_force_writes_there_and_keeps_files_that_are_no_result(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    assert _run(tmp_path, "--force", "--no-plots") == 0
    assert (tmp_path / "notes.txt").read_text() == "mine" and read_summary(tmp_path)["scenario"] == NAME


def test_a_new_result_of_the_same_scenario_leaves_no_stale_file(tmp_path):
    assert _run(tmp_path) == 0
    assert (tmp_path / "trajectories.png").exists()
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "agent-0.log").write_text("old")   # a failed run's logs
    assert _run(tmp_path, "--no-plots") == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(read_summary(tmp_path)["files"]) == [
        "scenario.toml", "status.json", "summary.json", "timeseries.csv", "trajectory.npz"]


def test_a_closed_pipe_is_no_error():
    proc = subprocess.Popen([swarm_script(), "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()   # the reader is gone before the first line (as `swarm list | head -0`)
    err = proc.stderr.read()
    assert proc.wait(timeout=60) == 0 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_long_id_lists_are_summarised():
    assert agent_ids(range(200)) == "200 agents (0-199)"
    assert agent_ids([4]) == "agent 4"
    text = agent_ids(list(range(0, 400, 2)))
    assert text.startswith("200 agents (0, 2, 4, 6, ...") and len(text) < 60


def test_the_start_up_failure_names_the_agent_that_never_came_up():
    everyone = set(range(200))
    reason = startup_failure(200, everyone - {7, 8, 9}, everyone - {7, 8, 9}, everyone - {7})
    assert reason.startswith("monitor: agent 7 never came up")
    assert "agents 8, 9 did not finish the neighbour handshake" in reason
    assert startup_failure(200, set(), set(), set()) == ("monitor: 200 agents (0-199) never came up (no liveliness "
                                                "token, no READY) within the start-up time")


def test_failures_list_the_first_child_to_end_first(tmp_path):
    with Children(str(tmp_path)) as children:
        late = children.start("agent 0", ["sh", "-c", "sleep 0.6; echo waited >&2; exit 1"])
        first = children.start("agent 5", ["sh", "-c", "echo cannot start >&2; exit 1"])
        first.wait()
        children.note_exits()
        late.wait()
        children.note_exits()
    assert children.failures().startswith("agent 5 exited 1: cannot start; agent 0 exited 1")
    assert children.logs() == {"agent-5.log": "cannot start\n", "agent-0.log": "waited\n"}


def test_a_folder_given_as_scenario_is_one_clear_line(tmp_path, capsys):
    assert main(["run", str(tmp_path), "--engine", "reference"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a folder" in err[0] and "scenario file" in err[0]


def test_a_run_without_tracking_imports_neither_filterpy_nor_scipy():
    code = ("import sys; import agents.cli, agents.engines.reference, agents.engines.launcher, "
            "agents.monitor.run, agents.agent.process; "
            "print(sorted(m for m in ('filterpy', 'scipy') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "[]", done.stdout + done.stderr


def _summary(**over):
    s = {"scenario": "x", "engine": "reference", "status": "completed", "reason": "", "n": 10, "k0": 0,
         "lower_bound": 4.5, "network": None, "steps": 40, "steps_to_1e-6": None,
         "final": {"optimality_error": -7.11e-15, "constraint_residual": 0.0, "consensus_error": None,
                   "angles_deg": None, "angle_stats": {"pairs": 45, "min": 10.0, "max": 170.0, "mean": 90.0}},
         "baseline": {"steps_to_1e-6": 12}, "timing": {"wall_s": 1.0}}
    s.update(over)
    return s


def test_the_console_says_round_off_and_did_not_reach():
    text = "\n".join(summary_lines(_summary(), "out"))
    assert "optimality error 0 (round-off)" in text
    assert "did not reach 1e-6 in 40 steps (baseline 12)" in text
    assert "45 pairs, from 10.00 to 170.00, mean 90.00" in text


def test_the_console_tells_a_fault_run_and_a_tracking_run():
    faults = {"injected": {"crashes": [{"agent": 4, "step": 150}]}, "recovered_step": 486,
              "departed": [{"agent": 4, "cause": "kill", "step": 151}]}
    final = {**_summary()["final"], "n": 9}
    text = "\n".join(summary_lines(_summary(faults=faults, final=final, **{"steps_to_1e-6": 300}), "out"))
    assert "faults: agent 4 (kill) at step 151; 9 survivors of 10" in text
    assert "recovered: consensus error below 1e-6 from step 486 on" in text
    tracking = {"moving": {"rmse": 0.25}, "stationary": {"rmse": 1.5}}
    assert "tracking RMSE: moving 0.25, stationary 1.5" in "\n".join(summary_lines(_summary(tracking=tracking), "o"))
