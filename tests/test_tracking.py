"""The pure tracking math: motions, noise streams, the range EKF and the Algorithm 1 loop."""

from dataclasses import replace

import numpy as np
import pytest

from consensus.estimators.dac import run_distributed
from consensus.tracking.ekf import ekf_predict, ekf_step, ekf_update, nees, range_jacobian, ranges
from consensus.network.graphs import build_graph
from consensus.problem.law import Law, run_all_to_all
from consensus.tracking.motion import Circular, Linear, PaperPath, Static, make_motion
from consensus.problem.placement import PlacementError, local_term
from consensus.problem.potentials import Altitude
from consensus.tracking.central import (
    AllToAll,
    Dac,
    Still,
    measure_range,
    noise_draws,
    noise_stream,
    run_tracking,
    tracking_history,
    true_optimality_error,
)
from swarm_util import chi2_ppf

SIGMA = 3.0
TARGET = np.array([1.0, 2.0, 3.0])
#: A regular tetrahedron of sensors at range 10 about TARGET: an optimal geometry.
TETRA = TARGET + 10.0 / np.sqrt(3.0) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])


# ---------------------------------------------------------------- motions

def test_paper_path_matches_the_paper_formula():
    path = PaperPath((0.0, 0.0, 0.0))
    np.testing.assert_array_equal(path.position(0.0), [0.0, 0.0, 0.0])
    t = 2.5
    expected = [0.5 * t, 10.0 * np.sin(np.pi * t / 5), 3.0 - 3.0 * np.cos(np.pi * t / 20)]
    np.testing.assert_allclose(path.position(t), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(PaperPath((1.0, -2.0, 0.5)).position(t), np.add(expected, [1, -2, 0.5]))


def test_linear_and_static_motions():
    np.testing.assert_allclose(Linear((1.0, 2.0), (0.5, -1.0)).position(4.0), [3.0, -2.0])
    np.testing.assert_array_equal(Static((1.0, 2.0, 3.0)).position(17.0), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("p0", [(3.0, 1.0), (3.0, 1.0, 2.5)])
def test_circular_motion_keeps_radius_and_period(p0):
    center = (1.0, 1.0) + (() if len(p0) == 2 else (0.0,))
    omega = 0.4
    circle = make_motion("circular", p0, center=center, omega=omega)
    for t in (0.0, 1.3, 7.0):
        p = circle.position(t)
        assert np.hypot(p[0] - 1.0, p[1] - 1.0) == pytest.approx(2.0, abs=1e-12)
        if len(p0) == 3:
            assert p[2] == 2.5
    np.testing.assert_allclose(circle.position(2 * np.pi / omega), p0, atol=1e-12)
    # counter-clockwise: a quarter turn from (+2, 0) relative is (0, +2)
    np.testing.assert_allclose(circle.position(np.pi / 2 / omega)[:2], [1.0, 3.0], atol=1e-12)
    assert isinstance(circle, Circular)


# ---------------------------------------------------------------- noise streams

def test_noise_draws_are_each_sensors_own_stream_one_draw_per_step():
    z = noise_draws(11, 3, 50)
    assert z.shape == (50, 3)
    for i in range(3):
        stream = noise_stream(11, i)
        one_by_one = np.array([stream.standard_normal() for _ in range(50)])
        np.testing.assert_array_equal(z[:, i], one_by_one)
        ref = np.random.default_rng(np.random.SeedSequence(11, spawn_key=(i,))).standard_normal(50)
        np.testing.assert_array_equal(z[:, i], ref)
    assert not np.allclose(z[:, 0], z[:, 1])
    assert not np.allclose(noise_draws(12, 3, 50), z)


def test_measure_range_is_distance_plus_scaled_noise():
    p, s_i = np.array([1.0, 2.0, 2.0]), np.array([4.0, 6.0, 2.0])
    assert measure_range(p, s_i, 3.0, 0.0) == 5.0
    assert measure_range(p, s_i, 3.0, -0.5) == 3.5


# ---------------------------------------------------------------- EKF

def test_range_jacobian_matches_central_differences():
    rng = np.random.default_rng(3)
    for dim in (2, 3):
        s = rng.normal(scale=5.0, size=(5, dim))
        p = rng.normal(size=dim)
        H = range_jacobian(p, s)
        eps = 1e-6
        fd = np.column_stack([(ranges(p + eps * e, s) - ranges(p - eps * e, s)) / (2 * eps)
                              for e in np.eye(dim)])
        np.testing.assert_allclose(H, fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(np.linalg.norm(H, axis=1), 1.0, atol=1e-14)


def test_range_jacobian_refuses_an_estimate_on_a_sensor():
    with pytest.raises(PlacementError, match="sensor 1"):
        range_jacobian(np.array([1.0, 1.0]), np.array([[0.0, 0.0], [1.0, 1.0]]))


def test_pure_step_equals_a_persistent_filterpy_filter():
    """The wrapper keeps no state: a loop of ekf_step is filterpy's own filter, to 1e-12."""
    from filterpy.kalman import ExtendedKalmanFilter  # with scipy.stats: half a second to import

    rng = np.random.default_rng(5)
    s = TETRA.copy()
    kf = ExtendedKalmanFilter(dim_x=3, dim_z=4)
    kf.x = np.array([[-2.0], [4.0], [1.0]])
    kf.P = 9.0 * np.eye(3)
    kf.R = SIGMA ** 2 * np.eye(4)
    kf.Q = 0.5 * 0.2 * np.eye(3)
    x, P = kf.x.ravel().copy(), kf.P.copy()
    for k in range(25):
        s = s + rng.normal(scale=0.3, size=s.shape)
        m = ranges(TARGET, s) + SIGMA * rng.standard_normal(4)
        kf.predict()
        kf.update(m.reshape(4, 1), lambda xc: (xc.ravel() - s) / np.linalg.norm(xc.ravel() - s, axis=1)[:, None],
                  lambda xc: np.linalg.norm(xc.ravel() - s, axis=1).reshape(4, 1))
        x, P = ekf_step(x, P, s, m, np.full(4, SIGMA), dt=0.2, q=0.5)
        np.testing.assert_allclose(x, kf.x.ravel(), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P, kf.P, rtol=1e-12, atol=1e-12)


def test_predict_adds_q_dt_and_dt_zero_changes_nothing():
    x, P = np.array([1.0, 2.0]), np.array([[2.0, 0.5], [0.5, 1.0]])
    x1, P1 = ekf_predict(x, P, dt=0.25, q=4.0)
    np.testing.assert_array_equal(x1, x)
    np.testing.assert_allclose(P1, P + np.eye(2), rtol=0, atol=1e-15)
    x0, P0 = ekf_predict(x, P, dt=0.0, q=4.0)
    np.testing.assert_array_equal(P0, P)


def test_update_with_linear_geometry_is_the_kalman_information_form():
    """One update: P_post^-1 = P^-1 + H^T R^-1 H (the FIM of eq. 2 added to the prior)."""
    x, P = np.array([0.3, -0.2, 0.1]), 2.0 * np.eye(3)
    sig = np.array([1.0, 2.0, 3.0, 1.5])
    _, P_post = ekf_update(x, P, TETRA, ranges(x, TETRA), sig)
    H = range_jacobian(x, TETRA)
    info = np.linalg.inv(P) + H.T @ np.diag(sig ** -2) @ H
    np.testing.assert_allclose(np.linalg.inv(P_post), info, rtol=1e-10)


def _static_runs(seeds, K, sigma_model=SIGMA, P0_scale=4.0):
    """Return the final errors and NEES of EKF runs on a static target seen from TETRA."""
    n = len(TETRA)
    law = Law(p=TARGET, c=np.full(n, 1 / SIGMA))
    P0 = P0_scale * np.eye(3)
    errors, stats = [], []
    for seed in seeds:
        start = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n,)))
        x0 = TARGET + np.linalg.cholesky(P0) @ start.standard_normal(3)
        z = noise_draws(seed, n, K) * (SIGMA / sigma_model)
        rec = run_tracking(law, TETRA, Static(tuple(TARGET)), z, np.full(n, sigma_model), x0, P0,
                           dt=0.1, q=0.0, mover=Still())
        e = rec.estimate[-1] - rec.truth[-1]
        errors.append(np.linalg.norm(e))
        stats.append(nees(e, rec.P[-1]))
    return np.array(errors), np.array(stats)


