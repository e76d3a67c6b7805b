"""Scenario errors in one pass: every independent mistake one line naming its key, no cascades."""

import pytest

from agents.cli import main
from agents.sweeps.worker import run_combination
from scenarios import ScenarioError, find_scenario, load_scenario, validate
from scenarios.fields import MAX_LINES

SEVEN_MISTAKES = """\
name = "seven"
dim = 2
seed = -1
colour = "red"

[target]
position = [0.0, 0.0]

[sensors]
positions = [[3.0, 0.0], [0.0, 3.0], [-3.0, 0.0]]
sigmas = [1.0, 0.0, 1.0]

[constraint]
kind = "ellipse"
semi_axes = [4.0, -1.0]

[control]
step = -0.1
steps = "many"

[network]
graph = "cycle"
timeout_s = 0
"""
SEVEN_KEYS = {"seed", "colour", "sensors.sigmas[1]", "constraint.semi_axes[1]", "control.step",
              "control.steps", "network.timeout_s"}


def _keys(message):
    return [line.split(":")[0] for line in message.split("\n")]


def _lines(path, *overrides):
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path), list(overrides))
    return str(info.value).split("\n")


def test_seven_independent_mistakes_give_seven_lines_naming_the_seven_keys(tmp_path):
    path = tmp_path / "seven.toml"
    path.write_text(SEVEN_MISTAKES)
    lines = _lines(path)
    assert len(lines) == 7, lines
    assert set(_keys("\n".join(lines))) == SEVEN_KEYS


def test_the_cli_prints_one_prefixed_line_per_error_and_exits_2(tmp_path, capsys):
    path = tmp_path / "seven.toml"
    path.write_text(SEVEN_MISTAKES)
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().split("\n")
    assert len(err) == 7
    assert all(line.startswith("swarm: error: ") for line in err)
    assert {line[len("swarm: error: "):].split(":")[0] for line in err} == SEVEN_KEYS
    assert not (tmp_path / "out").exists()


def _raw(**tables):
    raw = {"name": "x", "dim": 2, "target": {"position": [0.0, 0.0]},
           "sensors": {"positions": [[3.0, 0.0], [0.0, 3.0], [-3.0, 1.0]]}}
    raw.update(tables)
    return raw


def _errors(raw):
    with pytest.raises(ScenarioError) as info:
        validate(raw)
    return info.value.lines


@pytest.mark.parametrize("raw, key", [
    # every table is read in dim dimensions: a bad dim is the only error
    ({**_raw(), "dim": 4, "target": {"position": [0.0]}}, "dim"),
    # the graph failed: its parameters are not checked against it
    (_raw(network={"graph": "ring", "radius": 0.3}), "network.graph"),
    # the estimator failed: momentum is not checked against it
    (_raw(network={"estimator": "fast", "momentum": 0.5}), "network.estimator"),
    # the positions failed: no altitudes check, no graph, no fault agents out of range
    (_raw(sensors={"positions": [[3.0, 0.0], [0.0], [-3.0, 1.0]]}, constraint={"kind": "none"},
          network={"graph": "edges", "edges": [[0, 1], [1, 2]]},
          faults={"crashes": [{"agent": 2, "step": 1}]}), "sensors.positions[1]"),
    # the network failed: [faults] and [tracking], which read it, are not read
    (_raw(network={"graph": "cycle", "weights": "best"}, faults={"loss": 0.1},
          tracking={"motion": "static", "dt": 0.1, "steps": 3}), "network.weights"),
    # the tracking horizon needs dt: a bad dt is the only error of [tracking]
    (_raw(tracking={"motion": "static", "dt": -1.0, "duration": 1.0}), "tracking.dt"),
    # a required table missing: nothing that needs it is checked
    ({"name": "x", "dim": 2, "sensors": {"positions": [[3.0, 0.0], [0.0, 3.0]]},
      "tracking": {"motion": "static", "dt": 0.1, "steps": 3}}, "target"),
], ids=["dim", "graph", "estimator", "positions", "network", "dt", "missing-target"])
def test_a_failed_value_is_one_error_without_its_consequences(raw, key):
    lines = _errors(raw)
    assert len(lines) == 1, lines
    assert lines[0].split(":")[0] == key


def test_independent_mistakes_in_one_table_and_in_a_list_are_all_reported():
    lines = _errors(_raw(network={"graph": "edges", "edges": [[0, 1], [1], [1, "2"]], "rounds_per_step": 0,
                                  "p": 0.5}))
    assert _keys("\n".join(lines)) == ["network.rounds_per_step", "network.edges[1]", "network.edges[2]",
                                       "network.p"]
    lines = _errors(_raw(faults={"crashes": [{"agent": 9, "step": 1}, {"agent": 0, "step": 0, "when": 1}]},
                         network={"graph": "cycle"}))
    assert set(_keys("\n".join(lines))) == {"faults.crashes[0].agent", "faults.crashes[1].when",
                                            "faults.crashes[1].step"}


def test_the_list_is_cut_after_max_lines_with_the_count_of_the_rest():
    rows = [[1.0]] * (MAX_LINES + 5)
    with pytest.raises(ScenarioError) as info:
        validate(_raw(sensors={"positions": rows}))
    assert len(info.value.lines) == MAX_LINES + 5
    shown = str(info.value).split("\n")
    assert len(shown) == MAX_LINES + 1
    assert shown[:2] == ["sensors.positions[0]: expected 2 numbers, got 1",
                         "sensors.positions[1]: expected 2 numbers, got 1"]
    assert shown[-1] == "... and 5 more"


def test_one_error_reads_as_before_and_several_join_on_one_line():
    one = ScenarioError("control.step: expected a number > 0, got -1")
    assert str(one) == "control.step: expected a number > 0, got -1"
    assert isinstance(one, ValueError) and one.lines == (str(one),)
    two = ScenarioError(["a: one", "b: two"])
    assert str(two) == "a: one\nb: two"
    assert two.one_line() == "a: one; b: two"


def test_a_sweep_row_keeps_every_error_on_one_line(tmp_path):
    row = run_combination("fig4b-ellipse-2d-n3", ["control.step=-1", "control.steps=-2"], "reference",
                          str(tmp_path / "run"))
    assert row["status"] == "invalid"
    assert row["reason"] == ("control.step: expected a number > 0.0, got -1; "
                             "control.steps: expected an integer >= 0, got -2")


def test_a_folder_given_as_scenario_is_one_clear_line(tmp_path):
    with pytest.raises(ScenarioError) as info:
        find_scenario(str(tmp_path))
    assert str(info.value) == (f"scenario: {str(tmp_path)!r} is a folder; give a scenario file (.toml) "
                               "or a shipped name (swarm list)")
