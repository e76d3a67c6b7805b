"""Small command-line fixes: one-line flag errors, ``swarm list``'s default, "did you mean",
the monitor's progress line and ``--set``, the results reference's ``n_alive`` column, CI's required tests."""

import io
import os
import re
import time
from pathlib import Path

import pytest

from agents.cli import build_parser, main
from agents.engines.progress import ProgressBar, follow_progress
from agents.results.summary import TIMESERIES_HEADER
from scenarios import DEFAULT_SCENARIO, ScenarioError, list_shipped, validate
from swarm_util import require

README = Path(__file__).resolve().parents[1] / "docs" / "results.md"   # the results reference
SMALL = {"name": "x", "dim": 2, "target": {"position": [0.0, 0.0]},
         "sensors": {"positions": [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]}}


@pytest.mark.parametrize("argv, line", [
    (["sweep", "fig4b-ellipse-2d-n3", "--vary", "seed=1", "--bogus"], "unrecognized arguments: --bogus"),
    (["run", "--no-such-flag", "r"], "unrecognized arguments: --no-such-flag"),
    (["sweep"], "sweep: the following arguments are required: scenario"),
    (["monitor", "x", "--run-id", "r"], "monitor: the following arguments are required: --connect"),
])
def test_a_flag_error_says_swarm_once(argv, line, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err == f"swarm: error: {line}\n"


def test_the_monitor_takes_set_and_quiet_and_the_sweep_no_plots():
    args = build_parser().parse_args(["monitor", "s", "--run-id", "r", "--connect", "tcp/127.0.0.1:1",
                                      "--set", "control.steps=5", "--set", "seed=2", "--quiet"])
    assert args.overrides == ["control.steps=5", "seed=2"] and args.quiet
    assert build_parser().parse_args(["sweep", "s", "--vary", "seed=1", "--no-plots"]).no_plots


def test_list_marks_the_default_scenario(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == [name for name, _ in list_shipped()]
    marked = [line.split()[0] for line in lines if "(default" in line]
    assert marked == [DEFAULT_SCENARIO] == ["swarm-uav-ugv-ring-3d"]


@pytest.mark.parametrize("tables, line", [
    ({"contorl": {"step": 0.1}}, "contorl: unknown key (did you mean 'control'?)"),
    ({"control": {"stpe": 0.1}}, "control.stpe: unknown key (did you mean 'control.step'?)"),
    ({"network": {"raduis": 0.3}}, "network.raduis: unknown key (did you mean 'network.radius'?)"),
])
def test_an_unknown_key_gets_the_closest_known_one(tables, line):
    with pytest.raises(ScenarioError) as info:
        validate({**SMALL, **tables})
    assert info.value.lines == (line,)


def test_an_unknown_key_far_from_any_lists_the_tables_keys():
    with pytest.raises(ScenarioError) as info:
        validate({**SMALL, "control": {"zzzz": 1}})
    assert info.value.lines == ("control.zzzz: unknown key (expected one of: k_I, k_E, step, steps, "
                                "integrator, tolerance, safety_distance)",)


def test_the_results_table_lists_every_timeseries_column():
    row = next(line for line in README.read_text().splitlines() if line.startswith("| `timeseries.csv` |"))
    assert ", ".join(TIMESERIES_HEADER) in row  # the columns of every run, in their order
    assert re.search(r"then `n_alive` \(the sensors in the run", row)


def test_the_monitors_progress_reaches_a_bar_on_its_own_session():
    # swarm monitor subscribes to the progress its own session publishes (the launcher's way).
    import zenoh

    from agents.transport import wire
    from agents.transport.zconfig import client_config, open_router

    router, endpoint = open_router()
    session = zenoh.open(client_config(endpoint))
    keys = wire.Keys("progress-test")
    stream = io.StringIO()
    bar = ProgressBar(10, enabled=True, stream=stream)
    sub = follow_progress(session, keys, bar)
    try:
        time.sleep(0.3)
        session.put(keys.progress, wire.encode(wire.PROGRESS, keys.run, wire.MONITOR, -1, 4, 6))
        time.sleep(0.3)
        session.put(keys.progress, wire.encode(wire.PROGRESS, keys.run, wire.MONITOR, 10, -1, 0))
        deadline = time.monotonic() + 10
        while "10/10 steps" not in stream.getvalue() and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        sub.undeclare()
        session.close()
        router.close()
    text = stream.getvalue()
    assert "starting 6 agents: 4 ready" in text and "[" + "#" * 30 + "] 10/10 steps" in text


def test_ci_fails_a_test_whose_requirement_is_missing(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no Chromium"):
        require(False, "no Chromium")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="no Chromium; CI=true"):
        require(False, "no Chromium")
    require(True, "never said")
    assert os.environ["CI"] == "true"