def _band(seeds, dim=3):
    return chi2_ppf([0.025, 0.975], len(seeds) * dim) / len(seeds)


def test_ekf_converges_on_a_static_target_with_consistent_covariance():
    seeds = range(30)
    errors, stats = _static_runs(seeds, K=40)
    assert errors.max() < 3 * SIGMA / np.sqrt(len(TETRA))
    lo, hi = _band(seeds)
    assert lo < stats.mean() < hi, (lo, stats.mean(), hi)


def test_nees_band_rejects_an_overconfident_filter():
    """The same check fails when the filter believes the ranges twice as precise as they are."""
    seeds = range(30)
    _, stats = _static_runs(seeds, K=40, sigma_model=SIGMA / 2)
    assert stats.mean() > _band(seeds)[1]


# ---------------------------------------------------------------- movers and the loop

def _altitude_law(p):
    return Law(p=p, c=np.full(3, 1 / SIGMA), potential=Altitude((10.0, 10.0, 10.0)),
               k_I=2000.0, k_E=4.0, h=0.1)


S0 = np.array([[-8.0, -6.0, 10.0], [-6.0, -8.0, 10.0], [-9.0, -9.0, 10.0]])


def test_movers_with_a_fixed_estimate_are_the_static_laws_bit_for_bit():
    law = _altitude_law(np.array([0.0, 1.0, 2.0]))
    ref = run_all_to_all(law, S0, 20)
    state = AllToAll().start(S0, law.p, law.c)
    dac_ref = run_distributed(law, S0, build_graph("path", 3, seed=0), 20, rounds_per_step=2)
    dac = Dac(build_graph("path", 3, seed=0), rounds_per_step=2)
    dstate = dac.start(S0, law.p, law.c)
    for k in range(20):
        state = AllToAll().step(state, law)
        dstate = dac.step(dstate, law)
        np.testing.assert_array_equal(state, ref.positions[k + 1])
        np.testing.assert_array_equal(dac.positions(dstate), dac_ref.positions[k + 1])
        np.testing.assert_array_equal(dac.G_hat(dstate), dac_ref.G_hat[k + 1])


