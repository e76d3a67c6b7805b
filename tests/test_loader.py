"""The scenario loader: every malformed file is refused with one line that names the key."""

import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

from scenarios import ScenarioError, dump_toml, list_shipped, load_scenario, validate
from scenarios.loader import apply_override, find_scenario, parse_value

BAD_DIR = Path(__file__).parent / "bad_scenarios"
BAD_FILES = sorted(BAD_DIR.glob("*.toml"))


def bad_case(path):
    """Return (expected key, extra CLI args) from the comment lines of a bad scenario file."""
    lines = path.read_bytes().split(b"\n")
    first = lines[0].decode("ascii")
    if not first.startswith("# key: "):
        raise ValueError(f"{path.name}: line 1 must be '# key: <the key the error names>'")
    args = []
    if lines[1].startswith(b"# args: "):
        args = shlex.split(lines[1].decode("ascii")[len("# args: "):])
    return first[len("# key: "):], args


def _overrides(args):
    return [value for flag, value in zip(args[::2], args[1::2]) if flag == "--set"]


def test_there_are_at_least_20_bad_scenarios():
    assert len(BAD_FILES) >= 20


@pytest.mark.parametrize("path", BAD_FILES, ids=lambda p: p.stem)
def test_loader_refuses_bad_scenario_naming_the_key(path):
    key, args = bad_case(path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path), _overrides(args))
    message = str(info.value)
    assert key in message
    assert "\n" not in message


@pytest.mark.parametrize("name", [n for n, _ in list_shipped()])
def test_dumped_scenario_loads_back_to_the_same_resolved_scenario(name, tmp_path):
    sc = load_scenario(name)
    path = tmp_path / "scenario.toml"
    path.write_text(dump_toml(sc.resolved))
    again = load_scenario(str(path))
    assert again.resolved == sc.resolved
    np.testing.assert_array_equal(again.positions, sc.positions)


def test_defaults_are_filled_in():
    sc = load_scenario("fig4b-ellipse-2d-n3")
    assert sc.resolved["seed"] == 0
    assert sc["sensors"]["sigmas"] == (1.0, 1.0, 1.0)
    assert sc["control"]["integrator"] == "euler"
    assert sc["control"]["tolerance"] == 0.0
    assert sc.all_to_all and "network" not in sc.resolved


def test_set_overrides_one_key_and_can_add_a_network():
    sc = load_scenario("fig4b-ellipse-2d-n3", ["control.step=0.05", 'network.graph="cycle"',
                                                "network.rounds_per_step=3"])
    assert sc["control"]["step"] == 0.05
    assert not sc.all_to_all
    assert sc["network"]["rounds_per_step"] == 3
    assert sc["network"]["weights"] == "metropolis"
    assert sorted(sc.graph().edges) == [(0, 1), (0, 2), (1, 2)]


def test_set_accepts_a_bare_word_as_a_string():
    assert parse_value("cycle") == "cycle"
    assert parse_value("[1, 2.5]") == [1, 2.5]
    assert parse_value("true") is True
    raw = {"control": {}}
    apply_override(raw, "control.integrator = rk4")
    assert raw == {"control": {"integrator": "rk4"}}


def test_an_empty_description_survives_a_round_trip(tmp_path):
    raw = tomllib.loads(find_scenario("fig4a-ellipse-2d-n2")[0])
    raw.pop("description")
    sc = validate(raw)
    assert sc.resolved["description"] == ""
    path = tmp_path / "s.toml"
    path.write_text(dump_toml(sc.resolved))
    assert load_scenario(str(path)).resolved == sc.resolved


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="fig4a-ellipse-2d-n2"):
        load_scenario("no-such-scenario")


def test_dump_toml_writes_nested_tables_and_lists_of_tables():
    table = {"name": "x", "faults": {"loss": 0.1, "crashes": [{"agent": 1, "step": 5}],
                                     "stalls": []}, "a": {"b": {"c": "q\"\n"}}}
    assert tomllib.loads(dump_toml(table)) == table


def test_dump_toml_refuses_non_finite_numbers():
    with pytest.raises(ScenarioError, match="non-finite"):
        dump_toml({"x": float("nan")})
