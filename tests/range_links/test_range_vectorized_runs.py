"""Range links on the vectorized engine: the Verlet list against range_pairs, the runs against a plain loop.

The plain loop below is written from the definition (RANGE.md's step): per sensor, on
Python floats, neighbours in increasing order, Metropolis weights from the degrees heard,
a link that went down forgotten at both ends and one that came up started afresh (flow:
no running sum, no flow; the far end's degree of the step as heard). The vectorized runs
must give its bits.
"""

import numpy as np
import pytest

from consensus.network.link_record import LinkRecord
from consensus.network.range_links import RangeLinks, range_pairs
from consensus.network.verlet import VerletLinks
from consensus.problem.law import Law
from consensus.problem.potentials import NoPotential
from consensus.vectorized.range_runs import run_range


def problem(n, h, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s0 = d * rng.uniform(5.0, 10.0, size=(n, 1))
    return Law(p=np.zeros(3), c=np.ones(n), potential=NoPotential(), h=h), s0


def _metropolis(i, degree_i, heard):
    w = {j: 1.0 / (1.0 + max(degree_i, heard[j])) for j in sorted(heard)}
    w_ii = 1.0
    for j in sorted(w):
        w_ii -= w[j]
    return w_ii, w


def plain_range_run(law, s0, steps, radius, hysteresis, estimator, rounds=1, departures=None):
    """Return (positions, G_hat, edges per step, sum of x - sum of phi per step) from the definition."""
    n, departures = len(s0), dict(departures or {})
    laws = [law.local(i) for i in range(n)]
    s = [tuple(float(v) for v in row) for row in s0]
    phi = [laws[i].phi(s[i]) for i in range(n)]
    alive = [True] * n
    links = RangeLinks(np.array(s), radius, hysteresis)
    nbrs = {i: set() for i in range(n)}
    for i, j in links.pairs.tolist():
        nbrs[i].add(j)
        nbrs[j].add(i)
    heard = {i: {j: len(nbrs[j]) for j in nbrs[i]} for i in range(n)}
    x = [list(p) for p in phi]
    sent, flows = {i: {} for i in range(n)}, {i: {} for i in range(n)}
    out_s, out_G, edges, drift = [list(s)], [[[n * v for v in xi] for xi in x]], [len(links.pairs)], []

    def drop(i, j):
        nbrs[i].discard(j)
        heard[i].pop(j, None)
        sent[i].pop(j, None)
        flows[i].pop(j, None)

    for k in range(steps):
        gone = [i for i, when in departures.items() if when == k]
        for i in gone:
            alive[i] = False
        if k > 0 or gone:
            pairs = range_pairs(np.array(s), radius, hysteresis, up=links.pairs)
            pairs = pairs[[alive[i] and alive[j] for i, j in pairs.tolist()]] if len(pairs) else pairs
            before = {tuple(p) for p in links.pairs.tolist()}
            now = {tuple(p) for p in pairs.tolist()}
            links.pairs = pairs
            for i, j in sorted(before - now):
                drop(i, j)
                drop(j, i)
            for i, j in sorted(now - before):
                nbrs[i].add(j)
                nbrs[j].add(i)
                for a, b in ((i, j), (j, i)):
                    sent[a].pop(b, None)
                    flows[a].pop(b, None)
            for i, j in sorted(now - before):
                heard[i][j], heard[j][i] = len(nbrs[j]), len(nbrs[i])
            edges.append(len(pairs))
        live = [i for i in range(n) if alive[i]]
        m = len(live)
        for i in live:
            s[i] = laws[i].move(s[i], [m * v for v in x[i]])
        new_phi = list(phi)
        for i in live:
            new_phi[i] = laws[i].phi(s[i])
        if estimator == "dac":
            for r in range(rounds):
                nxt = list(x)
                for i in live:
                    for j in nbrs[i]:
                        heard[i][j] = len(nbrs[j])
                    w_ii, w = _metropolis(i, len(nbrs[i]), heard[i])
                    acc = [w_ii * v for v in x[i]]
                    for j in sorted(w):
                        acc = [a + w[j] * v for a, v in zip(acc, x[j])]
                    if r == 0:
                        acc = [(a + p) - q for a, p, q in zip(acc, new_phi[i], phi[i])]
                    nxt[i] = acc
                x = nxt
        else:
            for r in range(rounds):
                msg = {}
                for i in live:
                    w_ii, w = _metropolis(i, len(nbrs[i]), heard[i])
                    msg[i] = {j: ([wj * v for v in x[i]] if sent[i].get(j) is None
                                  else [a + wj * v for a, v in zip(sent[i][j], x[i])]) for j, wj in w.items()}
                for i in live:
                    sent[i] = dict(msg[i])
                    for j in nbrs[i]:
                        heard[i][j] = len(nbrs[j])
                        flows[i][j] = [a - b for a, b in zip(sent[i][j], msg[j][i])]
                    xi = new_phi[i]
                    for j in sorted(flows[i]):
                        xi = [a - b for a, b in zip(xi, flows[i][j])]
                    x[i] = xi
        phi = new_phi
        drift.append(np.abs(np.sum([x[i] for i in live], axis=0) - np.sum([phi[i] for i in live], axis=0)).max())
        out_s.append(list(s))
        out_G.append([[m * v for v in xi] for xi in x])
    G_hat = np.array(out_G).reshape(len(out_G), n, 3, 3)
    return np.array(out_s), G_hat, np.array(edges), np.array(drift)


def test_verlet_links_are_range_pairs_bit_for_bit_through_rebuilds():
    rng = np.random.default_rng(1)
    pytest.importorskip("numba")
    from consensus.vectorized.compiled.range_decide import Watch

    # brute force and k-d tree candidates with the numpy decision; the compiled search and watch list
    # (the numpy decision and the watch list follow one trajectory against one plain RangeLinks)
    rebuilds, kept = 0, 0
    for n, r, h, margin, decides in ((200, 1.5, 0.3, 0.3, [None]), (2500, 0.9, 0.0, 0.1, [None, Watch]),
                                     (2500, 0.9, 0.2, 0.3, [Watch])):
        s = rng.uniform(0, 6, (n, 3))
        verlets = [VerletLinks(s, r, h, margin=margin, decide=decide and decide(n)) for decide in decides]
        plain = RangeLinks(s, r, h)
        for _ in range(40):
            s = s + rng.normal(0, 0.01, (n, 3))
            plain.advance(s)
            for verlet in verlets:
                verlet.advance(s)
                assert np.array_equal(verlet.pairs, plain.pairs)
        for verlet in verlets:
            assert verlet.rebuilds < 30 and verlet.changes == plain.changes > 100
            assert (verlet.edges_min, verlet.edges_max) == (plain.edges_min, plain.edges_max)
            rebuilds, kept = rebuilds + verlet.rebuilds, kept + verlet.kept
    assert rebuilds >= 3 and kept >= 10   # both ways of going on: a new search, a direct look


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


def test_verlet_links_follow_departures():
    rng = np.random.default_rng(2)
    s = rng.uniform(0, 5, (80, 2))
    verlet = VerletLinks(s, 1.2)
    alive = np.ones(80, dtype=bool)
    alive[[3, 40]] = False
    _, removed, _ = verlet.advance(s, alive)
    assert not np.isin(verlet.pairs, [3, 40]).any() and len(removed) > 0
    expected = [p for p in range_pairs(s, 1.2).tolist() if 3 not in p and 40 not in p]
    assert verlet.pairs.tolist() == expected


@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_range_run_is_the_plain_loop_bit_for_bit(estimator):
    law, s0 = problem(30, 0.8 / 30)
    out = run_range(law, s0, 120, radius=8.0, hysteresis=0.3, estimator=estimator, rounds_per_step=2)
    s, G_hat, edges, _ = plain_range_run(law, s0, 120, 8.0, 0.3, estimator, rounds=2)
    assert out.links.split == "" and out.links.changes() >= 50
    assert np.array_equal(out.positions, s)
    assert np.array_equal(out.G_hat, G_hat)
    assert np.array_equal(out.links.counts()[:-1], edges)


@pytest.mark.slow
@pytest.mark.parametrize("estimator, rounds", [("dac", 1), ("dac", 2), ("flow", 1)])
def test_compiled_range_rounds_give_the_numpy_bits(estimator, rounds, monkeypatch):
    law, s0 = problem(600, 0.4 / 600, seed=4)
    compiled = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator=estimator, margin=0.3,
                         rounds_per_step=rounds)
    monkeypatch.setenv("SWARM_FUSED", "0")
    plain = run_range(law, s0, 30, radius=4.0, hysteresis=0.2, estimator=estimator, margin=0.05,
                      rounds_per_step=rounds)
    assert compiled.links.changes() == plain.links.changes() >= 50
    assert np.array_equal(compiled.links.pairs, plain.links.pairs) and np.array_equal(compiled.links.steps, plain.links.steps)
    assert np.array_equal(compiled.positions, plain.positions)
    assert np.array_equal(compiled.G_hat, plain.G_hat)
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
    assert len(calls) == 30 and fused.links.changes() == plain.links.changes() >= 50
    assert np.array_equal(fused.links.pairs, plain.links.pairs) and np.array_equal(fused.links.steps, plain.links.steps)
    assert np.array_equal(fused.positions, plain.positions)
    assert np.array_equal(fused.G_hat, plain.G_hat)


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


