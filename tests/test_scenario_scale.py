"""Generated swarms ([sensors] n, box, on_constraint), sigmas as one number, and [output] every."""

import tomllib

import numpy as np
import pytest

from consensus.estimators.dac import run_distributed as reference_dac
from consensus.vectorized import run_distributed
from scenarios import sensors_schema
from scenarios.fields import ScenarioError
from scenarios.loader import dump_toml
from scenarios.output import STORED_BUDGET, default_every, output_every
from scenarios.schema import validate

BOX = [[-10.0, 10.0], [-5.0, 5.0], [1.0, 4.0]]


def _raw(sensors, *, dim=3, constraint=None, extra=None, seed=7):
    raw = {"name": "gen", "dim": dim, "seed": seed, "target": {"position": [0.5] * dim},
           "sensors": sensors, "control": {"steps": 100}}
    if constraint:
        raw["constraint"] = constraint
    raw.update(extra or {})
    return raw


def _stream(seed):
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2 ** 32,)))


def test_a_generated_swarm_is_uniform_in_the_box_from_its_own_stream():
    sc = validate(_raw({"n": 50, "box": BOX}))
    box = np.array(BOX)
    expected = box[:, 0] + (box[:, 1] - box[:, 0]) * _stream(7).random((50, 3))
    assert np.array_equal(sc.positions, expected)
    assert sc.n == 50 and sc["sensors"]["sigmas"] == (1.0,) * 50
    assert not np.array_equal(validate(_raw({"n": 50, "box": BOX}, seed=8)).positions, expected)
    noise = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(0,))).random((50, 3))
    assert not np.allclose(_stream(7).random((50, 3)), noise)


def test_the_resolved_scenario_holds_the_drawn_positions_and_reloads_the_same():
    sc = validate(_raw({"n": 20, "box": BOX, "sigmas": 2.0}, constraint={"kind": "altitude"}))
    sensors = sc["sensors"]
    assert set(sensors) == {"positions", "sigmas", "altitudes"}
    assert sensors["sigmas"] == (2.0,) * 20
    assert sensors["altitudes"] == tuple(row[2] for row in sensors["positions"])
    again = validate(tomllib.loads(dump_toml(sc.resolved)))
    assert again.resolved == sc.resolved


def test_on_constraint_puts_the_sensors_on_the_ellipse_at_random_angles():
    con = {"kind": "ellipse", "center": [1.0, -2.0], "semi_axes": [4.0, 3.0]}
    sc = validate(_raw({"n": 30, "on_constraint": True}, dim=2, constraint=con))
    e = sc.positions - np.array([1.0, -2.0])
    np.testing.assert_allclose((e[:, 0] / 4.0) ** 2 + (e[:, 1] / 3.0) ** 2, 1.0, rtol=0, atol=1e-14)
    angles = 2.0 * np.pi * _stream(7).random(30)
    np.testing.assert_allclose(np.arctan2(e[:, 1] / 3.0, e[:, 0] / 4.0) % (2 * np.pi), angles, atol=1e-12)
    assert sc.potential().value(sc.positions) < 1e-25


def test_a_sensor_drawn_near_the_target_is_drawn_again(monkeypatch):
    monkeypatch.setattr(sensors_schema, "NEAR", 0.2)     # near = 0.2 x box diagonal = 0.57
    first = np.array([-1.0, -1.0]) + 2.0 * _stream(3).random((40, 2))
    near = np.linalg.norm(first - 0.5, axis=1) < 0.2 * np.sqrt(8.0)
    assert near.any()
    s = validate(_raw({"n": 40, "box": [[-1.0, 1.0], [-1.0, 1.0]]}, dim=2, seed=3)).positions
    assert np.array_equal(s[~near], first[~near])
    assert np.all(np.linalg.norm(s - 0.5, axis=1) >= 0.2 * np.sqrt(8.0))


def test_a_box_that_only_holds_points_near_the_target_is_an_error(monkeypatch):
    monkeypatch.setattr(sensors_schema, "NEAR", 10.0)
    with pytest.raises(ScenarioError, match=r"^sensors\.box: cannot draw positions away from the target"):
        validate(_raw({"n": 4, "box": [[0.4, 0.6], [0.4, 0.6]]}, dim=2))


