"""The scenario keys of range links: network.links, network.hysteresis, network.keep_connected."""

import pytest

from scenarios import load_scenario
from swarm_util import assert_refused

BASE = "swarm-rgg-3d-n30"
#: The shipped thirty sensors on a proximity graph (radius 6 connects their placement).
RANGE = ['network.graph="proximity"', "network.radius=6.0", 'network.links="range"']


def test_range_keys_are_resolved_and_exposed():
    sc = load_scenario(BASE, RANGE)
    assert (sc.links, sc.hysteresis, sc.keep_connected) == ("range", 0.0, True)
    assert sc["network"]["estimator"] == "flow"
    sc = load_scenario(BASE, [*RANGE, "network.hysteresis=0.5", "network.keep_connected=false",
                              'network.estimator="dac"'])
    assert (sc.links, sc.hysteresis, sc.keep_connected) == ("range", 0.5, False)
    links = sc.range_links()
    assert [tuple(p) for p in links.pairs.tolist()] == list(sc.graph_edges())


def test_fixed_links_resolve_as_without_the_key():
    plain = load_scenario(BASE)
    fixed = load_scenario(BASE, ['network.links="fixed"'])
    assert fixed.resolved == plain.resolved
    assert (fixed.links, fixed.hysteresis, fixed.keep_connected, fixed.range_links()) == ("fixed", 0.0, False, None)
    assert load_scenario("fig4a-ellipse-2d-n2").links == "fixed"  # no [network]


def test_only_dac_and_flow_survive_link_changes():
    from consensus.estimators.registry import available, get

    assert [name for name in available() if get(name).survives_link_changes] == ["dac", "flow"]


@pytest.mark.parametrize("overrides, key", [
    (['network.links="sometimes"'], "network.links"),
    (['network.links="range"'], "network.links"),                          # a random geometric graph
    ([*RANGE[:2], "network.hysteresis=0.5"], "network.hysteresis"),         # fixed links
    ([*RANGE[:2], 'network.links="fixed"', "network.keep_connected=true"], "network.keep_connected"),
    ([*RANGE, "network.hysteresis=-0.1"], "network.hysteresis"),
    ([*RANGE, 'network.hysteresis="wide"'], "network.hysteresis"),
    ([*RANGE, "network.keep_connected=1"], "network.keep_connected"),
    ([*RANGE, 'network.estimator="accelerated"'], "network.estimator"),
    ([*RANGE, 'network.estimator="finite_time"'], "network.estimator"),
    ([*RANGE, 'network.estimator="dac"', 'network.weights="max_degree"'], "network.weights"),
    ([*RANGE, "network.trigger=0.01"], "network.trigger"),
    ([*RANGE, 'network.compress="float16"'], "network.compress"),
    ([*RANGE, "faults.crashes=[{agent = 3, step = 10, restart_after_s = 1.0}]"], "faults.crashes[0].restart_after_s"),
])
def test_refused(overrides, key, tmp_path, capsys):
    assert_refused(BASE, overrides, key, tmp_path / "out", capsys)


def test_range_with_tracking_is_refused(tmp_path, capsys):
    overrides = ['network.graph="proximity"', "network.radius=40.0", 'network.links="range"',
                 'tracking.fusion="consensus"']
    assert_refused("paper-tracking", overrides, "network.links", tmp_path / "out", capsys)
