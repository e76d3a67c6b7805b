"""Consensus tracking (tracking.fusion = "consensus"): every sensor its own filter."""

from dataclasses import replace

import numpy as np
import pytest

from consensus.problem import local
from consensus.tracking.fusion import run_consensus_tracking
from consensus.tracking.ekf import nees
from consensus.tracking.metrics import per_sensor_rmse
from consensus.network.graphs import build_graph, local_weights
from consensus.tracking.infofilter import contribution_i, fuse_i, inject, predict_i
from consensus.problem.law import Law
from consensus.tracking.motion import PaperPath, Static
from consensus.problem.placement import PlacementError
from consensus.problem.potentials import Altitude
from consensus.tracking.ranging import measure_range, noise_draws
from consensus.tracking.central import Dac, Still, run_tracking, tracking_metrics
from scenarios import load_scenario
from scenarios.tracking_schema import tracking_spec
from swarm_util import chi2_ppf

SIGMA = 3.0
TARGET = np.array([1.0, 2.0, 0.0])
TETRA = np.array([1.0, 2.0, 3.0]) + 10.0 / np.sqrt(3.0) * np.array(
    [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
#: Eight sensors at 10 m on a ring of radius 12 about TARGET: a good geometry.
RING = TARGET * [1, 1, 0] + np.column_stack(
    [12 * np.cos(np.arange(8) * np.pi / 4), 12 * np.sin(np.arange(8) * np.pi / 4), np.full(8, 10.0)])
S0 = np.array([[-8.0, -6.0, 10.0], [-6.0, -8.0, 10.0], [-9.0, -9.0, 10.0]])
#: Consensus RMSE <= RATIO x the central EKF's; <= STILL x the stationary sensors'.
RATIO, STILL = 1.25, 0.5


def _altitude_law(p, n=3):
    return Law(p=p, c=np.full(n, 1 / SIGMA), potential=Altitude((10.0,) * n), k_I=2000.0, k_E=4.0, h=0.1)


# ---------------------------------------------------------------- exactness

def test_complete_graph_gives_every_sensor_the_central_ekf():
    """On a complete graph one Metropolis round is the exact average: every sensor's filter
    is filterpy's central EKF (an independent implementation), to round-off."""
    n, K = 4, 30
    law = Law(p=TARGET, c=np.full(n, 1 / SIGMA))
    z = noise_draws(3, n, K)
    args = (law, TETRA, PaperPath((1.0, 2.0, 3.0)), z, np.full(n, SIGMA), np.array([3.0, 0.0, 4.0]),
            9.0 * np.eye(3))
    rec = run_consensus_tracking(*args[:1], TETRA, build_graph("complete", n, seed=0), *args[2:],
                                 dt=0.1, q=2.0, moving=False)
    central = run_tracking(*args, dt=0.1, q=2.0, mover=Still())
    assert rec.failure == "" and rec.sensor_estimate.shape == (K, n, 3)
    for i in range(n):
        np.testing.assert_allclose(rec.sensor_estimate[:, i], central.estimate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rec.sensor_P[:, i], central.P, rtol=1e-9, atol=1e-12)


def _agent_loop(law, s0, graph, motion, z, sigmas, x0, P0, dt, q, g_steps, m):
    """What one agent process does, for every sensor: plain floats for the rounds."""
    n, d = s0.shape
    gd = d * d
    degrees = dict(graph.degree())
    weights = [local_weights(i, degrees, graph.neighbors(i)) for i in range(n)]
    s = [tuple(map(float, row)) for row in s0]
    x, P = [np.array(x0)] * n, [np.array(P0)] * n
    phi = [law.local(i).phi(s[i]) for i in range(n)]           # about x0: law.p = x0
    zst = [list(phi[i]) + [0.0] * (gd + d) for i in range(n)]
    c_old = [[0.0] * (gd + d) for _ in range(n)]
    out_x, out_s = [], []
    for k in range(len(z)):
        p = motion.position(k * dt)
        for i in range(n):
            if k:
                x[i], P[i] = predict_i(x[i], P[i], dt=dt, q=q)
            c = contribution_i(x[i], s[i], measure_range(p, s[i], sigmas[i], z[k, i]), sigmas[i])
            zst[i] = zst[i][:gd] + inject(zst[i][gd:], c, c_old[i]).tolist()
            c_old[i] = c.tolist()
        for _ in range(g_steps):
            new_phi = []
            for i in range(n):
                own = replace(law, p=x[i]).local(i)
                s[i] = own.move(s[i], [n * v for v in zst[i][:gd]])
                new_phi.append(own.phi(s[i]))
            for r in range(m):
                sent = [list(v) for v in zst]
                for i in range(n):
                    w_ii, w = weights[i]
                    weighted = [(w[j], sent[j]) for j in sorted(w)]
                    zst[i] = (local.first_round_stacked_floats(sent[i], w_ii, weighted, new_phi[i], phi[i])
                              if r == 0 else local.mix_floats(sent[i], w_ii, weighted))
            phi = new_phi
        for i in range(n):
            x[i], P[i] = fuse_i(x[i], P[i], zst[i][gd:], n)
        out_x.append(np.array(x))
        out_s.append(np.array(s))
    return np.array(out_x), np.array(out_s), np.array([n * np.array(v[:gd]).reshape(d, d) for v in zst])


def test_the_per_sensor_loop_of_an_agent_reproduces_the_runner_bit_for_bit():
    graph = build_graph("path", 3, seed=0)
    x0, P0 = np.array([-4.0, 5.0, 3.0]), 25.0 * np.eye(3)
    law = _altitude_law(x0)
    args = (law, S0, graph, PaperPath((0.0, 0.0, 0.0)), noise_draws(5, 3, 8), np.full(3, SIGMA), x0, P0)
    rec = run_consensus_tracking(*args, dt=0.1, q=4.0, gradient_steps=2, rounds_per_step=2)
    x, s, G_hat = _agent_loop(*args, 0.1, 4.0, 2, 2)
    assert rec.failure == ""
    assert np.array_equal(rec.sensor_estimate, x)
    assert np.array_equal(rec.positions[2::2], s)
    assert np.array_equal(rec.G_hat[-1], G_hat)
    assert not np.array_equal(x[:, 0], x[:, 2])  # the sensors' estimates do differ


def test_flow_is_the_dac_without_faults_up_to_round_off():
    x0 = np.array([-4.0, 5.0, 3.0])
    args = (_altitude_law(x0), S0, build_graph("path", 3, seed=0), PaperPath((0.0, 0.0, 0.0)),
            noise_draws(1, 3, 100), np.full(3, SIGMA), x0, 25.0 * np.eye(3))
    dac = run_consensus_tracking(*args, dt=0.1, q=4.0, rounds_per_step=3)
    flow = run_consensus_tracking(*args, dt=0.1, q=4.0, rounds_per_step=3, estimator="flow")
    np.testing.assert_allclose(flow.sensor_estimate, dac.sensor_estimate, rtol=0, atol=1e-8)
    np.testing.assert_allclose(flow.positions, dac.positions, rtol=0, atol=1e-8)


def test_lost_messages_are_counted_and_flow_keeps_tracking():
    x0 = np.array([-4.0, 5.0, 3.0])
    args = (_altitude_law(x0), S0, build_graph("cycle", 3, seed=0), PaperPath((0.0, 0.0, 0.0)),
            noise_draws(2, 3, 150), np.full(3, SIGMA), x0, 25.0 * np.eye(3))
    clean = run_consensus_tracking(*args, dt=0.1, q=4.0, rounds_per_step=3, estimator="flow")
    lossy = run_consensus_tracking(*args, dt=0.1, q=4.0, rounds_per_step=3, estimator="flow", loss=0.2, seed=7)
    # 150 steps x 3 rounds x 6 directed edges, each lost with probability 0.2
    assert clean.lost == 0 and abs(lossy.lost - 0.2 * 2700) < 4 * np.sqrt(2700 * 0.2 * 0.8)
    assert lossy.failure == "" and not np.array_equal(lossy.sensor_estimate, clean.sensor_estimate)
    assert tracking_metrics(lossy)["rmse"] < 1.5 * tracking_metrics(clean)["rmse"]


def test_record_is_the_mean_of_the_sensors_and_failures_are_kept():
    x0 = np.array([-4.0, 5.0, 3.0])
    rec = run_consensus_tracking(_altitude_law(x0), S0, build_graph("cycle", 3, seed=0),
                                 PaperPath((0.0, 0.0, 0.0)), noise_draws(0, 3, 20), np.full(3, SIGMA), x0,
                                 25.0 * np.eye(3), dt=0.1, q=4.0, gradient_steps=3)
    assert rec.positions.shape == (61, 3, 3) and rec.sensor_steering.shape == (61, 3, 3)
    np.testing.assert_allclose(rec.estimate, rec.sensor_estimate.mean(axis=1), rtol=1e-15)
    np.testing.assert_allclose(rec.P, rec.sensor_P.mean(axis=1), rtol=1e-15)
    np.testing.assert_array_equal(rec.sensor_steering[0], np.tile(x0, (3, 1)))
    # gradient steps of time step k are steered by the prior: the posterior of k - 1
    np.testing.assert_array_equal(rec.sensor_steering[4:7], np.repeat(rec.sensor_estimate[None, 0], 3, axis=0))
    assert rec.alive.all() and rec.departures == {}
    with pytest.raises(PlacementError, match="sensor is at the target"):
        run_consensus_tracking(Law(p=np.zeros(2), c=np.ones(2)), np.array([[1.0, 0.0], [0.0, 1.0]]),
                               build_graph("path", 2, seed=0), Static((0.0, 0.0)), np.zeros((5, 2)),
                               np.ones(2), np.array([1.0, 0.0]), np.eye(2), dt=0.1, q=0.0)
    cut = run_consensus_tracking(_altitude_law(x0), S0, build_graph("path", 3, seed=0),
                                 PaperPath((0.0, 0.0, 0.0)), noise_draws(0, 3, 20), np.full(3, SIGMA), x0,
                                 25.0 * np.eye(3), dt=0.1, q=4.0, estimator="flow", departures={1: 5})
    assert "time step 5" in cut.failure and "disconnected" in cut.failure and len(cut.t) == 5


def test_bad_input_is_refused():
    x0 = np.array([-4.0, 5.0, 3.0])
    args = [_altitude_law(x0), S0, build_graph("path", 3, seed=0), Static((0.0, 0.0, 0.0)),
            np.zeros((4, 3)), np.full(3, SIGMA), x0, np.eye(3)]
    for k, bad, message in ((2, build_graph("path", 4, seed=0), "s0: expected shape"),
                            (4, np.zeros((4, 2)), "z: expected shape"), (6, x0[:2], "x0: expected"),
                            (7, np.full((3, 3), np.nan), "not finite")):
        wrong = list(args)
        wrong[k] = bad
        with pytest.raises(ValueError, match=message):
            run_consensus_tracking(*wrong, dt=0.1, q=1.0)
    with pytest.raises(ValueError, match="rounds_per_step"):
        run_consensus_tracking(*args, dt=0.1, q=1.0, rounds_per_step=0)


# ---------------------------------------------------------------- consistency

def _static_nees(graph, s0, rounds, *, N=30, K=40, fuse=fuse_i, departures=None):
    """Return every sensor's NEES at the last step, shape (N, alive sensors), over N runs."""
    n = len(s0)
    law = Law(p=TARGET, c=np.full(n, 1 / SIGMA))
    P0 = 4.0 * np.eye(3)
    out = []
    for seed in range(N):
        start = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
        x0 = TARGET + np.linalg.cholesky(P0) @ start.standard_normal(3)
        rec = run_consensus_tracking(law, s0, graph, Static(tuple(TARGET)), noise_draws(seed, n, K),
                                     np.full(n, SIGMA), x0, P0, dt=0.1, q=0.0, rounds_per_step=rounds,
                                     moving=False, fuse=fuse, estimator="flow" if departures else "dac",
                                     departures=departures)
        assert rec.failure == ""
        e = rec.sensor_estimate[-1] - rec.truth[-1]
        out.append([nees(e[i], rec.sensor_P[-1, i]) for i in np.flatnonzero(rec.alive[-1])])
    return np.array(out)


def _band(N, dim=3):
    """The 95 % band of the mean of N independent chi-square(dim) NEES values."""
    return chi2_ppf([0.025, 0.975], N * dim) / N


def _double_counting(x, P, info, n):
    """The classic error: n x an average that includes the (shared) prior: P^-1 counted n times."""
    return fuse_i(x, np.asarray(P) / n, info, n)


@pytest.mark.slow
@pytest.mark.parametrize("graph, s0, rounds", [("cycle", RING, 3), ("cycle", RING, 1), ("path", TETRA, 3)],
                         ids=["ring8-cycle-3", "ring8-cycle-1", "tetra-path-3"])
def test_every_sensors_filter_is_consistent_on_a_static_target(graph, s0, rounds):
    stats = _static_nees(build_graph(graph, len(s0), seed=0), s0, rounds)
    lo, hi = _band(len(stats))
    means = stats.mean(axis=0)
    assert ((lo < means) & (means < hi)).all(), (lo, means, hi)


@pytest.mark.slow
def test_a_double_counting_filter_is_caught_by_the_same_band():
    stats = _static_nees(build_graph("cycle", 8, seed=0), RING, 3, fuse=_double_counting)
    assert (stats.mean(axis=0) > _band(len(stats))[1]).all()


@pytest.mark.slow
def test_survivors_stay_consistent_after_a_departure():
    stats = _static_nees(build_graph("cycle", 8, seed=0), RING, 3, departures={3: 20})
    lo, hi = _band(len(stats))
    assert stats.shape == (30, 7)
    assert ((lo < stats.mean(axis=0)) & (stats.mean(axis=0) < hi)).all(), stats.mean(axis=0)


# ---------------------------------------------------------------- the targets

def _runs(name, sets, seed, **extra):
    """Return the consensus, central (dac law, same graph) and stationary records of a scenario."""
    sc = load_scenario(name, [*sets, f"seed={seed}"])
    spec, net = tracking_spec(sc), sc["network"]
    law = sc.law(p=spec.initial_estimate)
    z = noise_draws(sc.seed, sc.n, spec.steps)
    sig = np.array(sc["sensors"]["sigmas"])
    common = dict(dt=spec.dt, q=spec.process_noise, gradient_steps=spec.gradient_steps)
    args = (sc.positions, spec.motion, z, sig, spec.initial_estimate, spec.initial_covariance)
    consensus = run_consensus_tracking(law, sc.positions, sc.graph(), *args[1:], **common,
                                       rounds_per_step=net["rounds_per_step"], weights=net["weights"],
                                       estimator=net["estimator"], **extra)
    central = run_tracking(law, *args, **common, mover=Dac(sc.graph(), net["rounds_per_step"], net["weights"]))
    still = run_tracking(law, *args, **common, mover=Still())
    return consensus, central, still


#: Seeds of the paper scenario: one in the quick suite, all six in the slow one.
SEEDS = [0, *(pytest.param(seed, marks=pytest.mark.slow) for seed in range(1, 6))]


def _check_targets(consensus, central, still):
    assert consensus.failure == ""
    rmse = tracking_metrics(consensus)["rmse"]
    ref, stationary = tracking_metrics(central)["rmse"], tracking_metrics(still)["rmse"]
    per = np.array(per_sensor_rmse(consensus))
    assert rmse <= RATIO * ref and per.max() <= RATIO * ref, (rmse, per, ref)
    assert rmse <= STILL * stationary and per.max() <= STILL * stationary, (per, stationary)


@pytest.mark.parametrize("seed", SEEDS)
def test_paper_scenario_on_a_path_with_3_rounds(seed):
    _check_targets(*_runs("paper-tracking", ["network.graph=path", "network.rounds_per_step=3"], seed))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_shipped_cycle_of_8(seed):
    _check_targets(*_runs("consensus-tracking-cycle8", [], seed))


@pytest.mark.slow
def test_a_crash_on_the_cycle_of_8_leaves_the_survivors_tracking():
    """Sensor 3 leaves at t = 20 s (estimator flow): survivors within 1.5 x the fault-free RMSE."""
    sets = ["network.estimator=flow"]
    free, _, _ = _runs("consensus-tracking-cycle8", sets, 0)
    hit, _, _ = _runs("consensus-tracking-cycle8", sets, 0, departures={3: 200})
    assert hit.failure == "" and hit.departures == {3: 200}
    assert hit.alive[:200].all() and not hit.alive[200:, 3].any() and hit.alive[200:].sum(axis=1).min() == 7
    survivors = np.array([r for i, r in enumerate(per_sensor_rmse(hit)) if i != 3])
    assert survivors.max() <= 1.5 * max(per_sensor_rmse(free))
    assert tracking_metrics(hit)["rmse"] <= 1.5 * tracking_metrics(free)["rmse"]
    after = np.linalg.norm(hit.sensor_estimate[200:] - hit.truth[200:, None], axis=2)[:, hit.alive[-1]]
    before = np.linalg.norm(free.sensor_estimate[200:] - free.truth[200:, None], axis=2)
    assert np.sqrt(np.mean(after ** 2)) <= 1.5 * np.sqrt(np.mean(before ** 2))
    # the dac estimator keeps the mass of the sensor that left: it is what flow is for
    biased, _, _ = _runs("consensus-tracking-cycle8", ["network.estimator=dac"], 0, departures={3: 200})
    assert tracking_metrics(biased)["rmse"] > 1.5 * tracking_metrics(free)["rmse"]