def test_dac_tracking_keeps_the_sum_of_x_equal_to_the_local_terms_about_the_estimate():
    law = _altitude_law(np.zeros(3))
    graph = build_graph("cycle", 3, seed=0)
    rec = run_tracking(law, S0, PaperPath((0.0, 0.0, 0.0)), noise_draws(0, 3, 30), np.full(3, SIGMA),
                       np.array([-4.0, 5.0, 3.0]), 25.0 * np.eye(3), dt=0.1, q=4.0,
                       gradient_steps=2, mover=Dac(graph))
    assert rec.failure == ""
    assert rec.positions.shape == (61, 3, 3) and rec.G_hat.shape == (61, 3, 3, 3)
    for s, p, G_hat in zip(rec.positions, rec.steering, rec.G_hat):
        phis = sum(local_term(s[i], p, law.c[i]) for i in range(3))
        np.testing.assert_allclose(G_hat.sum(axis=0) / 3, phis, atol=1e-13)


def test_tracking_loop_sequence_measure_update_then_steer():
    """Step k measures from the placement after k gradient steps, then steers by p_hat_k."""
    law = _altitude_law(np.zeros(3))
    z = noise_draws(4, 3, 12)
    sig = np.full(3, SIGMA)
    x0, P0 = np.array([-4.0, 5.0, 3.0]), 25.0 * np.eye(3)
    path = PaperPath((0.0, 0.0, 0.0))
    rec = run_tracking(law, S0, path, z, sig, x0, P0, dt=0.1, q=4.0, gradient_steps=3)
    x, P, s = x0, P0, S0.copy()
    for k in range(12):
        p = path.position(k * 0.1)
        np.testing.assert_array_equal(rec.measured_from[k], s)
        m = [measure_range(p, s[i], SIGMA, z[k, i]) for i in range(3)]
        x, P = ekf_step(x, P, s, m, sig, dt=0.1 if k else 0.0, q=4.0)
        np.testing.assert_array_equal(rec.estimate[k], x)
        np.testing.assert_array_equal(rec.P[k], P)
        for _ in range(3):
            s = s - 0.1 * replace(law, p=x).force(s)
        np.testing.assert_array_equal(rec.positions[3 * (k + 1)], s)
        assert rec.optimality_error[k] == true_optimality_error(rec.measured_from[k], p, law.c)
    np.testing.assert_array_equal(rec.steering[0], x0)
    np.testing.assert_array_equal(rec.steering[1:4], np.repeat(rec.estimate[:1], 3, axis=0))


def test_stationary_run_shares_the_noise_and_never_moves():
    law = _altitude_law(np.zeros(3))
    args = (S0, PaperPath((0.0, 0.0, 0.0)), noise_draws(0, 3, 40), np.full(3, SIGMA),
            np.array([-4.0, 5.0, 3.0]), 25.0 * np.eye(3))
    moving = run_tracking(law, *args, dt=0.1, q=4.0)
    still = run_tracking(law, *args, dt=0.1, q=4.0, mover=Still())
    np.testing.assert_array_equal(moving.estimate[0], still.estimate[0])
    assert not np.allclose(moving.estimate[-1], still.estimate[-1])
    assert (still.positions == S0).all()


def test_history_is_measured_about_the_steering_estimate():
    law = _altitude_law(np.zeros(3))
    rec = run_tracking(law, S0, PaperPath((0.0, 0.0, 0.0)), noise_draws(1, 3, 10), np.full(3, SIGMA),
                       np.array([-4.0, 5.0, 3.0]), 25.0 * np.eye(3), dt=0.1, q=4.0)
    hist = tracking_history(law, rec)
    assert hist.steps == 10
    for k in (0, 5, 10):
        steer = Law(p=rec.steering[k], c=law.c, potential=law.potential, k_I=law.k_I, k_E=law.k_E, h=law.h)
        assert hist.optimality_error[k] == steer.measures(rec.positions[k])[1]


def test_an_estimate_reaching_a_sensor_ends_the_run_with_a_reason():
    law = Law(p=np.zeros(2), c=np.ones(2))
    s0 = np.array([[1.0, 0.0], [0.0, 1.0]])
    rec = run_tracking(law, s0, Static((0.0, 0.0)), np.zeros((5, 2)), np.ones(2),
                       np.array([1.0, 0.0]), np.eye(2), dt=0.1, q=0.0, mover=Still())
    assert "time step 0" in rec.failure and "sensor 0" in rec.failure
    assert len(rec.t) == 0 and rec.positions.shape == (1, 2, 2)
