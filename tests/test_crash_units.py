"""Crash tolerance by default: the default estimator, and the units of the crash protocol."""

from scenarios import load_scenario


def test_the_default_estimator_is_flow_and_dac_where_flow_cannot_run():
    assert load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"'])["network"]["estimator"] == "flow"
    assert load_scenario("swarm-uav-ugv-ring-3d")["network"]["estimator"] == "flow"
    max_degree = load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"', 'network.weights="max_degree"'])
    assert max_degree["network"]["estimator"] == "dac"
    tracking = load_scenario("paper-tracking", ["network.graph=path"])
    assert tracking["network"]["estimator"] == "dac"                      # the central fusion: dac only
    fused = load_scenario("paper-tracking", ["network.graph=path", "tracking.fusion=consensus"])
    assert fused["network"]["estimator"] == "flow"
    said = load_scenario("fig4b-ellipse-2d-n3", ['network.graph="cycle"', 'network.estimator="dac"'])
    assert said["network"]["estimator"] == "dac"
