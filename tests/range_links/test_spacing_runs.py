"""control.safety_distance and network.keep_connected on the reference engine: the key, the filter
in the step, and the shipped scenarios that use them; min_separation of every run."""

import json

import numpy as np
import pytest

from agents.cli import main
from agents.engines.reference import run_reference
from consensus.network.range_links import pair_d2
from consensus.problem.separation import Separations, min_separation
from consensus.problem.spacing import Spacing
from scenarios import load_scenario
from scenarios.loader import find_scenario
from swarm_util import assert_refused
from test_range_reference import components, moving_swarm, rule_links

ELLIPSE = "range-safety-ellipse-2d-n3"
CLUSTER = "range-cluster-3d-n12"
RANGE = ['network.graph="proximity"', "network.radius=6.0", 'network.links="range"']


def _pairwise(s):
    """Every pair's distance of one placement, pair by pair in plain Python."""
    s = [tuple(float(v) for v in row) for row in s]
    return [pair_d2(s[i], s[j]) ** 0.5 for i in range(len(s)) for j in range(i + 1, len(s))]


@pytest.mark.parametrize("overrides, key", [
    (["control.safety_distance=0.5"], "control.safety_distance"),                       # fixed links
    ([*RANGE, "control.safety_distance=6.0"], "control.safety_distance"),               # not below the radius
    ([*RANGE, "control.safety_distance=0.0"], "control.safety_distance"),
    ([*RANGE, 'control.safety_distance="far"'], "control.safety_distance"),
])
def test_refused(overrides, key, tmp_path, capsys):
    assert_refused("swarm-rgg-3d-n30", overrides, key, tmp_path / "out", capsys)


def test_the_key_resolves_only_when_given():
    assert "safety_distance" not in load_scenario("swarm-rgg-3d-n30", RANGE)["control"]
    assert load_scenario("swarm-rgg-3d-n30", [*RANGE, "control.safety_distance=0.25"])["control"][
        "safety_distance"] == 0.25


def test_separations_follow_the_brute_force_minimum_step_by_step():
    rng = np.random.default_rng(8)
    s = rng.uniform(0.0, 10.0, size=(300, 3))
    seps, alive = Separations(), np.ones(300, dtype=bool)
    for k in range(150):
        s = s + rng.normal(scale=0.003 if k % 40 else 1.0, size=s.shape)
        if k == 70:
            alive[[3, 200]] = False
        d = s[:, None, :] - s[None, :, :]
        d2 = np.sum(d * d, axis=2)
        d2[~alive, :] = d2[:, ~alive] = np.inf
        d2[np.diag_indices(300)] = np.inf
        assert seps.add(s, alive) == pytest.approx(np.sqrt(d2.min()), rel=1e-12), k
    assert seps.bases < 75  # most steps searched only the kept pairs
    assert min_separation(s[:1]) == float("inf")


def test_the_law_s_move_then_the_filter_is_every_step_of_a_safe_run():
    sc = load_scenario(ELLIPSE)
    res = run_reference(sc)
    H, law = res.swarm, sc.law()
    spacing = Spacing(6.0, 0.5, True, 0.5)
    laws = [law.local(i) for i in range(sc.n)]
    for k in range(0, H.steps, 37):
        s = [tuple(float(v) for v in row) for row in H.positions[k]]
        nbrs = {i: sorted({int(b) for a, b in H.links.at(k).tolist() if a == i} |
                          {int(a) for a, b in H.links.at(k).tolist() if b == i}) for i in range(sc.n)}
        for i in range(sc.n):
            moved = laws[i].move(s[i], H.G_hat[k, i].ravel().tolist())
            expected = spacing.apply(i, s[i], moved, [s[j] for j in nbrs[i]])
            assert np.array_equal(H.positions[k + 1, i], expected), (k, i)


@pytest.mark.slow
def test_the_ellipse_sensors_meet_without_the_safety_distance_and_not_with_it(tmp_path):
    out = tmp_path / "safe"
    assert main(["run", ELLIPSE, "--engine", "reference", "--out", str(out), "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    positions = np.load(out / "trajectory.npz")["positions"]
    by_step = [min(_pairwise(s)) for s in positions]
    assert min(by_step) >= 0.5 and min(by_step) < 0.5 + 1e-6  # held at the distance, not beyond
    assert summary["min_separation"] == pytest.approx(min(by_step), rel=1e-12)
    assert summary["final"]["min_separation"] == pytest.approx(by_step[-1], rel=1e-12)
    # Theorem 2's bound 16 + 2^2 = 20 is out of reach by the distance the pair keeps; close to it
    assert 20.0 < summary["final"]["objective"] < 20.05
    free = run_reference(load_scenario(ELLIPSE, ["network.keep_connected=false"]))
    assert free.status == "completed"
    text, _ = find_scenario(ELLIPSE)
    (tmp_path / "unsafe.toml").write_text(text.replace("safety_distance = 0.5\n", ""))
    unsafe = load_scenario(str(tmp_path / "unsafe.toml"))
    assert "safety_distance" not in unsafe["control"]
    res = run_reference(unsafe)
    seps = [min(_pairwise(s)) for s in res.swarm.positions]
    assert min(seps) < 1e-6 and res.swarm.optimality_error[-1] < 1e-9  # they meet at the optimum


def test_keep_connected_never_splits_where_the_free_run_splits():
    free = run_reference(moving_swarm(radius=2.0, keep_connected=False, steps=60))
    assert free.status == "failed" and "split" in free.reason
    kept = run_reference(moving_swarm(radius=2.0, keep_connected=True, steps=60))
    assert kept.status == "completed", kept.reason
    H = kept.swarm
    links = rule_links(H.positions, 2.0, 0.1)
    assert all(len(components(e, range(30))) == 1 for e in links)
    assert sum(len(a ^ b) for a, b in zip(links, links[1:])) >= 20  # links did go down and come up


@pytest.mark.slow
def test_the_clustered_swarm_spreads_connected_and_apart():
    sc = load_scenario(CLUSTER)
    res = run_reference(sc)
    assert res.status == "completed", res.reason
    H = res.swarm
    links = rule_links(H.positions, 3.0, 0.5)
    assert all(len(components(e, range(sc.n))) == 1 for e in links)
    assert min(min(_pairwise(s)) for s in H.positions) >= 0.75
    assert H.optimality_error[-1] <= 0.10 * H.optimality_error[0]
    # the frame-theory bound (sum c_i^2)^2 / d = 144 / 3 needs a spread the radio range does not allow
    assert H.objective[-1] > 48.0 + 1.0
    free = run_reference(load_scenario(CLUSTER, ["network.keep_connected=false"]))
    assert free.status == "failed" and "split" in free.reason
