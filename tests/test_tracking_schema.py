"""The [tracking] table: defaults, resolution, and errors that name the key (also from the CLI)."""

import subprocess
import tomllib

import numpy as np
import pytest

from scenarios import ScenarioError, dump_toml, load_scenario, validate
from scenarios.tracking_schema import tracking_spec
from swarm_util import swarm_script

#: The installed ``swarm`` command of this interpreter's environment.


def _raw(**tracking):
    text = load_scenario("paper-tracking")
    raw = tomllib.loads(dump_toml(text.resolved))
    raw["tracking"].update(tracking)
    return raw


def test_shipped_paper_scenario_resolves():
    sc = load_scenario("paper-tracking")
    t = sc["tracking"]
    assert t["motion"] == "paper" and t["steps"] == 400 and t["duration"] == 40.0
    spec = tracking_spec(sc)
    np.testing.assert_array_equal(spec.initial_estimate, [-4.0, 5.0, 3.0])
    np.testing.assert_array_equal(spec.initial_covariance, 25.0 * np.eye(3))
    np.testing.assert_array_equal(spec.motion.position(0.0), sc.target)
    assert sc["sensors"]["sigmas"] == (3.0, 3.0, 3.0)
    assert len(set(sc["sensors"]["altitudes"])) == 1


def test_defaults_and_steps_instead_of_duration():
    raw = _raw()
    raw["tracking"] = {"motion": "static", "dt": 0.5, "steps": 7}
    t = validate(raw)["tracking"]
    assert t == {"motion": "static", "dt": 0.5, "duration": 3.5, "steps": 7,
                 "initial_estimate": (0.0, 0.0, 0.0), "initial_covariance": 1.0,
                 "process_noise": 1.0, "gradient_steps_per_update": 1, "compare_stationary": False,
                 "fusion": "central", "process_model": "random_walk"}


def test_resolved_tracking_round_trips_through_toml():
    raw = _raw(motion="linear", velocity=[1.0, 0.0, 0.5],
               initial_covariance=[[4.0, 1.0, 0.0], [1.0, 4.0, 0.0], [0.0, 0.0, 2.0]])
    sc = validate(raw)
    again = validate(tomllib.loads(dump_toml(sc.resolved)))
    assert again["tracking"] == sc["tracking"]
    assert tracking_spec(again).initial_covariance[0, 1] == 1.0


def test_no_tracking_table_means_no_spec():
    assert tracking_spec(load_scenario("fig5a-altitude-3d-n3")) is None


