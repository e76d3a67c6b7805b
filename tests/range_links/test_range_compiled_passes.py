"""Range runs' compiled passes (Numba) against the numpy ones and numpy's own bits.

The weights, the dac and flow rounds, the fused move and round 0 of dac, the consensus
error, the column sums and the symmetry check; a departure hands the run from the
compiled rounds to the numpy ones with the same bits.
"""

import numpy as np
import pytest

from consensus.network.range_links import range_pairs
from consensus.network.verlet import VerletLinks
from consensus.problem.law import Law
from consensus.vectorized.range_runs import run_range
from range_util import assert_same_moves, problem


def test_the_compiled_weights_are_the_consensus_matrix_bit_for_bit():
    pytest.importorskip("numba")
    from consensus.vectorized.compiled.range_rounds import DacRows
    from consensus.vectorized.network import consensus_matrix, edges_of
    from consensus.vectorized.range_rounds import candidate_edges

    rng = np.random.default_rng(8)
    s = rng.uniform(0, 10, (700, 3))
    links = VerletLinks(s, 1.4, 0.1, margin=1.0)
    edges, pair, _ = candidate_edges(links.cand, 700)
    assert all(np.array_equal(a, b) for a, b in zip(candidate_edges(links.cand, 700, compiled=True)[0].__dict__.values(),
                                                     edges.__dict__.values()))

    live = links.up[pair]
    rows = DacRows()
    rows.update(edges, live)
    degree = np.bincount(edges.row[live], minlength=700)
    expected = consensus_matrix(edges_of(range_pairs(s, 1.4, 0.1), 700))
    assert all(np.array_equal(a, b) for a, b in zip(rows.matrix(edges, degree),
                                                    (expected.indptr, expected.indices, expected.data)))
    x = rng.normal(size=(700, 9))
    assert np.array_equal(rows.round(edges, degree, x), expected @ x)
    assert np.array_equal(rows.round(edges, degree, x[:, :4]), expected @ x[:, :4])     # 2D rows

    def symmetric(a):
        a = a.reshape(-1, 3, 3)
        return (a + a.transpose(0, 2, 1)).reshape(-1, 9)

    xs, new, old = (symmetric(rng.normal(size=(700, 9))) for _ in range(3))
    assert np.array_equal(rows.round(edges, degree, xs), expected @ xs)     # the triangle's sums, mirrored
    assert np.array_equal(rows.round(edges, degree, xs, new, old), (expected @ xs + new) - old)
    assert np.array_equal(rows.round(edges, degree, xs, x, old), (expected @ xs + x) - old)
    # the next step's rows from these, only the ends of the changes packed again, are the whole build
    added, removed, _ = links.advance(s + rng.normal(0, 0.1, s.shape))
    assert len(added) and len(removed) and links.rebuilds == 0
    live = links.up[pair]
    degree = np.bincount(edges.row[live], minlength=700)
    rows.update(edges, live, links.cand[np.concatenate([added, removed])].ravel())
    expected = consensus_matrix(edges_of(links.pairs, 700))
    for a, b in zip(rows.matrix(edges, degree), (expected.indptr, expected.indices, expected.data)):
        assert np.array_equal(a, b)
    assert np.array_equal(rows.round(edges, degree, x), expected @ x)


@pytest.mark.slow
@pytest.mark.parametrize("estimator, rounds", [("dac", 1), ("dac", 2), ("flow", 1)])
def test_compiled_range_rounds_give_the_numpy_bits(estimator, rounds, monkeypatch):
    law, s0 = problem(600, 0.4 / 600, seed=4)
    compiled = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator=estimator, margin=0.3,
                         rounds_per_step=rounds)
    monkeypatch.setenv("SWARM_FUSED", "0")
    plain = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator=estimator, margin=0.05,
                      rounds_per_step=rounds)
    assert_same_moves(compiled, plain)
    assert np.array_equal(compiled.consensus_error, plain.consensus_error)     # the compiled measure's bits
    assert np.array_equal(compiled.optimality_error, plain.optimality_error)