@pytest.mark.parametrize("sensors, constraint, message", [
    ({"n": 5, "box": BOX, "positions": [[1.0, 1.0, 1.0]] * 5}, None, r"^sensors\.n: give sensors\.positions or"),
    ({"sigmas": [1.0]}, None, r"^sensors\.positions: required key is missing"),
    ({"box": BOX, "positions": [[1.0, 2.0, 3.0]] * 3}, None, r"^sensors\.box: only with sensors\.n"),
    ({"n": 5}, None, r"^sensors\.box: required with sensors\.n"),
    ({"n": 5, "box": BOX[:2]}, None, r"^sensors\.box: expected 3 pairs"),
    ({"n": 5, "box": [[0.0, 1.0], [2.0, 2.0], [0.0, 1.0]]}, None, r"^sensors\.box\[1\]: expected lo < hi"),
    ({"n": 5, "box": [[0.0, 1.0], [0.0, "a"], [0.0, 1.0]]}, None, r"^sensors\.box\[1\]: expected a pair"),
    ({"n": 2, "box": BOX}, None, r"^sensors\.n: expected an integer >= 3"),
    ({"n": 10 ** 7, "box": BOX}, None, r"^sensors\.n: expected an integer <= 1000000"),
    ({"n": 5, "box": BOX, "on_constraint": True}, None, r"^sensors\.on_constraint: only with constraint\.kind"),
    ({"n": 5, "box": BOX, "sigmas": 0.0}, None, r"^sensors\.sigmas: expected a number > 0"),
    ({"n": 5, "box": BOX, "count": 3}, None, r"^sensors\.count: unknown key"),
])
def test_bad_generated_swarms_name_the_key(sensors, constraint, message):
    with pytest.raises(ScenarioError, match=message):
        validate(_raw(sensors, constraint=constraint))


def test_on_constraint_with_a_box_is_an_error():
    con = {"kind": "ellipse", "semi_axes": [4.0, 3.0]}
    with pytest.raises(ScenarioError, match=r"^sensors\.box: not used with sensors\.on_constraint"):
        validate(_raw({"n": 5, "on_constraint": True, "box": BOX[:2]}, dim=2, constraint=con))


def test_one_sigma_for_all_also_works_with_written_positions():
    sc = validate(_raw({"positions": [[1.0, 2.0, 3.0], [-1.0, 0.0, 2.0], [3.0, -2.0, 1.0]], "sigmas": 0.5}))
    np.testing.assert_array_equal(sc.c, [2.0, 2.0, 2.0])


def test_output_every_is_given_or_chosen_by_size():
    assert output_every(validate(_raw({"n": 10, "box": BOX}, extra={"output": {"every": 4}}))) == 4
    assert output_every(validate(_raw({"n": 10, "box": BOX}))) == 1
    assert validate(_raw({"n": 10, "box": BOX}, extra={"output": {}}))["output"] == {"every": 1}
    assert default_every(STORED_BUDGET, 1) == 1 and default_every(STORED_BUDGET + 1, 1) == 2
    assert default_every(100_000, 1000) * STORED_BUDGET >= 100_000 * 1000
    for bad, message in (({"every": 0}, r"^output\.every: expected an integer >= 1"),
                         ({"every": 1.5}, r"^output\.every: expected an integer"),
                         ({"each": 2}, r"^output\.each: unknown key")):
        with pytest.raises(ScenarioError, match=message):
            validate(_raw({"n": 10, "box": BOX}, extra={"output": bad}))


def test_a_generated_swarm_runs_the_same_on_both_engines():
    sc = validate(_raw({"n": 60, "box": BOX}, constraint={"kind": "altitude"},
                       extra={"network": {"graph": "random_geometric", "radius": 0.3}}))
    law, graph = sc.law(), sc.graph()
    theirs = reference_dac(law, sc.positions, graph, 5, rounds_per_step=2)
    ours = run_distributed(law, sc.positions, graph, 5, rounds_per_step=2)
    assert np.array_equal(ours.positions, theirs.positions) and np.array_equal(ours.G_hat, theirs.G_hat)
