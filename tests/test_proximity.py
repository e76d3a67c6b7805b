"""network.graph = "proximity": a radio range at the sensors' initial positions."""

import math

import numpy as np
import pytest

from consensus.network.graphs import GraphError, graph_edges, neighbour_lists
from consensus.network.proximity import BRUTE_FORCE_MAX, connect_radius, proximity_edges, rounded_up
from scenarios import ScenarioError
from swarm_util import make_scenario


def _brute_force(x, radius):
    """Every pair i < j with ||x_i - x_j|| <= radius, by the definition (O(n^2) in Python)."""
    return [(i, j) for i in range(len(x)) for j in range(i + 1, len(x)) if math.dist(x[i], x[j]) <= radius]


def _margin(x, radius):
    """Return the smallest | ||x_i - x_j|| - radius | (no pair may sit on the boundary)."""
    from scipy.spatial.distance import pdist

    return float(np.min(np.abs(pdist(x) - radius)))


@pytest.mark.parametrize("n, dim, radius", [(1, 2, 1.0), (7, 2, 3.0), (300, 2, 1.2), (250, 3, 2.5)])
def test_edges_are_the_brute_force_pairs_within_radius(n, dim, radius):
    x = np.random.default_rng(n).uniform(-5.0, 5.0, size=(n, dim))
    if n > 1:
        assert _margin(x, radius) > 1e-9
    assert proximity_edges(x, radius) == _brute_force(x.tolist(), radius)


def test_the_k_d_tree_beyond_brute_force_max_gives_the_pairs_of_the_distances():
    from scipy.spatial.distance import pdist

    n, radius = BRUTE_FORCE_MAX + 500, 0.9
    x = np.random.default_rng(3).uniform(0.0, 10.0, size=(n, 3))
    assert _margin(x, radius) > 1e-9
    i, j = np.triu_indices(n, k=1)  # pdist's order: (0,1), (0,2), ..., sorted
    close = pdist(x) <= radius
    assert proximity_edges(x, radius) == list(zip(i[close].tolist(), j[close].tolist()))


def test_a_pair_exactly_at_radius_is_an_edge():
    assert proximity_edges([[0.0, 0.0], [3.0, 4.0], [3.0, 9.5]], 5.0) == [(0, 1)]


def test_connect_radius_on_a_line_is_its_longest_gap():
    # gaps 1, 2, 3: the graph connects at radius 3 and not below
    assert connect_radius([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [6.0, 0.0]]) == 3.0
    assert connect_radius([[2.0, 1.0]]) == 0.0


@pytest.mark.parametrize("n", [60, BRUTE_FORCE_MAX + 300])
def test_connect_radius_is_where_the_graph_becomes_connected(n):
    x = np.random.default_rng(n).uniform(0.0, 10.0, size=(n, 2))
    r = connect_radius(x)
    graph_edges("proximity", n, seed=0, radius=r, positions=x)  # connected: no error
    with pytest.raises(GraphError, match="has 2 components"):
        graph_edges("proximity", n, seed=0, radius=r * (1 - 1e-12), positions=x)


def test_rounded_up_keeps_six_digits_at_or_above_the_value():
    assert rounded_up(math.sqrt(2)) == "1.41422"
    assert rounded_up(2.5) == "2.5"
    assert float(rounded_up(0.1234564)) >= 0.1234564


POSITIONS = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, 2.5], [9.0, 9.0]]


def _scenario(radius, **network):
    return make_scenario("prox", POSITIONS, [1.0, 1.0],
                         network={"graph": "proximity", "radius": radius, **network})


def test_a_disconnected_proximity_scenario_names_the_radius_that_connects_it():
    with pytest.raises(ScenarioError) as info:
        _scenario(3.0)
    smallest = math.dist([4.0, 2.5], [9.0, 9.0])  # the last sensor's nearest neighbour
    assert str(info.value) == (
        "network.radius: the proximity graph at radius 3 has 2 components and consensus cannot "
        f"converge; increase network.radius (the smallest radius that connects it is {rounded_up(smallest)})")
    sc = _scenario(float(rounded_up(smallest)))  # 8.20061: every pair but sensor 4 with 0, 1, 2
    expected = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3), (3, 4))
    assert sc.graph_edges() == expected
    assert sorted(sc.graph().edges) == list(expected)


def test_proximity_needs_a_radius_and_random_geometric_ignores_the_positions():
    with pytest.raises(ScenarioError, match=r"^network.radius: required when network.graph = 'proximity'$"):
        make_scenario("prox", POSITIONS, [1.0, 1.0], network={"graph": "proximity"})
    far = [[100.0 * a, 100.0 * b] for a, b in POSITIONS]
    rgg = [make_scenario("rgg", s, [1.0, 1.0], network={"graph": "random_geometric", "radius": 0.9})
           for s in (POSITIONS, far)]
    assert rgg[0].graph_edges() == rgg[1].graph_edges()


@pytest.mark.slow
def test_processes_reproduce_the_reference_on_a_proximity_graph():
    from agents.engines.launcher import run_processes
    from agents.engines.reference import run_reference
    from agents.plan import plan_run

    sc = make_scenario("prox-run", POSITIONS[:4] + [[6.0, 4.0]], [1.0, 1.0],
                       control={"k_I": 2.0, "step": 0.05, "steps": 60},
                       network={"graph": "proximity", "radius": 3.0, "timeout_s": 20.0})
    assert plan_run(sc).neighbours == tuple(neighbour_lists(sc.graph_edges(), 5))
    assert sc.graph_edges() == ((0, 1), (1, 2), (2, 3), (3, 4))  # ||(4, 2.5) - (6, 4)|| = 2.5
    ref = run_reference(sc)
    got = run_processes(sc, quiet=True)
    assert got.status == "completed", got.reason
    assert np.array_equal(got.swarm.positions, ref.swarm.positions)
    assert np.array_equal(got.swarm.G_hat, ref.swarm.G_hat)
    assert not np.array_equal(ref.swarm.positions[0], ref.swarm.positions[-1])
