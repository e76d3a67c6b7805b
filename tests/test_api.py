"""The Python API: ``agents.run`` and ``agents.sweep`` against what ``swarm run`` and ``swarm sweep`` write."""

import csv
import json
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

import numpy as np
import pytest

import agents
from agents.engines import select
from scenarios import ScenarioError, load_scenario
from swarm_util import swarm

RING = "swarm-uav-ugv-ring-3d"
ELLIPSE = "fig4b-ellipse-2d-n3"
SHORT = {"control.steps": 30}


def _shipped_tables(name):
    return tomllib.loads((resources.files("scenarios") / "shipped" / f"{name}.toml").read_text())


def _without_timing(summary):
    return {k: v for k, v in summary.items() if k != "timing"}


def _column(path, name):
    with open(path, newline="") as fh:
        return np.array([float(row[name]) if row[name] else np.nan for row in csv.DictReader(fh)])


def _settled_by_hand(errors, tol):
    """The first step k with every error from k on at or below tol (None if the last one is above)."""
    k = len(errors)
    while k > 0 and errors[k - 1] <= tol:
        k -= 1
    return None if k == len(errors) else k


@pytest.mark.parametrize("name", [RING, ELLIPSE])
def test_every_attribute_of_a_run_is_what_swarm_run_writes(tmp_path, name):
    cli = swarm("run", name, "--engine", "reference", "--set", "control.steps=30", "--no-plots", "--quiet",
                "--out", tmp_path / "cli")
    assert cli.returncode == 0, cli.stderr
    run = agents.run(name, set=SHORT, out=tmp_path / "api")
    bare = agents.run(name, set=SHORT)
    with open(tmp_path / "cli" / "summary.json") as fh:
        written = json.load(fh)
    with open(tmp_path / "api" / "summary.json") as fh:
        assert run.summary == json.load(fh)
    assert _without_timing(run.summary) == _without_timing(written)
    assert _without_timing(bare.summary) == {k: v for k, v in _without_timing(written).items() if k != "files"}
    assert (run.status, run.reason, run.ok) == (written["status"], written["reason"], True)
    assert run.folder == tmp_path / "api" and bare.folder is None
    with np.load(tmp_path / "cli" / "trajectory.npz") as npz:
        for r in (run, bare):
            assert r.positions.shape == (31, r.scenario.n, r.scenario.dim)
            assert np.array_equal(r.positions, npz["positions"])
            assert np.array_equal(r.optimality_error, npz["optimality_error"])
            assert np.array_equal(r.baseline.positions, npz["baseline_positions"])
            assert np.array_equal(r.baseline.optimality_error, npz["baseline_optimality_error"])
    consensus = _column(tmp_path / "cli" / "timeseries.csv", "consensus_error")
    if written["network"] is None:
        assert run.consensus_error is None and np.all(np.isnan(consensus))
    else:
        assert np.array_equal(run.consensus_error, consensus)
        assert run.consensus_error[-1] == written["final"]["consensus_error"]
    assert run.scenario.resolved == load_scenario(name, ["control.steps=30"]).resolved and run.engine == "reference"


def test_steps_to_is_the_first_step_from_which_the_error_stays_below():
    run = agents.run(RING, engine="vectorized", set={"control.steps": 200})
    errors = run.optimality_error
    for tol in (1e-2, 1e-4, 1e-6, 1e-9, 0.0, float(errors[57])):
        assert run.steps_to(tol) == _settled_by_hand(errors, tol), tol
        assert run.baseline.steps_to(tol) == _settled_by_hand(run.baseline.optimality_error, tol), tol
    k = run.steps_to(1e-6)
    assert k is not None and errors[k - 1] > 1e-6 and np.all(errors[k:] <= 1e-6)
    assert run.steps_to(errors.min() / 2) is None
    with pytest.raises(ValueError, match="tol: expected a finite number >= 0, got -1"):
        run.steps_to(-1)


