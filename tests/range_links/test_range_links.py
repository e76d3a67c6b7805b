"""The range-links rule (consensus.network.range_links): hand cases, bits across forms, counts."""

import numpy as np
from consensus.network import proximity
from consensus.network.range_links import (
    RangeLinks, format_components, link_up, pair_d2, pairs_d2, range_pairs, split_components, split_reason,
    thresholds)


def test_hysteresis_keeps_an_up_link_until_radius_plus_hysteresis():
    s = np.array([[0.0, 0.0], [1.0, 0.0]])
    links = RangeLinks(s, radius=1.0, hysteresis=0.5)
    assert links.pairs.tolist() == [[0, 1]]  # exactly at the radius: up
    for x, expected in ((1.4, [[0, 1]]), (1.5, [[0, 1]]), (1.5000001, []), (1.2, []), (1.0, [[0, 1]])):
        links.advance(np.array([[0.0, 0.0], [x, 0.0]]))
        assert links.pairs.tolist() == expected, x
    assert links.changes == 2 and links.edges_min == 0 and links.edges_max == 1


def test_pair_and_array_forms_give_the_same_bits():
    rng = np.random.default_rng(3)
    s = rng.normal(size=(40, 3)) * 7.0
    pairs = np.array([(i, j) for i in range(40) for j in range(i + 1, 40)])
    by_pair = np.array([pair_d2(s[i].tolist(), s[j].tolist()) for i, j in pairs])
    assert np.array_equal(pairs_d2(s, pairs), by_pair)
    # an independent computation agrees to round-off
    assert np.allclose(by_pair, np.sum((s[pairs[:, 0]] - s[pairs[:, 1]]) ** 2, axis=1), rtol=1e-14)


def test_rule_matches_its_definition_pair_by_pair():
    rng = np.random.default_rng(5)
    s0, s1 = rng.uniform(0, 10, size=(60, 2)), rng.uniform(0, 10, size=(60, 2))
    r, h = 2.0, 0.7
    up0 = range_pairs(s0, r, h)
    up1 = {tuple(p) for p in range_pairs(s1, r, h, up=up0).tolist()}
    r2, R2 = thresholds(r, h)
    was = {tuple(p) for p in up0.tolist()}
    expected = {(i, j) for i in range(60) for j in range(i + 1, 60)
                if link_up(pair_d2(s1[i], s1[j]), (i, j) in was, r2, R2)}
    assert up1 == expected
    assert {tuple(p) for p in up0.tolist()} == set(proximity.proximity_edges(s0, r))


def test_tree_and_blocks_find_the_same_links(monkeypatch):
    rng = np.random.default_rng(7)
    s = rng.uniform(0, 30, size=(600, 3))
    up = range_pairs(s, 2.5, 0.5)
    s2 = s + rng.normal(scale=0.3, size=s.shape)
    blocks = range_pairs(s2, 2.5, 0.5, up=up)
    monkeypatch.setattr("consensus.network.range_links.BRUTE_FORCE_MAX", 10)
    assert np.array_equal(range_pairs(s2, 2.5, 0.5, up=up), blocks)


def test_split_components_and_reason():
    assert split_components([(0, 1), (1, 2)], 3) is None
    comps = split_components([(0, 1), (2, 3)], 5, alive=[0, 1, 2, 3])
    assert comps == [[0, 1], [2, 3]]
    assert format_components([[0, 2, 3, 4], [1]]) == "[[0, 2..4], [1]]"
    assert split_reason(412, [list(range(12)), list(range(12, 30))]) == (
        "the range graph split at step 412 into components [[0..11], [12..29]]: "
        "raise network.radius or set network.keep_connected = true")


def test_thresholds_square_the_radii():
    assert thresholds(3.0, 1.0) == (9.0, 16.0)
    assert thresholds(3.0, 0.0) == (9.0, 9.0)
