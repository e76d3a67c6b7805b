"""Every shipped scenario converges on the reference engine to the optimum the paper predicts."""

import itertools

import numpy as np
import pytest

from agents.engines.reference import run_reference
from consensus.problem.bounds import irregularity
from consensus.problem.law import run_all_to_all
from consensus.problem.placement import bearings, fisher_G, pairwise_angles
from scenarios import list_shipped, load_scenario

SHIPPED = [name for name, _ in list_shipped()]
#: Scenarios whose run takes over a second here: left to the whole suite (marked slow).
HEAVY = {"study-ellipse-2d", "swarm-rgg-3d-n30"}
FINAL_ERROR = 1e-9
FINAL_V_E = 1e-10
ANGLE_TOL = 1e-4  # degrees


def assert_theorem_optimal(s, p, c, d):
    """The placement has the structure of Theorems 1 and 2 (heavy sensors orthogonal, tight rest)."""
    g = bearings(s, p)
    k0 = irregularity(c, d)
    order = np.argsort(-c, kind="stable")
    heavy, rest = order[:k0], order[k0:]
    for i in heavy:
        others = [j for j in range(len(c)) if j != i]
        assert np.max(np.abs(g[others] @ g[i])) < 1e-6, f"sensor {i} is not orthogonal to the others"
    P = np.eye(d) - sum(np.outer(g[i], g[i]) for i in heavy) if k0 else np.eye(d)
    G_rest = fisher_G(g[rest], c[rest])
    np.testing.assert_allclose(G_rest, np.sum(c[rest] ** 2) / (d - k0) * P, atol=1e-6)


def _angle_matrix(s, p):
    n = len(s)
    out = np.zeros((n, n))
    out[np.triu_indices(n, 1)] = pairwise_angles(s, p)
    return out + out.T


def _check_paper_pattern(name, s, p, n):
    A = _angle_matrix(s, p)
    pairs = A[np.triu_indices(n, 1)]
    if name.startswith("fig4a"):
        assert pairs == pytest.approx([90.0], abs=ANGLE_TOL)
    elif name.startswith("fig4b"):
        assert sorted(pairs) == pytest.approx([60.0, 60.0, 120.0], abs=ANGLE_TOL)
    elif name.startswith("fig4c"):
        matchings = [((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2))]
        assert any(abs(A[a] - 90.0) < ANGLE_TOL and abs(A[b] - 90.0) < ANGLE_TOL for a, b in matchings)
    elif name.startswith("fig5a"):
        assert pairs == pytest.approx([90.0] * 3, abs=ANGLE_TOL)


def _check_converged(name, sc, history):
    assert history.optimality_error[-1] < FINAL_ERROR
    assert history.constraint_residual[-1] < FINAL_V_E
    s, p, c = history.positions[-1], sc.target, sc.c
    assert_theorem_optimal(s, p, c, sc.dim)
    _check_paper_pattern(name, s, p, sc.n)
    if name.startswith("fig5b"):
        G = fisher_G(bearings(s, p), c)
        assert np.linalg.norm(G - (sc.n / 3.0) * np.eye(3)) < 1e-6


def test_the_paper_scenarios_are_shipped():
    for prefix in ("fig4a", "fig4b", "fig4c", "fig5a", "fig5b"):
        assert any(name.startswith(prefix) for name in SHIPPED), prefix
    assert sum(name.startswith("irregular") for name in SHIPPED) >= 2


@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow) if name in HEAVY else name
                                  for name in SHIPPED])
def test_shipped_scenario_converges_on_the_reference_engine(name):
    sc = load_scenario(name)
    if "tracking" in sc.resolved:
        pytest.skip("a moving target has no static optimum; tracking runs are tested on their own")
    if sc.links == "range":
        pytest.skip("range links keep sensors connected and apart short of the optimum; tested in tests/range_links/test_spacing_runs.py")
    if "faults" in sc.resolved:
        ctl = sc["control"]
        baseline = run_all_to_all(sc.law(), sc.positions, ctl["steps"], integrator=ctl["integrator"])
        _check_converged(name, sc, baseline)
        return
    result = run_reference(sc)
    assert result.status == "completed", result.reason
    _check_converged(name, sc, result.baseline)
    _check_converged(name, sc, result.swarm)


#: Theorem 2 by hand: c^2 = (4, 1, 1) in 2D -> 16 + 2^2; c^2 = (4, 1, 1, 1) in 3D -> 16 + 3^2 / 2.
IRREGULAR = {"irregular-ellipse-2d-n3": (1, 20.0), "irregular-altitude-3d-n4": (1, 20.5)}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(IRREGULAR))
def test_irregular_scenarios_reach_the_theorem_2_bound(name):
    sc = load_scenario(name)
    k0, bound = IRREGULAR[name]
    assert irregularity(sc.c, sc.dim) == k0
    result = run_reference(sc)
    heavy = int(np.argmax(sc.c))
    g = bearings(result.swarm.positions[-1], sc.target)
    others = [j for j in range(sc.n) if j != heavy]
    assert np.max(np.abs(g[others] @ g[heavy])) < 1e-6
    assert result.swarm.objective[-1] == pytest.approx(bound, abs=1e-9)


def test_fig4c_pairing_check_would_reject_the_start():
    # The start of fig4c is not optimal: the matching test above is not vacuous.
    sc = load_scenario(next(n for n in SHIPPED if n.startswith("fig4c")))
    A = _angle_matrix(sc.positions, sc.target)
    assert not any(abs(A[a] - 90) < 1 and abs(A[b] - 90) < 1
                   for a, b in itertools.combinations(itertools.combinations(range(4), 2), 2)
                   if not set(a) & set(b))