def test_set_none_removes_a_key_and_a_table(tmp_path):
    text = (resources.files("scenarios") / "shipped" / f"{RING}.toml").read_text()
    assert "rounds_per_step = 4\n" in text
    edited = tmp_path / "edited.toml"
    edited.write_text(text.replace("rounds_per_step = 4\n", ""))
    run = agents.run(RING, set={"network.rounds_per_step": None, "control.steps": 20, "no.such.key": None})
    assert run.scenario.resolved == load_scenario(str(edited), ["control.steps=20"]).resolved
    assert run.summary["network"]["rounds_per_step"] != 4
    alone = agents.run(RING, set={"network": None, "control.steps": 20})
    assert alone.summary["network"] is None and alone.consensus_error is None
    assert "network" not in alone.scenario.resolved
    table = agents.run(ELLIPSE, set={"network": {"graph": "path", "rounds_per_step": 3}, "control.steps": 20})
    assert (table.summary["network"]["graph"], table.summary["network"]["rounds_per_step"]) == ("path", 3)
    with pytest.raises(ScenarioError, match="--set control.steps.x: control.steps is not a table"):
        agents.run(RING, set={"control.steps.x": None})


def test_a_dict_and_a_scenario_object_run_like_the_shipped_name():
    named = agents.run(RING, set=SHORT)
    tables = _shipped_tables(RING)
    from_dict = agents.run(tables, set={"control.steps": np.int64(30)})
    tables["control"]["steps"] = 30
    tables["sensors"]["positions"] = np.array(tables["sensors"]["positions"])
    from_arrays = agents.run(tables)
    from_object = agents.run(load_scenario(RING, ["control.steps=30"]))
    object_and_set = agents.run(load_scenario(RING), set={"control.steps": "30"})
    for other in (from_dict, from_arrays, from_object, object_and_set):
        assert other.scenario.resolved == named.scenario.resolved
        assert np.array_equal(other.positions, named.positions)
        assert np.array_equal(other.consensus_error, named.consensus_error)
        assert _without_timing(other.summary) == _without_timing(named.summary)


def _cli_error(args, cwd):
    proc = swarm("run", *args, "--engine", "reference", "--no-plots", "--quiet", cwd=cwd)
    assert proc.returncode == 2, proc.stderr
    return proc.stderr


@pytest.mark.slow
def test_a_bad_scenario_raises_the_line_swarm_run_prints(tmp_path):
    bad_toml = tmp_path / "broken.toml"
    bad_toml.write_text("name = 'x'\ndim = [\n")
    tables = _shipped_tables(ELLIPSE)
    del tables["dim"]
    tables["control"]["step"] = "fast"
    no_dim = tmp_path / "no-dim.toml"
    from scenarios import dump_toml

    no_dim.write_text(dump_toml(tables))
    cases = [  # (agents.run arguments, swarm run arguments)
        ((ELLIPSE, {"control.step": -1}), [ELLIPSE, "--set", "control.step=-1"]),
        ((ELLIPSE, {"network.graph": "hexagon"}), [ELLIPSE, "--set", "network.graph=hexagon"]),
        (("no-such-scenario", None), ["no-such-scenario"]),
        ((str(bad_toml), None), [str(bad_toml)]),
        ((tables, None), [str(no_dim)]),
    ]
    with ThreadPoolExecutor(max_workers=len(cases)) as pool:
        printed = list(pool.map(lambda case: _cli_error(case[1], tmp_path), cases))
    for (args, _), stderr in zip(cases, printed):
        with pytest.raises(ScenarioError) as caught:
            agents.run(args[0], set=args[1])
        assert "".join(f"swarm: error: {line}\n" for line in str(caught.value).splitlines()) == stderr


def test_a_run_that_diverges_returns_a_failed_run(tmp_path):
    run = agents.run(ELLIPSE, set={"control.step": 50, "control.steps": 40, "network.graph": "cycle"},
                     out=tmp_path / "out")
    assert run.status == "failed" and not run.ok
    assert run.reason.startswith("diverged at step ") and run.summary["reason"] == run.reason
    assert run.summary["steps_to_1e-6"] is None and len(run.optimality_error) == run.summary["steps"] + 1
    with open(tmp_path / "out" / "summary.json") as fh:
        assert json.load(fh)["status"] == "failed"


def test_an_interrupted_run_writes_its_folder_then_raises_keyboard_interrupt(tmp_path, monkeypatch):
    real = select.run_scenario

    def interrupted(*args, **kwargs):
        result = real(*args, **kwargs)
        result.status, result.reason = "interrupted", "interrupted by the user"
        return result

    monkeypatch.setattr(select, "run_scenario", interrupted)
    with pytest.raises(KeyboardInterrupt, match="interrupted by the user"):
        agents.run(ELLIPSE, set=SHORT, out=tmp_path / "out")
    with open(tmp_path / "out" / "summary.json") as fh:
        assert json.load(fh)["status"] == "interrupted"


