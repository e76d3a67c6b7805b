"""tracking.process_model: the constant-velocity (white-noise acceleration) model of the filters.

F and Q against the textbook's matrices (by hand and by Van Loan's integral), the predict
against F P F^T + Q and filterpy, the range information padded into the state, the default
noise intensity by hand, the schema's one-line errors, the Monte-Carlo NEES of the central
EKF and of the default consensus filter on a target that truly follows the model and on the
shipped scenarios, and a start that the velocity state must not carry to the ranges' mirror
solution.
"""

import functools
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from consensus.network.graphs import build_graph
from consensus.problem.law import Law
from consensus.tracking.central import Still, noise_draws, run_tracking
from consensus.tracking.ekf import ekf_predict, ekf_update, nees
from consensus.tracking.infofilter import contribution_i, predict_i
from consensus.tracking.process import noise, predict_covariance, start_state, transition
from consensus.tracking.weighted import block_size
from consensus.vectorized import run_consensus_tracking
from scenarios import ScenarioError, load_scenario
from scenarios.process_schema import STILL_AXIS_VARIANCE
from scenarios.tracking_schema import lag_matched_noise
from swarm_util import bad_start, chi2_ppf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

CV = "constant_velocity"


def test_F_and_Q_are_the_textbook_matrices_by_hand():
    dt, q = 0.4, (1.5, 0.2)
    F = transition(2, dt, CV)
    np.testing.assert_array_equal(F, [[1, 0, 0.4, 0], [0, 1, 0, 0.4], [0, 0, 1, 0], [0, 0, 0, 1]])
    Q = noise(2, dt, q, CV)
    # per axis q [[dt^3/3, dt^2/2], [dt^2/2, dt]] (Bar-Shalom et al., eq. 6.2.3-8): 0.064/3, 0.08, 0.4
    expected = np.zeros((4, 4))
    for a, qa in enumerate(q):
        expected[np.ix_([a, a + 2], [a, a + 2])] = qa * np.array([[0.064 / 3, 0.08], [0.08, 0.4]])
    np.testing.assert_allclose(Q, expected, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(transition(3, dt), np.eye(3))          # the random walk
    np.testing.assert_array_equal(noise(3, dt, 2.0), 0.8 * np.eye(3))


def test_Q_is_the_integral_of_the_white_acceleration_van_loan():
    # Q = int_0^dt e^{A t} G Qc G^T e^{A^T t} dt for p' = v, v' = a (Van Loan, IEEE TAC 23(3), 1978)
    d, dt, q = 3, 0.7, np.array([0.3, 2.0, 0.05])
    A = np.zeros((2 * d, 2 * d))
    A[:d, d:] = np.eye(d)
    GQG = np.zeros((2 * d, 2 * d))
    GQG[d:, d:] = np.diag(q)
    M = expm(np.block([[-A, GQG], [np.zeros_like(A), A.T]]) * dt)
    F = M[2 * d:, 2 * d:].T
    np.testing.assert_allclose(F, transition(d, dt, CV), atol=1e-14)
    np.testing.assert_allclose(F @ M[:2 * d, 2 * d:], noise(d, dt, q, CV), rtol=1e-12, atol=1e-15)


def test_the_predict_is_F_P_Ft_plus_Q_and_filterpys():
    rng = np.random.default_rng(3)
    B = rng.standard_normal((6, 6))
    P, x = B @ B.T + np.eye(6), rng.standard_normal(6)
    F, Q = transition(3, 0.1, CV), noise(3, 0.1, 0.7, CV)
    xp, Pp = predict_i(x, P, dt=0.1, q=0.7, model=CV)
    np.testing.assert_allclose(Pp, F @ P @ F.T + Q, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(xp, F @ x, rtol=1e-15)
    xf, Pf = ekf_predict(x, P, dt=0.1, q=0.7, model=CV)
    np.testing.assert_allclose(Pf, Pp, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(xf, xp, rtol=1e-15)
    # the random walk keeps its bits: P + (q dt) I
    np.testing.assert_array_equal(predict_i(x[:3], P[:3, :3], dt=0.1, q=4.0)[1], P[:3, :3] + 0.4 * np.eye(3))
    np.testing.assert_array_equal(predict_covariance(P[:3, :3], 0.1, 4.0), P[:3, :3] + 0.4 * np.eye(3))


def test_the_range_information_sits_in_the_position_block():
    x = np.array([1.0, 2.0, 0.0, 0.5, -0.3, 0.1])
    s, m, sigma = np.array([10.0, 0.0, 10.0]), 15.0, 3.0
    c, c_pos = contribution_i(x, s, m, sigma), contribution_i(x[:3], s, m, sigma)
    U, y = c[:36].reshape(6, 6), c[36:]
    np.testing.assert_array_equal(U[:3, :3].ravel(), c_pos[:9])
    np.testing.assert_array_equal(y[:3], c_pos[9:])
    assert not U[3:].any() and not U[:, 3:].any() and not y[3:].any()
    # the EKF update moves the velocity only through its correlation with the position
    P = np.eye(6)
    x1, P1 = ekf_update(x, P, s[None], [m], [sigma])
    np.testing.assert_array_equal(x1[3:], x[3:])
    np.testing.assert_array_equal(P1[3:, 3:], np.eye(3))
    assert block_size(3, "measurements", CV) == 42 and block_size(3, "common_point", CV) == 42 + 17
    assert block_size(3, "common_point") == 29


def test_the_default_noise_and_velocity_covariance_by_hand():
    t = load_scenario("paper-tracking", ["tracking.process_model=constant_velocity",
                                         "tracking.process_noise=lag_matched"])["tracking"]
    # RMS accelerations over the 400 samples (whole periods): 0, 10 (pi/5)^2 / sqrt 2, 3 (pi/20)^2 / sqrt 2
    a = [0.0, 10 * (np.pi / 5) ** 2 / np.sqrt(2), 3 * (np.pi / 20) ** 2 / np.sqrt(2)]
    expected = [2 ** 1.2 * v ** 1.6 * (9.0 * 0.1) ** 0.2 for v in a]
    np.testing.assert_allclose(t["process_noise"], expected, rtol=1e-9)
    assert lag_matched_noise(a[1], 9.0, 0.1) == pytest.approx(expected[1], rel=1e-12)
    # the largest speed along each axis: 0.5, 2 pi (t = 0), 3 pi / 20 (t = 20 s)
    np.testing.assert_allclose(np.diag(t["initial_velocity_covariance"]),
                               [0.25, 4 * np.pi ** 2, (3 * np.pi / 20) ** 2], rtol=1e-9)
    t = load_scenario("paper-tracking", ["tracking.process_model=constant_velocity", "tracking.process_noise=2.5",
                                         "tracking.initial_velocity_covariance=4.0"])["tracking"]
    assert t["process_noise"] == 2.5 and t["initial_velocity_covariance"] == 4.0
    assert load_scenario("paper-tracking", ["tracking.process_model=random_walk"])["tracking"]["process_noise"] == 4.0
    assert load_scenario("paper-tracking", ["tracking.process_model=random_walk", "tracking.process_noise=1.0"])[
        "tracking"]["process_noise"] == 1.0


def test_an_axis_the_target_does_not_move_along_starts_with_its_velocity_known():
    # The circle of consensus-tracking-cycle8 (radius 12 m at 0.15 rad/s, constant height): the largest
    # speed is 12 x 0.15 = 1.8 m/s along y (at t = 0), along x the largest 1.8 |sin(0.015 k)| of the 600
    # samples, none along z.
    t = load_scenario("consensus-tracking-cycle8",
                      [f"tracking.process_model={CV}", "tracking.process_noise=lag_matched"])["tracking"]
    v_x = 1.8 * np.abs(np.sin(0.015 * np.arange(600))).max()
    np.testing.assert_allclose(np.diag(t["initial_velocity_covariance"]), [v_x ** 2, 1.8 ** 2, 1e-4], rtol=1e-9)
    assert STILL_AXIS_VARIANCE == 1e-4 and t["process_noise"][2] == 0.0


@pytest.mark.parametrize("sets, message", [
    (["tracking.process_model=nearly_constant"], r"^tracking.process_model: "),
    (["tracking.initial_velocity_covariance=1.0"],
     r"^tracking.initial_velocity_covariance: only with tracking.process_model = 'constant_velocity'$"),
    ([f"tracking.process_model={CV}", "tracking.process_noise=[1.0, -1.0, 0.0]"],
     r"^tracking.process_noise\[1\]: expected a number >= 0"),
    ([f"tracking.process_model={CV}", "tracking.process_noise=[1.0, 1.0]"],
     r"^tracking.process_noise: expected 3 numbers, got 2$"),
    ([f"tracking.process_model={CV}", "tracking.initial_velocity_covariance=-1.0"],
     r"^tracking.initial_velocity_covariance: "),
])
def test_bad_process_model_keys_are_one_line_errors_naming_the_key(sets, message):
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario("paper-tracking", ["tracking.process_model=random_walk", *sets])
    assert "\n" not in str(info.value)


# ------------------------------------------------------------- consistency on a truly constant-velocity target

class _Samples:
    """A target whose positions at t_k = k dt are given."""

    def __init__(self, p, dt):
        self.p, self.dt = p, dt

    def position(self, t):
        return self.p[int(round(t / self.dt))].copy()


RING = np.array([[30 * np.cos(a), 30 * np.sin(a), 10.0] for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)])
SIGMA, DT, Q_CV, K = 3.0, 0.1, 0.5, 60


def _truth(seed, x0, P0):
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(99,)))
    F, Q = transition(3, DT, CV), noise(3, DT, Q_CV, CV)
    x = x0 + np.linalg.cholesky(P0) @ rng.standard_normal(6)
    out = []
    for _ in range(K):
        out.append(x[:3].copy())
        x = F @ x + np.linalg.cholesky(Q) @ rng.standard_normal(6)
    return np.array(out)