@pytest.mark.slow
def test_flow_keeps_the_sum_through_hundreds_of_link_changes():
    law, s0 = problem(80, 1.5 / 80, seed=7)
    s, G_hat, edges, drift = plain_range_run(law, s0, 300, 5.0, 0.0, "flow")
    out = run_range(law, s0, 300, radius=5.0, estimator="flow")
    assert out.links.split == "" and out.links.changes() >= 300
    assert np.array_equal(out.positions, s) and np.array_equal(out.G_hat, G_hat)
    assert drift.max() < 1e-12   # sum x = sum phi to round-off (entries of order 1)
    # on the vectorized side: sum_i G_hat_i / n = G of the positions, to round-off
    assert max(np.abs(out.G_hat[k].sum(axis=0) / 80 - law.G(out.positions[k])).max()
               for k in range(len(out.positions))) < 1e-11


def test_links_of_every_step_are_kept():
    law, s0 = problem(30, 0.8 / 30)
    out = run_range(law, s0, 80, radius=8.0, hysteresis=0.3, estimator="flow")
    expected = RangeLinks(out.positions[0], 8.0, 0.3)
    sets = [expected.pairs]
    for k in range(1, len(out.positions)):
        expected.advance(out.positions[k])
        sets.append(expected.pairs)
        assert np.array_equal(out.links.at(k), expected.pairs)
    assert out.links.records == len(out.positions) and out.links.changes() == expected.changes >= 30
    truth = LinkRecord.from_sets(sets)
    assert np.array_equal(out.links.pairs, truth.pairs) and np.array_equal(out.links.steps, truth.steps)
    assert out.links.summary_fields() == {"links": "range", "edge_changes": expected.changes,
                                          "edges_min": expected.edges_min, "edges_max": expected.edges_max}


@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_a_departure_takes_its_links_down_for_good(estimator):
    law, s0 = problem(30, 0.3 / 30)
    out = run_range(law, s0, 60, radius=8.0, hysteresis=0.3, estimator=estimator, departures={5: 20})
    s, G_hat, edges, _ = plain_range_run(law, s0, 60, 8.0, 0.3, estimator, departures={5: 20})
    assert np.array_equal(out.positions, s) and np.array_equal(out.G_hat, G_hat)
    touching = (out.links.pairs == 5).any(axis=1)
    assert touching.any() and out.links.steps[touching, 1].max() == 19
    assert not out.alive[21:, 5].any()


def test_a_split_stops_the_run_with_its_reason():
    law, s0 = problem(30, 0.3 / 30)
    ids = np.argsort(s0[:, 0])
    out = run_range(law, s0, 60, radius=8.0, estimator="flow", departures={int(i): 3 for i in ids[10:25]})
    assert out.links.split.startswith("the range graph split at step 3 into components [[")
    assert len(out.positions) == 4 and out.links.records == 4
