"""Every table of a scenario refuses a key it does not know, and every bound is where the
docs/scenarios.md puts it: a value just inside is accepted, one just outside refused naming the key."""

import copy
import tomllib

import pytest

from agents.engines.reference import run_reference
from consensus.tracking.motion import MOTIONS
from scenarios import ScenarioError, dump_toml, load_scenario, validate
from scenarios.schema import SECTIONS, TOP_KEYS


def _raw(name="swarm-ellipse-path-2d"):
    return tomllib.loads(dump_toml(load_scenario(name).resolved))


#: For each table, a scenario (raw TOML) that has it, and where the table sits in it.
def _tables():
    path = _raw()
    faults = {**_raw(), "faults": {"loss": 0.1, "crashes": [{"agent": 1, "step": 5}],
                                   "stalls": [{"agent": 2, "step": 5}]}}
    altitude = _raw("fig5a-altitude-3d-n3")
    plain = {**_raw("fig4b-ellipse-2d-n3"), "constraint": {"kind": "none"}}
    tables = {
        "": (path, ()),
        "target": (path, ("target",)),
        "sensors": (path, ("sensors",)),
        "constraint": (path, ("constraint",)),                     # kind = "ellipse"
        "constraint(none)": (plain, ("constraint",)),
        "constraint(altitude)": (altitude, ("constraint",)),
        "control": (path, ("control",)),
        "network": (path, ("network",)),
        "faults": (faults, ("faults",)),
        "faults.crashes[0]": (faults, ("faults", "crashes", 0)),
        "faults.stalls[0]": (faults, ("faults", "stalls", 0)),
        "output": ({**_raw(), "output": {"every": 2}}, ("output",)),
    }
    for motion in MOTIONS:
        raw = _raw("paper-tracking")
        extra = {"linear": {"velocity": [1.0, 0.0, 0.0]}, "circular": {"center": [1.0, 1.0, 0.0], "omega": 0.1}}
        raw["tracking"] = {"motion": motion, "dt": 0.1, "steps": 5, **extra.get(motion, {})}
        tables[f"tracking({motion})"] = (raw, ("tracking",))
    return tables


TABLES = _tables()


def _table(raw, where):
    for part in where:
        raw = raw[part]
    return raw


def test_every_table_of_the_schema_is_covered():
    names = {name.split("(")[0].split(".")[0] for name in TABLES} - {""}
    assert names == set(SECTIONS), set(SECTIONS) ^ names


@pytest.mark.parametrize("name", sorted(TABLES))
def test_each_table_accepts_its_own_keys_and_refuses_a_typo(name):
    raw, where = copy.deepcopy(TABLES[name])
    validate(raw)                                                     # the table as it stands is fine
    _table(raw, where)["typo_key"] = 1.0
    prefix = ".".join(str(p) for p in where).replace(".0", "[0]")
    key = f"{prefix}.typo_key" if prefix else "typo_key"
    with pytest.raises(ScenarioError) as err:
        validate(raw)
    message = str(err.value)
    assert message.startswith(f"{key}: unknown key"), message
    assert "\n" not in message


@pytest.mark.parametrize("kind, typo", [("ellipse", "centre"), ("ellipse", "semi_axis"), ("none", "center"),
                                        ("altitude", "center")])
def test_constraint_keys_of_another_kind_or_misspelt_are_refused(kind, typo):
    raw = _raw("fig5a-altitude-3d-n3") if kind == "altitude" else _raw("fig4b-ellipse-2d-n3")
    raw["constraint"]["kind"] = kind
    if kind == "none":
        raw["constraint"] = {"kind": "none"}
    raw["constraint"][typo] = [0.0, 0.0]
    with pytest.raises(ScenarioError, match=rf"^constraint\.{typo}: unknown key"):
        validate(raw)


def test_top_level_keys_are_the_documented_ones():
    assert set(TOP_KEYS) == {"name", "description", "dim", "seed"}


