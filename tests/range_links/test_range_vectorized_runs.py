"""Range links on the vectorized engine: the Verlet list against range_pairs, the runs against a plain loop.

The plain loop (``range_util.plain_range_run``) is written from the definition; the
vectorized runs must give its bits. The compiled passes against the numpy ones are in
``test_range_compiled_passes.py``.
"""

import numpy as np
import pytest

from consensus.network.link_record import LinkRecord
from consensus.network.range_links import RangeLinks, range_pairs
from consensus.network.verlet import VerletLinks
from consensus.vectorized.range_runs import run_range
from range_util import plain_range_run, problem


@pytest.mark.slow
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
