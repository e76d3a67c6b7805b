"""Sweeps that answer "how many rounds?": ``--unset``, ``none`` in ``--vary``, ``--drop-foreign``,
the rows refused before any run, ``steps_ratio`` and its plots, the exit code of a sweep that failed."""

import csv
import json

import numpy as np
import pytest

from agents.cli import main
from agents.sweeps.grid import combinations, parse_vary
from scenarios import ScenarioError
from scenarios.foreign import drop_foreign, foreign_keys
from scenarios.loader import check_unset, load_scenario, remove_key

#: A small generated swarm over a random geometric graph (seed 0: connected at the
#: default radius 0.5 of consensus.network.graphs as well as at 0.8, for n = 4 and 6).
RGG = """name = "rgg-small"
dim = 2
seed = 0
[target]
position = [0.0, 0.0]
[sensors]
n = 6
box = [[-5.0, 5.0], [-5.0, 5.0]]
[control]
steps = 200
[network]
graph = "random_geometric"
radius = 0.8
"""
GRAPHS = ["--vary", "network.graph=cycle,random_geometric,grid", "--vary", "sensors.n=4,6"]


@pytest.fixture
def rgg(tmp_path):
    path = tmp_path / "rgg.toml"
    path.write_text(RGG)
    return str(path)


def _rows(folder):
    with open(folder / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _first_below(values, level=1e-6):
    """The first step whose value is below ``level`` (None if none), read off a column."""
    below = np.flatnonzero(np.asarray(values) < level)
    return int(below[0]) if below.size else None


def test_none_removes_the_key_for_its_row_only():
    combos = combinations(parse_vary(["network.radius=0.3,none", "seed=1,2"]))
    assert [c.overrides() for c in combos] == [["network.radius=0.3", "seed=1"], ["network.radius=0.3", "seed=2"],
                                               ["seed=1"], ["seed=2"]]
    assert [c.unset() for c in combos] == [[], [], ["network.radius"], ["network.radius"]]
    assert combos[2].label() == "network.radius=none, seed=1"


def test_foreign_keys_are_the_parameters_of_another_choice():
    # network_schema.GRAPH_PARAMS_OF: a cycle reads no parameter, a grid rows and cols.
    raw = {"network": {"graph": "cycle", "radius": 0.3, "rows": 2, "weights": "metropolis"}}
    assert [k for k, _ in foreign_keys(raw)] == ["network.radius", "network.rows"]
    assert foreign_keys({"network": {"graph": "grid", "rows": 2}}) == []
    assert [k for k, _ in foreign_keys({"tracking": {"motion": "linear", "omega": 1.0}})] == ["tracking.omega"]
    assert drop_foreign(raw) == ["network.radius", "network.rows"]
    assert raw == {"network": {"graph": "cycle", "weights": "metropolis"}}


def test_unset_needs_a_key_the_scenario_has(rgg):
    raw = {"control": {"step": 0.1}, "name": "x"}
    check_unset(raw, ["control.step", "name"])
    with pytest.raises(ScenarioError) as info:
        check_unset(raw, ["control.stpe", "contorl.step", "name"], ["name=y"])
    assert info.value.lines == ("--unset control.stpe: the scenario has no such key (did you mean 'control.step'?)",
                                "--unset contorl.step: the scenario has no such key",
                                "--unset name: --set also sets it; give one of the two")
    remove_key(raw, "control.step")
    remove_key(raw, "network.radius")  # absent: nothing to do (a row's none, the API's set=None)
    assert raw == {"control": {}, "name": "x"}
    # The default radius of a random geometric graph is 0.5 (consensus.network.graphs).
    assert load_scenario(rgg, [], ["network.radius"]).graph_edges() == \
        load_scenario(rgg, ["network.radius=0.5"]).graph_edges()


def test_run_unset_refusals_are_one_line_exit_2(rgg, tmp_path, capsys):
    assert main(["run", rgg, "--unset", "network.raduis", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == ("swarm: error: --unset network.raduis: the scenario has no such key "
                   "(did you mean 'network.radius'?)\n")
    assert not (tmp_path / "o").exists()


def test_rows_with_keys_of_another_choice_are_refused_together_before_any_run(rgg, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", rgg, *GRAPHS, "--out", str(out), "--quiet"]) == 2
    lines = capsys.readouterr().err.splitlines()
    # rows 0, 1 (cycle) and 4, 5 (grid) hold network.radius; rows 2, 3 (random_geometric) read it
    assert [line.split(", in row ")[1].split(" ")[0] for line in lines] == ["0", "1", "4", "5"]
    assert all(line.startswith("swarm: error: network.radius: not a parameter of network.graph = ")
               and "--drop-foreign" in line for line in lines)
    assert not out.exists()


@pytest.mark.slow
def test_unset_gives_every_row_and_steps_ratio_is_read_off_the_timeseries(rgg, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", rgg, *GRAPHS, "--unset", "network.radius", "--out", str(out), "--quiet",
                 "--jobs", "2"]) == 0
    rows = _rows(out)
    assert [(r["network.graph"], r["sensors.n"], r["status"]) for r in rows] == [
        (g, n, "completed") for g in ("cycle", "random_geometric", "grid") for n in ("4", "6")]
    for row in rows:
        with open(f"{row['run']}/timeseries.csv", newline="") as fh:
            series = list(csv.DictReader(fh))
        swarm = _first_below([float(r["optimality_error"]) for r in series])
        base = _first_below([float(r["baseline_optimality_error"]) for r in series])
        assert float(row["steps_ratio"]) == pytest.approx(swarm / base, rel=1e-12)
    assert json.loads((out / "sweep.json").read_text())["unset"] == ["network.radius"]
    for name in ("steps_vs_rho", "steps_ratio_vs_network.graph", "steps_ratio_vs_sensors.n"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_drop_foreign_none_and_no_plots(rgg, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", rgg, "--vary", "network.graph=cycle,random_geometric", "--vary",
                 "network.radius=0.8,none", "--drop-foreign", "--no-plots", "--out", str(out), "--quiet"]) == 0
    rows = {(r["network.graph"], r["network.radius"]): r for r in _rows(out)}
    assert {r["status"] for r in rows.values()} == {"completed"}
    assert not list(out.glob("*.png"))
    # The cycle has no radius to drop differently: both of its rows are one run.
    assert rows["cycle", "0.8"]["steps_to_1e-6"] == rows["cycle", "none"]["steps_to_1e-6"]
    single = tmp_path / "single"
    assert main(["run", rgg, "--engine", "reference", "--no-plots", "--set", "network.radius=0.5",
                 "--out", str(single)]) == 0
    summary = json.loads((single / "summary.json").read_text())
    assert int(rows["random_geometric", "none"]["steps_to_1e-6"]) == summary["steps_to_1e-6"]


@pytest.mark.slow
def test_a_sweep_of_failed_rows_exits_1_naming_the_first_reason(rgg, tmp_path, capsys):
    assert main(["sweep", rgg, "--vary", "control.step=-1,-2", "--out", str(tmp_path / "s"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err == ("swarm sweep: 2 of 2 rows failed; the first: control.step=-1: invalid, "
                   "control.step: expected a number > 0.0, got -1\n")