def test_the_compiled_consensus_error_is_numpys_bit_for_bit():
    pytest.importorskip("numba")
    from consensus.faults.measures import consensus_errors
    from consensus.vectorized.compiled.range_rounds import consensus_error

    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(1, 2000))
        x = rng.normal(size=(n, 3, 3)) * rng.uniform(0.0, 10.0, size=(n, 1, 1))
        x = (x + x.transpose(0, 2, 1)).reshape(n, 9)
        G = rng.normal(size=(3, 3))
        G = G + G.T
        assert consensus_error(n, x, G) == consensus_errors((n * x).reshape(-1, 3, 3), G, np.ones(n, dtype=bool))
    x[5, 4] = np.nan
    assert np.isnan(consensus_error(n, x, G))


def test_the_fused_dac_step_gives_the_numpy_bits_with_a_potential(monkeypatch):
    pytest.importorskip("numba")
    from consensus.problem.potentials import Altitude
    from consensus.vectorized.compiled import range_step

    law, s0 = problem(600, 0.4 / 600, seed=5)
    rng = np.random.default_rng(5)
    law = Law(p=np.array([0.5, -0.25, 0.125]), c=rng.uniform(0.5, 1.5, 600), k_I=1.5, k_E=0.25, h=law.h,
              potential=Altitude(tuple(rng.uniform(-2.0, 2.0, 600))))
    calls = []
    step = range_step.step
    # each call records whether it reuses the bearings the step before left (args: ..., s_old, x, phi_old, bearings)
    monkeypatch.setattr(range_step, "step", lambda *a: calls.append(a[8].at(a[5])) or step(*a))
    fused = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator="dac", rounds_per_step=2)
    assert calls == [False] + [True] * 29                       # every step took the one-pass move and round
    monkeypatch.setenv("SWARM_FUSED", "0")
    plain = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator="dac", rounds_per_step=2)
    assert len(calls) == 30
    assert_same_moves(fused, plain)


def test_the_compiled_sums_and_symmetry_check_are_numpys():
    pytest.importorskip("numba")
    from consensus.vectorized.compiled.range_rounds import _symmetric, column_sums

    rng = np.random.default_rng(12)
    for _ in range(200):
        n = int(rng.integers(1, 3000))
        x = rng.normal(size=(n, 9)) * 10.0 ** rng.uniform(-8.0, 8.0, size=(n, 1))
        assert np.array_equal(column_sums(x), x.sum(axis=0))          # numpy's bits, every size
        m = (x.reshape(n, 3, 3) + x.reshape(n, 3, 3).transpose(0, 2, 1)).reshape(n, 9)
        assert _symmetric(m) and (n == 0 or not _symmetric(x))
        i, (a, b) = int(rng.integers(n)), [(1, 3), (2, 6), (5, 7)][int(rng.integers(3))]
        m[i, a] = np.nextafter(m[i, b], np.inf)                       # one bit off one mirrored entry
        assert not _symmetric(m)
    assert np.array_equal(column_sums(np.zeros((0, 9))), np.zeros(9))


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_a_departure_leaves_the_compiled_rounds_for_the_numpy_ones_with_the_same_bits(estimator, monkeypatch):
    law, s0 = problem(600, 0.4 / 600, seed=4)
    options = dict(radius=4.0, hysteresis=0.2, estimator=estimator, departures={17: 12, 300: 20})
    compiled = run_range(law, s0, 30, margin=0.3, **options)
    monkeypatch.setenv("SWARM_FUSED", "0")
    plain = run_range(law, s0, 30, margin=0.05, **options)
    assert compiled.links.split == plain.links.split == "" and compiled.links.changes() >= 50
    assert np.array_equal(compiled.positions, plain.positions) and np.array_equal(compiled.G_hat, plain.G_hat)
    assert np.array_equal(compiled.links.steps, plain.links.steps)