def _monte_carlo(N, consensus):
    x0, P0 = start_state([0.0, 0.0, 0.0], 4.0 * np.eye(3), 1.0 * np.eye(3), CV)
    law, graph, out = Law(p=x0[:3], c=np.full(8, 1 / SIGMA)), build_graph("cycle", 8, seed=0), []
    for seed in range(N):
        motion = _Samples(_truth(seed, x0, P0), DT)
        z, sigmas = noise_draws(seed, 8, K), np.full(8, SIGMA)
        if consensus:
            rec = run_consensus_tracking(law, RING, graph, motion, z, sigmas, x0, P0, dt=DT, q=Q_CV,
                                         rounds_per_step=3, moving=False, consensus="common_point", model=CV)
            x, P = rec.sensor_estimate, rec.sensor_P
        else:
            rec = run_tracking(law, RING, motion, z, sigmas, x0, P0, dt=DT, q=Q_CV, mover=Still(), model=CV)
            x, P = rec.estimate[:, None], rec.P[:, None]
        assert rec.failure == ""
        out.append([[nees(x[k, i] - rec.truth[k], P[k, i]) for i in range(x.shape[1])] for k in (20, K - 1)])
    return np.array(out)       # (N, 2 steps, sensors)


def test_the_central_ekf_is_consistent_on_a_constant_velocity_target():
    stats = _monte_carlo(40, consensus=False)
    lo, hi = chi2_ppf([0.025, 0.975], 40 * 3) / 40
    means = stats.mean(axis=0)
    assert ((lo < means) & (means < hi)).all(), (lo, means, hi)


