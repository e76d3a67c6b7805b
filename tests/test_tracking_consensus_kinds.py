"""tracking.consensus = "measurements" | "hybrid" | "information_weighted" | "squared_ranges" | "common_point": the
filters against theory and the central EKF."""

import numpy as np
import pytest

from consensus.network.graphs import build_graph
from consensus.problem.law import Law
from consensus.tracking.central import Still, run_tracking
from consensus.tracking.ekf import nees
from consensus.tracking.fusion import run_consensus_tracking
from consensus.tracking.infofilter import contribution_i
from consensus.tracking.motion import PaperPath, Static
from consensus.tracking.ranging import noise_draws
from consensus.tracking.weighted import CONSENSUS_KINDS, hybrid_fuse_i, weighted_contribution_i, weighted_fuse_i
from consensus.vectorized import run_consensus_tracking as vectorized_run
from scenarios import ScenarioError, load_scenario
from agents.engines.reference_tracking import run_tracking_reference
from swarm_util import bad_start, chi2_ppf

SIGMA = 3.0
TARGET = np.array([1.0, 2.0, 0.0])
TETRA = np.array([1.0, 2.0, 3.0]) + 10.0 / np.sqrt(3.0) * np.array(
    [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
RING = TARGET * [1, 1, 0] + np.column_stack(
    [12 * np.cos(np.arange(8) * np.pi / 4), 12 * np.sin(np.arange(8) * np.pi / 4), np.full(8, 10.0)])


def test_the_weighted_update_by_hand():
    # one sensor in 1D of n = 2: Omega = 1 / 0.5 = 2, U = 4, y = 2, x = 1: v = [2/2 + 4, 2 * 1 / 2 + 2]
    v = weighted_contribution_i([1.0], [[0.5]], [4.0, 2.0], 2)
    assert v.tolist() == [5.0, 3.0]
    # both sensors hold v exactly: Omega+ = 2 * 5 = 10 = Omega + 2 U, x+ = (2 * 3) / 10
    x, P = weighted_fuse_i([1.0], [[0.5]], v, 2)
    assert P[0, 0] == pytest.approx(0.1, abs=1e-15) and x[0] == pytest.approx(0.6, abs=1e-15)
    # the hybrid block: [Omega | Omega x | U | y], fused as Omega_bar + n U_bar
    xh, Ph = hybrid_fuse_i([1.0], [[0.5]], [2.0, 2.0, 4.0, 2.0], 2)
    assert Ph[0, 0] == pytest.approx(0.1, abs=1e-15) and xh[0] == pytest.approx(0.6, abs=1e-15)


@pytest.mark.parametrize("kind", [k for k in CONSENSUS_KINDS if k not in ("squared_ranges", "common_point_shared")])
def test_complete_graph_gives_every_sensor_the_central_ekf(kind):
    """One Metropolis round on a complete graph is the exact average, and every prior is the same:
    each sensor's filter is filterpy's central EKF to round-off (the prior counted once).
    ("common_point_shared" adds the linearisation's error as noise on purpose: tested below.)"""
    n, K = 4, 30
    law = Law(p=TARGET, c=np.full(n, 1 / SIGMA))
    z = noise_draws(3, n, K)
    args = (TETRA, PaperPath((1.0, 2.0, 3.0)), z, np.full(n, SIGMA), np.array([3.0, 0.0, 4.0]), 9.0 * np.eye(3))
    rec = run_consensus_tracking(law, TETRA, build_graph("complete", n, seed=0), *args[1:], dt=0.1, q=2.0,
                                 moving=False, consensus=kind)
    central = run_tracking(law, *args, dt=0.1, q=2.0, mover=Still())
    assert rec.failure == ""
    for i in range(n):
        np.testing.assert_allclose(rec.sensor_estimate[:, i], central.estimate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(rec.sensor_P[:, i], central.P, rtol=1e-9, atol=1e-12)


def test_hybrid_with_omega_n_is_the_information_weighted_filter_to_round_off():
    sc = load_scenario("consensus-tracking-cycle8", ["tracking.duration=3", "network.rounds_per_step=3"])
    runs = {kind: run_tracking_reference(load_scenario("consensus-tracking-cycle8", [
        "tracking.duration=3", "network.rounds_per_step=3", f"tracking.consensus={kind}"])).records["moving"]
        for kind in ("hybrid", "information_weighted", "measurements")}
    assert sc.n == 8
    a, b, m = runs["hybrid"], runs["information_weighted"], runs["measurements"]
    np.testing.assert_allclose(a.sensor_estimate, b.sensor_estimate, rtol=0, atol=1e-8)
    assert np.abs(a.sensor_estimate - m.sensor_estimate).max() > 1e-3   # a different filter from CM


@pytest.mark.parametrize("estimator", ["dac", "flow"])
@pytest.mark.parametrize("kind", ["hybrid", "information_weighted"])
def test_vectorized_is_the_reference_bit_for_bit(estimator, kind):
    sc = load_scenario("consensus-tracking-cycle8", ["tracking.duration=1.5", f"tracking.consensus={kind}",
                                                     f"network.estimator={estimator}", "network.rounds_per_step=2"])
    a = run_tracking_reference(sc).records["moving"]
    b = run_tracking_reference(sc, consensus_run=vectorized_run).records["moving"]
    for name in ("sensor_estimate", "sensor_P", "positions", "G_hat", "estimate"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_the_key_resolves_and_bad_values_name_it():
    sc = load_scenario("consensus-tracking-cycle8")
    assert sc["tracking"]["consensus"] in CONSENSUS_KINDS
    with pytest.raises(ScenarioError, match=r"^tracking.consensus"):
        load_scenario("consensus-tracking-cycle8", ["tracking.consensus=covariance"])
    with pytest.raises(ScenarioError, match=r"^tracking.consensus: only with tracking.fusion = 'consensus'"):
        load_scenario("paper-tracking", ["tracking.consensus=hybrid"])
    assert "consensus" not in load_scenario("paper-tracking")["tracking"]   # central runs: nothing new


# ---------------------------------------------------------------- consistency (static target, Monte Carlo)

def _static_nees(kind, rounds, N=30, K=40):
    n = len(RING)
    law, P0 = Law(p=TARGET, c=np.full(n, 1 / SIGMA)), 4.0 * np.eye(3)
    graph = build_graph("cycle", n, seed=0)
    out = []
    for seed in range(N):
        start = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
        x0 = TARGET + np.linalg.cholesky(P0) @ start.standard_normal(3)
        rec = run_consensus_tracking(law, RING, graph, Static(tuple(TARGET)), noise_draws(seed, n, K),
                                     np.full(n, SIGMA), x0, P0, dt=0.1, q=0.0, rounds_per_step=rounds,
                                     moving=False, consensus=kind)
        assert rec.failure == ""
        e = rec.sensor_estimate[-1] - rec.truth[-1]
        out.append([nees(e[i], rec.sensor_P[-1, i]) for i in range(n)])
    return np.array(out)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hybrid", "information_weighted", "squared_ranges", "common_point"])
@pytest.mark.parametrize("rounds", [3])
def test_every_sensors_filter_is_consistent_on_a_static_target(kind, rounds):
    # the mean of N independent chi-square(3) NEES values lies in its 95 % band for every sensor
    stats = _static_nees(kind, rounds)
    lo, hi = chi2_ppf([0.025, 0.975], len(stats) * 3) / len(stats)
    means = stats.mean(axis=0)
    assert ((lo < means) & (means < hi)).all(), (lo, means, hi)


def test_contribution_of_the_information_weighted_filter_adds_the_prior_over_n():
    c = contribution_i([1.0, 2.0, 0.0], [10.0, 0.0, 10.0], 15.0, SIGMA)
    P = np.diag([4.0, 2.0, 1.0])
    v = weighted_contribution_i([1.0, 2.0, 0.0], P, c, 8)
    omega = np.linalg.inv(P)
    np.testing.assert_allclose(v[:9], omega.ravel() / 8 + c[:9], rtol=1e-15)
    np.testing.assert_allclose(v[9:], omega @ [1.0, 2.0, 0.0] / 8 + c[9:], rtol=1e-15)


# ---------------------------------------------------------------- against the central EKF (the summary's ratios)

def _ratios(name, sets, kind):
    """Return (RMSE of the mean estimate, worst sensor's RMSE) / the central EKF's, on the vectorized runners."""
    from consensus.tracking.metrics import per_sensor_rmse
    from consensus.vectorized import run_tracking as vectorized_central

    sc = load_scenario(name, [*sets, "tracking.fusion=consensus", f"tracking.consensus={kind}"])
    result = run_tracking_reference(sc, run=vectorized_central, consensus_run=vectorized_run)
    own, central = result.records["moving"], result.records["central"]
    assert own.failure == "", own.failure
    rmse_c = np.sqrt(np.mean(np.sum((central.estimate - central.truth) ** 2, axis=1)))
    rmse = np.sqrt(np.mean(np.sum((own.estimate - own.truth) ** 2, axis=1)))
    assert result.extra["tracking"]["rmse_ratio_to_central"] == pytest.approx(rmse / rmse_c, rel=1e-12)
    return rmse / rmse_c, max(per_sensor_rmse(own)) / rmse_c


@pytest.mark.slow
@pytest.mark.parametrize("kind", CONSENSUS_KINDS)
@pytest.mark.parametrize("name, sets", [("paper-tracking", ["network.graph=cycle"]),
                                        ("consensus-tracking-cycle8", []),
                                        ("consensus-tracking-cycle8", ["network.rounds_per_step=3"])],
                         ids=["paper-cycle3", "cycle8-m4", "cycle8-m3"])
def test_within_1_10_of_the_central_ekf_and_the_worst_sensor_within_1_25(name, sets, kind):
    mean, worst = _ratios(name, sets, kind)
    assert mean <= 1.10 and worst <= 1.25, (mean, worst)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind, mean_bound, worst_bound", [(None, 1.10, 1.25), ("squared_ranges", 1.13, 1.25),
                                                           ("information_weighted", 1.25, 1.33)],
                         ids=["default", "squared_ranges", "information_weighted"])
def test_bad_starts_stay_near_the_central_ekf(seed, kind, mean_bound, worst_bound):
    # The 8-sensor cycle, 3 rounds a step, clustered 25 m from a target circling the origin, from three
    # directions and two target paths. The default "common_point" (every range linearised about the
    # sensor's consensus average of the priors) is held to the targets themselves, 1.10 x the central EKF's
    # RMSE for the mean estimate and 1.25 x for the worst sensor (measured over the 36 starts of seeds 0-5,
    # docs/tracking.md: at most 1.086 x and 1.215 x). The others, measured the same way, miss the targets on
    # some starts: "squared_ranges" (every range linearised about the fusing sensor's own prior) at most
    # 1.122 x and 1.244 x, "information_weighted" 1.245 x and 1.327 x (consensus on measurements: up to 2.17 x
    # and 2.60 x); their bounds are the measured maxima rounded up (the runs are deterministic).
    kind = kind or load_scenario("consensus-tracking-cycle8")["tracking"]["consensus"]
    for th, radius, omega in [(0, 12.0, 0.15), (120, 12.0, 0.15), (240, 8.0, -0.2)]:
        mean, worst = _ratios("consensus-tracking-cycle8", bad_start(th, radius, omega, seed), kind)
        assert mean <= mean_bound and worst <= worst_bound, (th, radius, omega, mean, worst)


def test_the_shared_linearisation_error_is_the_dense_noise_by_sherman_morrison():
    # n squared-range pseudo-measurements a_j = |x|^2 - 2 s_j . x of weights w_j about x_bar: H_j =
    # 2 (x_bar - s_j)^T; the dropped |x - x_bar|^2, common to all, adds omega 1 1^T to diag(1 / w_j),
    # omega = 2 tr(P_bar^2). Dense: U = H^T W^-1 H, y = H^T W^-1 (a - h(x_bar) + H x_bar).
    from consensus.tracking.weighted import shared_error_pair, squared_information

    rng = np.random.default_rng(11)
    n, d = 6, 3
    s, w, a = rng.uniform(-30, 30, (n, d)), rng.uniform(1e-4, 1e-3, n), rng.uniform(100, 900, n)
    x_bar = rng.uniform(-5, 5, d)
    A = rng.standard_normal((d, d))
    P_bar = A @ A.T + np.eye(d)
    sums = np.concatenate([[w.sum()], w @ s, np.einsum("j,ja,jb->ab", w, s, s).ravel(), [w @ a], (w * a) @ s])
    U, y = shared_error_pair(*squared_information(x_bar, sums), x_bar, P_bar, sums)
    H = 2.0 * (x_bar - s)
    W = np.diag(1.0 / w) + 2.0 * np.trace(P_bar @ P_bar) * np.ones((n, n))
    h = x_bar @ x_bar - 2.0 * s @ x_bar
    np.testing.assert_allclose(U, H.T @ np.linalg.solve(W, H), rtol=1e-9)
    np.testing.assert_allclose(y, H.T @ np.linalg.solve(W, a - h + H @ x_bar), rtol=1e-9)
    # and it only ever removes information: U - U_shared is positive semidefinite, of rank one
    U0, _ = squared_information(x_bar, sums)
    assert np.linalg.matrix_rank(U0 - U, tol=1e-9 * np.abs(U0).max()) == 1
    assert np.linalg.eigvalsh(U0 - U).min() > -1e-9 * np.abs(U0).max()


@pytest.mark.slow
def test_the_shared_linearisation_error_halves_the_overconfidence_of_a_bad_start():
    # The start 240 deg, r = 12 m with the velocity state, seeds 0-17, every sensor's 18-run average NEES
    # at each step after the first 10 against chi2(54) / 18 (band 1.98-4.23). Measured: "common_point"
    # 20-22 % of the steps above the band, "common_point_shared" 11-12 %, the mean estimate's RMSE
    # 1.028 x and 0.962 x the central EKF's (docs/tracking.md).
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from consensus_tracking_study import SKIP, nees_series
    from tracking_consistency import share_in_band

    from consensus.vectorized import run_tracking as vectorized_central

    def rmse(x, truth):
        return float(np.sqrt(np.mean(np.sum((x - truth) ** 2, axis=1))))

    above, ratio = {}, {}
    for kind in ("common_point", "common_point_shared"):
        nees, ratios = [], []
        for seed in range(18):
            sc = load_scenario("consensus-tracking-cycle8", [
                *bad_start(240, 12.0, 0.15, seed), "tracking.process_model=constant_velocity",
                "tracking.process_noise=lag_matched", f"tracking.consensus={kind}"])
            rec = run_tracking_reference(sc, run=vectorized_central, consensus_run=vectorized_run).records
            own, central = rec["moving"], rec["central"]
            assert own.failure == ""
            nees.append([nees_series(own.sensor_estimate[:, i], own.sensor_P[:, i], own.truth)[SKIP:]
                         for i in range(sc.n)])
            ratios.append(rmse(own.estimate, own.truth) / rmse(central.estimate, central.truth))
        nees = np.swapaxes(np.array(nees), 0, 1)                  # (sensors, runs, steps)
        above[kind] = [share_in_band(x, 3)[2] for x in nees]
        ratio[kind] = float(np.mean(ratios))
    assert min(above["common_point"]) > 0.18 and max(above["common_point_shared"]) < 0.14, above
    assert ratio["common_point_shared"] < ratio["common_point"], ratio
