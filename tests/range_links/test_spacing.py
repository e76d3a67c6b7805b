"""The spacing filter (consensus.problem.spacing): its guarantees on random swarms, and hand cases."""

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

from consensus.network.range_links import pair_d2, range_pairs, split_components, thresholds
from consensus.problem.spacing import Spacing, filter_step, protected


def _neighbours(pairs, n):
    nbrs = {i: [] for i in range(n)}
    for i, j in pairs.tolist():
        nbrs[i].append(j)
        nbrs[j].append(i)
    return {i: sorted(v) for i, v in nbrs.items()}


def _all_move(s, delta, pairs, spacing):
    """Every sensor applies the filter to its step at once, from the same start ``s``."""
    nbrs = _neighbours(pairs, len(s))
    rows = [tuple(row) for row in s.tolist()]
    out = []
    for i, row in enumerate(rows):
        moved = tuple([a + b for a, b in zip(row, delta[i].tolist())])
        out.append(spacing.apply(i, row, moved, [rows[j] for j in nbrs[i]]))
    return np.array(out)


def _mst_edges(s, pairs):
    """Return the edges of the minimum spanning tree of the links weighted by their squared length."""
    n = len(s)
    d2 = [pair_d2(s[i], s[j]) for i, j in pairs.tolist()]
    tree = minimum_spanning_tree(coo_matrix((d2, (pairs[:, 0], pairs[:, 1])), shape=(n, n))).tocoo()
    return sorted((min(a, b), max(a, b)) for a, b in zip(tree.row.tolist(), tree.col.tolist()))


def _min_d2(s):
    diff = s[:, None, :] - s[None, :, :]
    d2 = np.sum(diff * diff, axis=2)
    d2[np.diag_indices(len(s))] = np.inf
    return float(d2.min())


def _swarm(rng, n, dim, radius, hysteresis, d_s):
    """A connected random swarm (each sensor near an earlier one), pairs at least ``d_s`` apart, with past links."""
    low = 0.0 if d_s is None else d_s
    s = np.zeros((1, dim))
    while len(s) < n:
        u = rng.normal(size=dim)
        p = s[rng.integers(len(s))] + u / np.linalg.norm(u) * rng.uniform(low, radius + hysteresis)
        if np.min(np.sum((s - p) ** 2, axis=1)) >= low * low:
            s = np.vstack([s, p])
    past = range_pairs(s + rng.normal(scale=0.3 * hysteresis + 1e-12, size=s.shape), radius, hysteresis)
    pairs = range_pairs(s, radius, hysteresis, up=past)
    if split_components(pairs, n) is not None:
        return _swarm(rng, n, dim, radius, hysteresis, d_s)
    return s, pairs


#: Random trials of the property tests: a quarter in the quick suite, all of them in the slow one.
TRIALS = [250, pytest.param(1000, marks=pytest.mark.slow)]


@pytest.mark.parametrize("trials", TRIALS)
@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_random_swarms_stay_connected_and_apart(dim, trials):
    rng = np.random.default_rng(11 + dim + trials)
    radius, hysteresis, d_s = 1.0, 0.3, 0.25
    _, R2 = thresholds(radius, hysteresis)
    spacing = Spacing(radius, hysteresis, keep_connected=True, safety_distance=d_s)
    checked = changed = 0
    for trial in range(trials):
        n = int(rng.integers(3, 14))
        s, pairs = _swarm(rng, n, dim, radius, hysteresis, d_s)
        delta = rng.normal(size=(n, dim)) * rng.choice([0.05, 0.3, 1.5])
        s1 = _all_move(s, delta, pairs, spacing)
        changed += int(not np.array_equal(s1, s + delta))
        assert _min_d2(s1) >= d_s * d_s, trial
        for i, j in _mst_edges(s, pairs):
            assert pair_d2(s1[i], s1[j]) <= R2, (trial, i, j)
        assert split_components(range_pairs(s1, radius, hysteresis, up=pairs), n) is None, trial
        checked += 1
    assert checked == trials and changed > 0.6 * trials  # the filter was at work in most trials


