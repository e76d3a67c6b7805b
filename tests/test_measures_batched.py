"""The measures of a stack of steps at once against the same measures taken step by step (the same bits).

The monitor and the results measure many steps together (``Law.G_of``, ``Law.measures_of``,
``fault_history`` by set of survivors, the live folder's running byte total); the agent keeps
the bearing of its new position for the next move. Each is compared here with the one-step
definition it replaces, ``np.array_equal`` (or ``==`` on the floats), on random placements.
"""

import numpy as np
import pytest

from agents.monitor.collector import Collector
from agents.results.live import LiveFolder
from agents.results.summary import consensus_errors
from consensus.faults.measures import consensus_errors as survivor_spread
from consensus.faults.measures import fault_history, survivor_measures
from consensus.problem import local
from consensus.problem.law import History, Law, consensus_errors_of, history_from_positions
from consensus.problem.placement import PlacementError
from consensus.problem.potentials import Altitude, Ellipse, NoPotential


def _law(rng, d, n, kind):
    potential = [NoPotential(), Ellipse((0.5, -0.2), (3.0, 2.0)) if d == 2 else Altitude(tuple(rng.uniform(0, 2, n)))]
    return Law(rng.normal(size=d), rng.uniform(0.3, 2.5, n), potential[kind % 2], k_I=1.3, k_E=0.7, h=0.01)


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("seed", range(6))
def test_history_from_positions_is_the_step_by_step_measures(d, seed):
    rng = np.random.default_rng(seed)
    n, K = int(rng.integers(4, 25)), int(rng.integers(1, 40))
    law = _law(rng, d, n, seed)
    positions = rng.normal(size=(K, n, d)) * rng.uniform(0.5, 50)
    history = history_from_positions(law, positions)
    one_by_one = np.array([law.measures(s) for s in positions])
    assert np.array_equal(history.objective, one_by_one[:, 0])
    assert np.array_equal(history.optimality_error, one_by_one[:, 1])
    assert np.array_equal(history.constraint_residual, one_by_one[:, 2])
    assert history.consensus_error is None                              # no estimates, nothing to measure


@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("n", [3, 9, 64, 600])
def test_the_stacked_G_and_consensus_errors_are_each_steps_own(d, n):
    # One stacked matmul for every step's G, one norm call for a chunk of steps: the bits of law.G
    # and of np.linalg.norm taken step by step, with small and large swarms (BLAS blocks differ).
    rng = np.random.default_rng(n + d)
    law, K = _law(rng, d, n, 0), 5
    positions, G_hat = rng.normal(size=(K, n, d)) * 6, rng.normal(size=(K, n, d, d))
    G, defined = law.G_of(positions)
    history = history_from_positions(law, positions, G_hat)
    assert defined.all()
    for k in range(K):
        G_k = law.G(positions[k])
        assert np.array_equal(G[k], G_k)
        assert history.consensus_error[k] == (float(np.max(np.linalg.norm(G_hat[k] - G_k, axis=(1, 2))))
                                              / float(np.linalg.norm(G_k)))
    chunked = consensus_errors_of(G, defined, G_hat, chunk=2)
    assert np.array_equal(chunked, history.consensus_error)


def test_a_placement_with_a_sensor_on_the_target_raises_as_one_step_does():
    rng = np.random.default_rng(3)
    law = _law(rng, 3, 6, 0)
    positions = rng.normal(size=(5, 6, 3)) * 4
    positions[3, 2] = law.p
    with pytest.raises(PlacementError, match="at the target"):
        law.measures(positions[3])
    with pytest.raises(PlacementError, match="at the target"):
        history_from_positions(law, positions)
    G, defined = law.G_of(positions)
    assert defined.tolist() == [True, True, True, False, True]
    assert np.isnan(G[3]).all() and np.array_equal(G[4], law.G(positions[4]))


@pytest.mark.parametrize("seed", range(6))
def test_fault_history_is_survivor_measures_step_by_step(seed):
    rng = np.random.default_rng(100 + seed)
    d, n, K = 3 if seed % 2 else 2, int(rng.integers(4, 20)), int(rng.integers(2, 40))
    law = _law(rng, d, n, seed)
    positions, G_hat = rng.normal(size=(K, n, d)) * 5, rng.normal(size=(K, n, d, d))
    alive = rng.random((K, n)) < 0.75
    alive[:, :d] = True  # as many survivors as dimensions at least
    alive[: K // 2] = True  # a run of steps with everyone
    history = fault_history(law, positions, G_hat, alive)
    for k in range(K):
        objective, error, v_e, G = survivor_measures(law, positions[k], alive[k])
        assert (history.objective[k], history.optimality_error[k], history.constraint_residual[k]) == (
            objective, error, v_e)
        assert history.consensus_error[k] == survivor_spread(G_hat[k], G, alive[k])


@pytest.mark.parametrize("seed", range(4))
def test_consensus_errors_are_the_step_by_step_ones_nan_where_undefined(seed):
    rng = np.random.default_rng(200 + seed)
    d, n, K = 2 + seed % 2, 8, 12
    law = _law(rng, d, n, 0)
    positions, G_hat = rng.normal(size=(K, n, d)) * 4, rng.normal(size=(K, n, d, d))
    positions[5, 1] = law.p
    got = consensus_errors(History(positions, np.zeros(K), np.zeros(K), np.zeros(K), G_hat), law)
    for k in range(K):
        if k == 5:
            assert np.isnan(got[k])
            continue
        G = law.G(positions[k])
        assert got[k] == float(np.max(np.linalg.norm(G_hat[k] - G, axis=(1, 2)))) / float(np.linalg.norm(G))


def test_the_live_folder_bytes_are_the_collectors_traffic_of_every_slice():
    rng = np.random.default_rng(7)
    steps, n = 150, 5
    collector = Collector.__new__(Collector)  # only what traffic() reads
    collector._traffic_at, collector._width = 2, 4
    collector.seen = rng.random((steps + 1, n)) < 0.9
    collector.rows = np.full((steps + 1, n, 4), np.nan)
    collector.rows[:, :, 2:] = np.cumsum(rng.integers(0, 50_000, (steps + 1, n, 2)), axis=0)
    collector.rows[~collector.seen] = np.nan
    live = LiveFolder.__new__(LiveFolder)
    live.collector, live._bytes_total = collector, 0
    first = 0
    while first <= steps:
        last = min(steps, first + int(rng.integers(0, 30)))
        expected = collector.traffic(last + 1)[1][first:]
        got = live._bytes(first, last)
        assert got.dtype == np.int64 and np.array_equal(got, expected)
        first = last + 1


@pytest.mark.parametrize("d", [2, 3])
def test_the_kept_bearing_gives_the_bits_of_the_module_functions(d):
    rng = np.random.default_rng(9 + d)
    law = _law(rng, d, 6, 1)
    own = law.local(2)
    s = tuple(float(v) for v in rng.normal(size=d) * 4)
    for _ in range(20):
        G = [float(v) for v in rng.normal(size=d * d) * 10]
        phi = own.phi(s)  # keeps the bearing of s ...
        assert phi == local.phi(s, own.p, own.c_i)
        f_I = local.grad_V_I_floats(s, own.p, own.c_i, G)
        f_E = law.potential.grad_one_floats(2, s)
        moved = tuple(a - own.h * (own.k_I * b + own.k_E * e) for a, b, e in zip(s, f_I, f_E))
        s_next = own.move(s, G)  # ... which the move from s uses
        assert s_next == moved
        s = s_next