@functools.lru_cache(maxsize=1)
def _consensus_stats():
    return _monte_carlo(40, consensus=True)


@pytest.mark.slow
def test_the_default_consensus_filter_is_consistent_early_on_a_constant_velocity_target():
    lo, hi = chi2_ppf([0.025, 0.975], 40 * 3) / 40
    means = _consensus_stats().mean(axis=0)[0]          # step 20
    assert ((lo < means) & (means < hi)).all(), (lo, means, hi)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="with a velocity state the dynamic averages' stale information makes the "
                                       "consensus filters overconfident later in the run (docs/tracking.md)")
def test_the_default_consensus_filter_is_consistent_late_on_a_constant_velocity_target():
    lo, hi = chi2_ppf([0.025, 0.975], 40 * 3) / 40
    means = _consensus_stats().mean(axis=0)[1]          # step 59
    assert ((lo < means) & (means < hi)).all(), (lo, means, hi)


# ------------------------------------------------------------------------------- the shipped scenarios

def _central(name, sets):
    from agents.engines.reference_tracking import run_tracking_reference
    from consensus.vectorized import run_consensus_tracking as consensus_run, run_tracking as central_run

    sc = load_scenario(name, [*sets, "tracking.compare_stationary=false"])
    return sc, run_tracking_reference(sc, run=central_run, consensus_run=consensus_run).records


def _mean_nees(x, P, truth, skip=10):
    e = (x - truth)[skip:]
    return float(np.mean(np.einsum("ka,ka->k", e, np.linalg.solve(P[skip:], e[..., None])[..., 0])))


def _rmse(x, truth):
    return float(np.sqrt(np.mean(np.sum((x - truth) ** 2, axis=1))))