@pytest.mark.parametrize("trials", TRIALS)
def test_witness_never_marks_a_minimum_spanning_tree_edge(trials):
    rng = np.random.default_rng(4 + trials)
    radius, hysteresis = 1.0, 0.4
    unprotected = 0
    for _ in range(trials):
        n = int(rng.integers(3, 16))
        s, pairs = _swarm(rng, n, int(rng.integers(2, 4)), radius, hysteresis, None)
        nbrs = _neighbours(pairs, n)
        for i, j in _mst_edges(s, pairs):
            for a, b in ((i, j), (j, i)):
                flags = protected(tuple(s[a]), [tuple(s[m]) for m in nbrs[a]], radius)
                assert flags[nbrs[a].index(b)], (a, b)
        unprotected += sum(not f for i in range(n)
                           for f in protected(tuple(s[i]), [tuple(s[m]) for m in nbrs[i]], radius))
    assert unprotected > 0  # the rule does free the links outside the tree


def test_head_on_sensors_stop_at_the_safety_distance():
    d_s, radius = 0.3, 2.0
    spacing = Spacing(radius, 0.0, keep_connected=False, safety_distance=d_s)
    a, b = (0.0, 0.0), (1.0, 0.0)
    for _ in range(60):
        a, b = (spacing.apply(0, a, (a[0] + 0.2, 0.0), [b]),
                spacing.apply(1, b, (b[0] - 0.2, 0.0), [a]))
    gap = b[0] - a[0]
    assert gap >= d_s and gap - d_s < 1e-8
    assert a[1] == 0.0 and b[1] == 0.0 and a[0] == pytest.approx(1.0 - b[0], abs=1e-15)


def test_sliding_past_keeps_the_motion_across():
    """A sensor at the safety distance that moves towards and across its neighbour keeps the across part."""
    d_s = 0.5
    step = filter_step((0.0, 0.0), (0.3, 0.2), [(d_s, 0.0)], 2.0, keep_connected=False, safety_distance=d_s)
    assert step[0] <= 0.0 and step[0] > -1e-8
    assert step[1] == pytest.approx(0.2, rel=1e-12)


def test_a_stretched_chain_cannot_break():
    radius, hysteresis, n = 1.0, 0.2, 6
    _, R2 = thresholds(radius, hysteresis)
    s = np.array([[radius * k, 0.0] for k in range(n)])
    pairs = range_pairs(s, radius, hysteresis)
    assert len(pairs) == n - 1
    spacing = Spacing(radius, hysteresis, keep_connected=True)
    pull = np.array([[0.1 * (k - (n - 1) / 2.0), 0.05 * (-1) ** k] for k in range(n)])
    for _ in range(200):
        s1 = _all_move(s, pull, pairs, spacing)
        pairs = range_pairs(s1, radius, hysteresis, up=pairs)
        assert len(pairs) == n - 1 and split_components(pairs, n) is None
        s = s1
    gaps = [math.sqrt(pair_d2(s[k], s[k + 1])) for k in range(n - 1)]
    assert max(gaps) <= radius + hysteresis and max(gaps) > radius + 0.9 * hysteresis  # stretched, held


def test_a_free_step_is_the_law_s_own_position():
    spacing = Spacing(1.0, 0.2, keep_connected=True, safety_distance=0.1)
    moved = (0.1 - 0.3, 0.7 - 0.05)
    assert spacing.apply(0, (0.1, 0.7), moved, [(0.6, 0.7)]) is not None
    assert spacing.apply(0, (0.1, 0.7), moved, [(0.6, 0.7)]) == moved
    assert Spacing(1.0, keep_connected=False).apply(3, (0.0, 0.0), (5.0, 0.0), [(0.5, 0.0)]) == (5.0, 0.0)


def test_caps_by_hand():
    # a protected link at 0.9 of R = 1.2: |step| <= (1.2 - 0.9) / 2
    step = filter_step((0.0, 0.0), (-1.0, 0.0), [(0.9, 0.0)], 1.0, 0.2, keep_connected=True)
    assert step[0] == pytest.approx(-0.15, abs=1e-8) and step[0] >= -0.15
    # the global cap of a safety distance: (radius - d_s) / 2
    step = filter_step((0.0, 0.0), (0.0, 3.0), [], 1.0, 0.0, keep_connected=False, safety_distance=0.4)
    assert step[1] == pytest.approx(0.3, abs=1e-8) and step[1] <= 0.3
    # a pair already closer than d_s may not come closer, but may part
    step = filter_step((0.0, 0.0), (0.1, 0.0), [(0.2, 0.0)], 1.0, keep_connected=False, safety_distance=0.4)
    assert step[0] <= 0.0
    step = filter_step((0.0, 0.0), (-0.1, 0.0), [(0.2, 0.0)], 1.0, keep_connected=False, safety_distance=0.4)
    assert step == (-0.1, 0.0)
