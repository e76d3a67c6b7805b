"""The run plan's per-sensor weights: what the whole-graph table gives each sensor, bit for bit."""

import pytest

from agents.plan import plan_run
from consensus.network.graphs import local_weight_table
from swarm_util import make_scenario, random_positions


@pytest.mark.parametrize("graph", ["cycle", "star", "path", "erdos_renyi"])
@pytest.mark.parametrize("kind", ["metropolis", "max_degree", "optimal"])
def test_weights_of_each_sensor_are_the_tables(graph, kind):
    n = 7
    network = {"graph": graph, "weights": kind, "estimator": "dac"}
    if graph == "erdos_renyi":
        network["p"] = 0.5
    sc = make_scenario(f"w-{graph}", random_positions(n, 2, seed=4), [0.1, -0.2], network=network)
    plan = plan_run(sc)
    table = local_weight_table(sc.graph_edges(), n, kind)
    for i in range(n):
        w_ii, w = plan.weights_of(i, kind)
        assert (w_ii, w) == table[i] and list(w) == sorted(w) == list(plan.neighbours[i])