BAD = [
    ({"dt": -0.1}, "tracking.dt: expected a number > 0"),
    ({"dt": 0}, "tracking.dt: expected a number > 0"),
    ({"initial_covariance": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
     "tracking.initial_covariance: not positive definite"),
    ({"initial_covariance": [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
     "tracking.initial_covariance: expected a symmetric matrix"),
    ({"initial_covariance": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]}, "tracking.initial_covariance: expected a number or 3 rows"),
    ({"initial_covariance": 0.0}, "tracking.initial_covariance: expected a number > 0"),
    ({"motion": "zigzag"}, "tracking.motion: expected one of 'static', 'paper', 'linear', 'circular'"),
    ({"initial_estimate": [1.0, 2.0]}, "tracking.initial_estimate: expected 3 numbers, got 2"),
    ({"initial_estimate": [-8.0, -6.0, 10.0]}, "tracking.initial_estimate: it is at sensor 0"),
    ({"process_noise": -1.0}, "tracking.process_noise: expected a number >= 0"),
    ({"gradient_steps_per_update": 0}, "tracking.gradient_steps_per_update: expected an integer >= 1"),
    ({"duration": 12.55}, "tracking.duration: 12.55 is not steps x dt"),
    ({"steps": 10}, "tracking.duration: 40 is not steps x dt = 10 x 0.1"),
    ({"velocity": [1.0, 0.0, 0.0]}, "tracking.velocity: only allowed with motion = 'linear'"),
    ({"motion": "linear"}, "tracking.velocity: required key is missing"),
    ({"motion": "circular", "center": [0.0, 0.0, 5.0], "omega": 1.0}, "tracking.center: the circle"),
    ({"speed": 1.0}, "tracking.speed: unknown key"),
    ({"compare_stationary": "yes"}, "tracking.compare_stationary: expected true or false"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[m.split(":")[0] + str(k) for k, (_, m) in enumerate(BAD)])
def test_bad_tracking_values_name_the_key(change, message):
    with pytest.raises(ScenarioError) as err:
        validate(_raw(**change))
    assert str(err.value).startswith(message), str(err.value)


def test_paper_path_in_2d_is_an_error():
    raw = tomllib.loads(dump_toml(load_scenario("fig4b-ellipse-2d-n3").resolved))
    raw["tracking"] = {"motion": "paper", "dt": 0.1, "steps": 10}
    with pytest.raises(ScenarioError, match=r"^tracking.motion: 'paper' .* needs dim = 3, got dim = 2"):
        validate(raw)


def test_missing_horizon_and_unsupported_combinations():
    raw = _raw()
    del raw["tracking"]["duration"], raw["tracking"]["steps"]
    with pytest.raises(ScenarioError, match=r"^tracking.duration: required key is missing"):
        validate(raw)
    raw = _raw()
    raw["network"] = {"graph": "cycle", "estimator": "flow"}
    with pytest.raises(ScenarioError, match=r"^network.estimator: a tracking run supports 'dac' only"):
        validate(raw)


CLI_BAD = [
    ("dt = 0.1", "dt = -0.1", "tracking.dt"),
    ("initial_covariance = 25.0", "initial_covariance = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
     "tracking.initial_covariance"),
    ('motion = "paper"', 'motion = "zigzag"', "tracking.motion"),
    ("initial_estimate = [-4.0, 5.0, 3.0]", "initial_estimate = [-4.0, 5.0]", "tracking.initial_estimate"),
    ("dim = 3", "dim = 2", None),
]


@pytest.mark.parametrize("old, new, key", CLI_BAD, ids=["dt", "covariance", "motion", "estimate", "paper-2d"])
def test_cli_exits_2_with_one_line_naming_the_key(tmp_path, capsys, old, new, key):
    """The command line's ``main`` refuses every bad file in this interpreter; the first also
    goes through the real ``swarm`` script (a subprocess)."""
    from agents.cli import main
    from scenarios.loader import find_scenario

    text, _ = find_scenario("paper-tracking")
    assert old in text
    text = text.replace(old, new)
    if key is None:  # a 2D paper path: make the rest of the file 2D so only the path is wrong
        text = (text.replace("[[-8.0, -6.0, 10.0], [-6.0, -8.0, 10.0], [-9.0, -9.0, 10.0]]",
                             "[[-8.0, -6.0], [-6.0, -8.0], [-9.0, -9.0]]")
                .replace("position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0]")
                .replace('kind = "altitude"', 'kind = "none"')
                .replace("altitudes = [10.0, 10.0, 10.0]\n", "")
                .replace("initial_estimate = [-4.0, 5.0, 3.0]", "initial_estimate = [-4.0, 5.0]"))
        key = "tracking.motion: 'paper'"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    argv = ["run", str(path), "--engine", "reference", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"swarm: error: {key}"), lines
    assert not (tmp_path / "o").exists()
    if (old, new) == CLI_BAD[0][:2]:
        proc = subprocess.run([swarm_script(), *argv], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip().splitlines() == lines and "Traceback" not in proc.stderr
        assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- tracking.fusion

def test_shipped_consensus_scenario_and_the_fusion_key():
    sc = load_scenario("consensus-tracking-cycle8")
    assert sc["tracking"]["fusion"] == "consensus" and tracking_spec(sc).fusion == "consensus"
    assert sc.n == 8 and sc["network"]["graph"] == "cycle"
    assert tracking_spec(load_scenario("paper-tracking")).fusion == "central"
    flow = load_scenario("consensus-tracking-cycle8", ["network.estimator=flow"])
    assert flow["network"]["estimator"] == "flow"


FUSION_BAD = [
    ({"fusion": "gossip"}, None, "tracking.fusion: expected one of 'central', 'consensus', got 'gossip'"),
    ({"fusion": "consensus"}, None, "tracking.fusion: 'consensus' needs a [network]"),
    ({}, {"faults": {"crashes": [{"agent": 1, "step": 10}]}, "network": {"graph": "path", "estimator": "flow"}},
     "network.estimator: a tracking run supports 'dac' only with tracking.fusion = 'central', got 'flow'"),
    ({}, {"faults": {"crashes": [{"agent": 1, "step": 10}]}, "network": {"graph": "path"}},
     "tracking: a tracking run with [faults] needs tracking.fusion = 'consensus'"),
    ({"fusion": "consensus"}, {"faults": {"loss": 0.1}, "network": {"graph": "cycle", "estimator": "dac"}},
     "network.estimator: a consensus-tracking run with [faults] needs 'flow'"),
    ({"fusion": "consensus"}, {"faults": {"crashes": [{"agent": 1, "step": 401}]},
                               "network": {"graph": "cycle", "estimator": "flow"}},
     "faults.crashes[0].step: expected an integer <= 400"),
]


@pytest.mark.parametrize("change, tables, message", FUSION_BAD, ids=[f"fusion{k}" for k in range(len(FUSION_BAD))])
def test_fusion_combinations_that_are_refused(change, tables, message):
    raw = _raw(**change)
    raw.update(tables or {})
    with pytest.raises(ScenarioError) as err:
        validate(raw)
    assert str(err.value).startswith(message), str(err.value)


def test_consensus_fusion_with_flow_takes_faults_bounded_by_the_tracking_steps():
    raw = _raw(fusion="consensus", steps=400, duration=40.0, gradient_steps_per_update=2)
    raw["control"]["steps"] = 100  # not used by a tracking run: it does not bound the faults
    raw["network"] = {"graph": "cycle", "estimator": "flow"}
    raw["faults"] = {"crashes": [{"agent": 1, "step": 700}], "loss": 0.05}
    sc = validate(raw)
    assert sc["faults"]["crashes"] == [{"agent": 1, "step": 700, "mode": "kill"}]
    again = validate(tomllib.loads(dump_toml(sc.resolved)))
    assert again["faults"] == sc["faults"] and again["tracking"] == sc["tracking"]
