"""The range runs' test problem and a plain range run from the definition, for the vectorized engine's tests.

The plain loop is written from the definition (RANGE.md's step): per sensor, on Python
floats, neighbours in increasing order, Metropolis weights from the degrees heard, a link
that went down forgotten at both ends and one that came up started afresh (flow: no running
sum, no flow; the far end's degree of the step as heard). The vectorized runs must give its bits.
"""

import numpy as np

from consensus.network.range_links import RangeLinks, range_pairs
from consensus.problem.law import Law
from consensus.problem.potentials import NoPotential

__all__ = ["assert_same_moves", "plain_range_run", "problem"]


def assert_same_moves(a, b, min_changes=50):
    """Assert that two range runs have the same links, through at least ``min_changes`` changes,
    and the same positions and G_hat to the bit."""
    assert a.links.changes() == b.links.changes() >= min_changes
    assert np.array_equal(a.links.pairs, b.links.pairs) and np.array_equal(a.links.steps, b.links.steps)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.G_hat, b.G_hat)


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