# (override, accepted?, the key the refusal names); the scenario is swarm-ellipse-path-2d
# (six sensors, 2D, a path graph, 500 steps).
BOUNDS = [
    ("control.step=0", False, "control.step"),
    ("control.step=1e-300", True, None),
    ("control.steps=0", True, None),
    ("control.steps=-1", False, "control.steps"),
    ("control.steps=10000000", True, None),
    ("control.steps=10000001", False, "control.steps"),
    ("control.k_I=0", False, "control.k_I"),
    ("control.k_E=0", False, "control.k_E"),
    ("control.tolerance=0", True, None),
    ("control.tolerance=-1e-9", False, "control.tolerance"),
    ("network.rounds_per_step=0", False, "network.rounds_per_step"),
    ("network.rounds_per_step=1", True, None),
    ("network.rounds_per_step=10000", True, None),
    ("network.rounds_per_step=10001", False, "network.rounds_per_step"),
    ("network.timeout_s=0", False, "network.timeout_s"),
    ("network.timeout_s=-1", False, "network.timeout_s"),
    ("network.timeout_s=0.001", True, None),
    ("sensors.sigmas=[0.0, 1.0, 1.0, 1.0, 1.0, 1.0]", False, "sensors.sigmas[0]"),
    ("sensors.sigmas=[1.0, 1.0, 1.0, 1.0, 1.0, -1.0]", False, "sensors.sigmas[5]"),
    ("sensors.sigmas=[1e-3, 1.0, 1.0, 1.0, 1.0, 1.0]", True, None),
    ("constraint.semi_axes=[4.0, 0.0]", False, "constraint.semi_axes[1]"),
    ("seed=-1", False, "seed"),
    ("seed=0", True, None),
    ("faults.loss=0.9", True, None),
    ("faults.loss=0.91", False, "faults.loss"),
    ("faults.loss=-0.1", False, "faults.loss"),
    ("faults.delay_s=1.0", True, None),
    ("faults.delay_s=1.01", False, "faults.delay_s"),
    ("faults.crashes=[{agent=0, step=0}]", False, "faults.crashes[0].step"),
    ("faults.crashes=[{agent=0, step=500}]", True, None),
    ("faults.crashes=[{agent=0, step=501}]", False, "faults.crashes[0].step"),
    ("faults.crashes=[{agent=6, step=1}]", False, "faults.crashes[0].agent"),
    ("faults.crashes=[{agent=-1, step=1}]", False, "faults.crashes[0].agent"),
]


@pytest.mark.parametrize("override, ok, key", BOUNDS, ids=[b[0] for b in BOUNDS])
def test_bounds_are_where_the_readme_puts_them(override, ok, key):
    if ok:
        load_scenario("swarm-ellipse-path-2d", [override])
        return
    with pytest.raises(ScenarioError) as err:
        load_scenario("swarm-ellipse-path-2d", [override])
    message = str(err.value)
    assert message.startswith(f"{key}: "), message
    assert "\n" not in message


def test_network_graph_parameters_at_their_bounds():
    for override, key in (("network.radius=0", "network.radius"), ("network.p=0", "network.p"),
                          ("network.p=1.01", "network.p"), ("network.k=1", "network.k")):
        graph = "random_geometric" if "radius" in override else "watts_strogatz"
        with pytest.raises(ScenarioError, match=rf"^{key}: "):
            load_scenario("swarm-ellipse-path-2d", [f"network.graph={graph}", override])
    load_scenario("swarm-ellipse-path-2d", ["network.graph=erdos_renyi", "network.p=1.0"])


def test_as_many_sensors_as_dimensions_and_no_fewer():
    raw = _raw("fig4a-ellipse-2d-n2")                              # n = dim = 2
    validate(raw)
    raw["sensors"]["positions"] = raw["sensors"]["positions"][:1]
    with pytest.raises(ScenarioError, match=r"^sensors.positions: expected at least dim = 2 sensors, got 1"):
        validate(raw)


def test_zero_steps_is_a_zero_step_run():
    sc = load_scenario("swarm-ellipse-path-2d", ["control.steps=0"])
    result = run_reference(sc)
    assert result.status == "completed" and result.swarm.steps == 0 and result.baseline.steps == 0
    assert result.swarm.positions.shape == (1, sc.n, sc.dim)