@pytest.mark.parametrize("call, error, match", [
    (lambda: agents.run(ELLIPSE, engine="warp"), ValueError, "engine: 'warp' is not an engine"),
    (lambda: agents.run(ELLIPSE, plots=True), ValueError, "plots: "),
    (lambda: agents.run(ELLIPSE, out="/proc/no-folder-here"), ValueError, "out: /proc/no-folder-here: cannot make"),
    (lambda: agents.run(42), TypeError, "scenario: expected a shipped name"),
    (lambda: agents.run(ELLIPSE, set=["control.step=1"]), TypeError, "set: expected a mapping"),
    (lambda: agents.run(ELLIPSE, set={1: 2}), TypeError, "set: keys are dotted strings"),
    (lambda: agents.run(ELLIPSE, set={"a=b": 2}), ValueError, "set: 'a=b' is not a dotted key"),
    (lambda: agents.run(ELLIPSE, set={"control.step": object()}), ScenarioError, "--set control.step: cannot write"),
    (lambda: agents.sweep(ELLIPSE, {}), TypeError, "vary: expected a non-empty mapping"),
    (lambda: agents.sweep(ELLIPSE, {"seed": 3}), TypeError, r"vary\['seed'\]: expected a list"),
    (lambda: agents.sweep(ELLIPSE, {"seed": []}), ValueError, r"vary\['seed'\]: expected a non-empty list"),
    (lambda: agents.sweep(ELLIPSE, {"seed": [0]}, jobs=0), ValueError, "jobs: expected a whole number >= 1"),
    (lambda: agents.sweep(ELLIPSE, {"seed": [0]}, set={"control.step": -1}), ScenarioError, "control.step"),
])
def test_bad_arguments_name_themselves(call, error, match):
    with pytest.raises(error, match=match):
        call()


@pytest.mark.slow
def test_sweep_rows_are_the_runs_of_each_combination(tmp_path):
    base = {"control.steps": 200}
    graphs = ["cycle", "path"]
    rows = agents.sweep(ELLIPSE, {"network.graph": graphs, "seed": [0]}, set=base, out=tmp_path / "sweep")
    tables = _shipped_tables(ELLIPSE)
    tables["network"] = {"rounds_per_step": 2}
    temporary = agents.sweep(tables, {"network.graph": graphs}, set={**base, "constraint.center": None})
    with open(tmp_path / "sweep" / "sweep.csv", newline="") as fh:
        assert rows == list(csv.DictReader(fh))
    assert [r["network.graph"] for r in rows] == graphs and all(r["seed"] == "0" for r in rows)
    for row, extra in [(r, {}) for r in rows] + [(r, {"network.rounds_per_step": 2}) for r in temporary]:
        one = agents.run(ELLIPSE, engine="vectorized", set={**base, **extra, "network.graph": row["network.graph"]})
        s = one.summary
        assert (row["status"], row["n"], row["steps"]) == (s["status"], str(s["n"]), str(s["steps"]))
        assert row["steps_to_1e-6"] == str(s["steps_to_1e-6"])
        assert row["baseline_steps_to_1e-6"] == str(s["baseline"]["steps_to_1e-6"])
        assert row["rho"] == repr(s["network"]["rho"])
        assert row["final_optimality_error"] == repr(s["final"]["optimality_error"])
        assert row["final_consensus_error"] == repr(s["final"]["consensus_error"])
    assert all(r["run"].startswith(str(tmp_path / "sweep")) for r in rows)
    assert [r["run"] for r in temporary] == ["", ""] and temporary[0]["steps_to_1e-6"] != rows[0]["steps_to_1e-6"]


HEAVY = ("zenoh", "scipy", "matplotlib", "networkx")


def _imported_after(code):
    probe = f"import sys; {code}; print(','.join(m for m in {HEAVY + ('numpy',)!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().split(",") if out.stdout.strip() else []


def test_import_agents_and_its_api_names_stay_light():
    assert _imported_after("import agents") == []
    assert _imported_after("import agents; agents.run; agents.sweep; callable(agents.sweep) or exit(1)") == []
    assert not set(_imported_after("import agents; agents.Run")) & set(HEAVY)