@pytest.mark.slow
def test_paper_tracking_is_nearer_consistency_with_the_velocity_state():
    assert load_scenario("paper-tracking")["tracking"]["process_model"] == "random_walk"    # the paper's model
    # seeds 0-5, central EKF: the mean over the seeds of the time-averaged NEES is near d = 3 with the
    # velocity state, well over it with the random walk (q = 4, the scenario's model)
    cv, rw = [], []
    for seed in range(6):
        for out, sets in ((cv, [f"tracking.process_model={CV}", "tracking.process_noise=lag_matched"]), (rw, [])):
            _, rec = _central("paper-tracking", [f"seed={seed}", *sets])
            m = rec["moving"]
            out.append((_mean_nees(m.estimate, m.P, m.truth), _rmse(m.estimate, m.truth)))
    cv, rw = np.array(cv), np.array(rw)
    lo, hi = chi2_ppf([0.025, 0.975], 6 * 390 * 3) / (6 * 390)      # 6 runs x 390 steps, as if independent
    assert rw[:, 0].mean() > hi
    assert abs(cv[:, 0].mean() - 3.0) < abs(rw[:, 0].mean() - 3.0) / 2
    assert (cv[:, 1] < rw[:, 1]).all()                                # a lower RMSE on every seed


@pytest.mark.slow
@pytest.mark.parametrize("name, sets", [
    ("paper-tracking", ["network.graph=cycle", f"tracking.process_model={CV}", "tracking.process_noise=lag_matched"]),
    ("consensus-tracking-cycle8", [f"tracking.process_model={CV}", "tracking.process_noise=lag_matched"]),
    ("consensus-tracking-cycle8", [f"tracking.process_model={CV}", "tracking.process_noise=lag_matched",
                                   "network.rounds_per_step=3"])])
def test_the_default_consensus_filter_keeps_its_rmse_targets_with_the_velocity_state(name, sets):
    sc, rec = _central(name, [*sets, "tracking.fusion=consensus"])
    own, central = rec["moving"], rec["central"]
    assert own.failure == "" and sc["tracking"]["consensus"] == "common_point"
    base = _rmse(central.estimate, central.truth)
    assert _rmse(own.estimate, own.truth) <= 1.10 * base
    worst = max(_rmse(own.sensor_estimate[:, i], own.truth) for i in range(sc.n))
    assert worst <= 1.25 * base


@pytest.mark.slow
@pytest.mark.parametrize("name, sets", [("paper-tracking", ["network.graph=cycle"]),
                                        ("consensus-tracking-cycle8", []),
                                        ("consensus-tracking-cycle8", ["network.rounds_per_step=3"])],
                         ids=["paper-cycle3", "cycle8-m4", "cycle8-m3"])
def test_with_the_velocity_state_every_sensors_nees_is_in_the_95_percent_band(name, sets):
    # The Monte-Carlo test (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4.2): seeds 0-5, and at every step
    # after the first 10 the 6-run average NEES of a consistent filter is chi2(6 x 3) / 6 distributed, so
    # about 95 % of the steps lie in its two-sided 95 % band. (One run's time average is no test: its
    # steps' errors are correlated, docs/tracking.md.) Measured: the central EKF and every sensor of the
    # default consensus filter 95.4-100 % (constant velocity, lag-matched noise).
    from tracking_consistency import run_case, share_in_band

    central, sensors, dim = run_case(name, sets, CV, 6)
    lo, hi = chi2_ppf([0.025, 0.975], 6 * 3) / 6
    assert share_in_band(central, dim)[3] == pytest.approx((lo, hi))
    for series in (central, *sensors):
        assert share_in_band(series, dim)[1] >= 0.95


@pytest.mark.slow
def test_the_velocity_state_does_not_drift_to_the_mirror_solution():
    # Sensors clustered at 10 m altitude, 25 m from a target circling at height 0: the ranges have a
    # mirror solution at height 20. On z the lag-matched noise is 0, so a velocity the filter believes
    # in there is never forgotten: with an initial z-velocity variance of 1 m^2/s^2 (the default before
    # STILL_AXIS_VARIANCE) the central EKF of this start (seed 9) coasts through the sensors' plane and
    # ends 20 m high (RMSE 21.2 m, measured); with the velocity known to be 0 on z it stays below it.
    sets = [*bad_start(0, 12.0, 0.15, 9), f"tracking.process_model={CV}", "tracking.process_noise=lag_matched"]
    for cov, crossed in ((None, False), ("[[3.24, 0, 0], [0, 3.24, 0], [0, 0, 1.0]]", True)):
        _, rec = _central("consensus-tracking-cycle8", sets + ([] if cov is None else
                                                               [f"tracking.initial_velocity_covariance={cov}"]))
        m = rec["moving"]
        assert m.failure == "" and len(m.t) == 600
        assert bool(m.estimate[:, 2].max() > 15.0) is crossed, m.estimate[:, 2].max()
        assert bool(abs(m.estimate[-1, 2] - m.truth[-1, 2]) > 10.0) is crossed
        assert bool(_rmse(m.estimate, m.truth) > 10.0) is crossed
