"""One sensor's information filter and the stacked consensus rounds (consensus tracking)."""

import numpy as np
import pytest

from consensus.problem import local
from consensus.tracking.ekf import ekf_predict, ekf_update, range_jacobian, ranges
from consensus.network.graphs import build_graph, local_weights
from consensus.tracking.info_rounds import InfoNetwork, stack
from consensus.tracking.infofilter import contribution_i, fuse_i, info_size, inject, predict_i, split_info
from consensus.problem.placement import PlacementError, local_term

TETRA = np.array([1.0, 2.0, 3.0]) + 10.0 / np.sqrt(3.0) * np.array(
    [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])


def test_contribution_by_hand():
    """x - s = (3, 4, 0): H = (0.6, 0.8, 0), h = 5; m = 6, sigma = 2 gives y = H (6 - 5 + 5) / 4."""
    c = contribution_i([3.0, 4.0, 0.0], [0.0, 0.0, 0.0], 6.0, 2.0)
    U, y = split_info(c, 3)
    H = np.array([0.6, 0.8, 0.0])
    np.testing.assert_allclose(U, np.outer(H, H) / 4.0, rtol=0, atol=1e-16)
    np.testing.assert_allclose(y, H * 6.0 / 4.0, rtol=0, atol=1e-15)
    assert info_size(3) == 12 and c.shape == (12,)


def test_information_matrix_is_the_papers_local_term():
    """U_i = H_i^T H_i / sigma_i^2 = c_i^2 g_i g_i^T = phi_i about the estimate (c_i = 1/sigma_i)."""
    x = np.array([0.5, -1.0, 2.0])
    for s_i, sigma in zip(TETRA, (1.0, 2.0, 3.0, 0.5)):
        U, _ = split_info(contribution_i(x, s_i, 7.0, sigma), 3)
        np.testing.assert_allclose(U, local_term(s_i, x, 1.0 / sigma), rtol=1e-14, atol=1e-16)


def test_fusing_n_times_the_exact_average_is_the_central_ekf_update():
    """With every contribution about the same prior, n x mean = the sum: filterpy's EKF update."""
    rng = np.random.default_rng(2)
    sig = np.array([1.0, 2.0, 3.0, 1.5])
    for _ in range(5):
        x = rng.normal(size=3)
        A = rng.normal(size=(3, 3))
        P = A @ A.T + 0.5 * np.eye(3)
        m = ranges(x + rng.normal(size=3), TETRA) + sig * rng.standard_normal(4)
        mean = np.mean([contribution_i(x, TETRA[i], m[i], sig[i]) for i in range(4)], axis=0)
        x_post, P_post = fuse_i(x, P, mean, 4)
        x_ref, P_ref = ekf_update(x, P, TETRA, m, sig)
        np.testing.assert_allclose(x_post, x_ref, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(P_post, P_ref, rtol=1e-10, atol=1e-12)
        assert np.array_equal(P_post, P_post.T)


def test_predict_is_the_random_walk_and_dt_zero_changes_nothing():
    x, P = np.array([1.0, 2.0]), np.array([[2.0, 0.5], [0.5, 1.0]])
    x1, P1 = predict_i(x, P, dt=0.25, q=4.0)
    np.testing.assert_array_equal(x1, x)
    np.testing.assert_allclose(P1, P + np.eye(2), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(predict_i(x, P, dt=0.0, q=4.0)[1], P)
    np.testing.assert_array_equal(P1, ekf_predict(x, P, dt=0.25, q=4.0)[1])


def test_plain_sequences_give_the_same_bits_as_arrays():
    """An agent passes what it received (lists of floats): the same numbers come out."""
    rng = np.random.default_rng(4)
    x, s_i = rng.normal(size=3), rng.normal(scale=5.0, size=3)
    c = contribution_i(x, s_i, 4.2, 3.0)
    assert np.array_equal(c, contribution_i(x.tolist(), tuple(s_i.tolist()), 4.2, 3.0))
    P = 3.0 * np.eye(3)
    a, b = fuse_i(x, P, c, 8), fuse_i(x.tolist(), P.tolist(), c.tolist(), 8)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    old, info = rng.normal(size=12), rng.normal(size=12)
    plain = [u + v - w for u, v, w in zip(info.tolist(), c.tolist(), old.tolist())]
    assert np.array_equal(inject(info, c, old), plain)


def test_bad_input_is_refused():
    with pytest.raises(PlacementError):
        contribution_i([1.0, 1.0], [1.0, 1.0], 3.0, 1.0)
    with pytest.raises(ValueError, match="s_i"):
        contribution_i([1.0, 1.0], [1.0, 1.0, 0.0], 3.0, 1.0)
    with pytest.raises(ValueError, match="info"):
        fuse_i([0.0, 0.0], np.eye(2), np.zeros(5), 3)
    with pytest.raises(ValueError, match="x, P"):
        fuse_i([0.0, 0.0], np.eye(3), np.zeros(6), 3)
    with pytest.raises(ValueError, match="not finite"):
        fuse_i([0.0, np.nan], np.eye(2), np.zeros(6), 3)
    # an "average" information that removes more than the prior holds
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        fuse_i([0.0, 0.0], np.eye(2), stack(-np.eye(2), np.zeros(2)), 3)


# ---------------------------------------------------------------- stacked rounds

def test_stacked_first_round_is_first_round_on_G_and_mix_on_the_information():
    rng = np.random.default_rng(6)
    d, g = 3, 9
    z = {j: rng.normal(size=2 * g + d) for j in range(4)}
    phi_new, phi_old = rng.normal(size=(d, d)), rng.normal(size=(d, d))
    w_ii, w = 0.4, {1: 0.25, 3: 0.35}
    out = local.first_round_stacked_floats(z[0].tolist(), w_ii, [(w[j], z[j].tolist()) for j in sorted(w)],
                                           phi_new.ravel().tolist(), phi_old.ravel().tolist())
    # G's block: w_ii z_0 + sum_j w_ij z_j + phi_new - phi_old; the information block mixed only.
    G = w_ii * z[0][:g] + w[1] * z[1][:g] + w[3] * z[3][:g] + phi_new.ravel() - phi_old.ravel()
    info = w_ii * z[0][g:] + w[1] * z[1][g:] + w[3] * z[3][g:]
    assert np.array_equal(out[:g], G)
    assert np.array_equal(out[g:], info)


@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_rounds_keep_the_sums_and_converge_to_the_averages(estimator):
    """sum_i x_info = sum_i c_i and sum_i x_G = sum_i phi_i after every round; constant terms
    give every sensor the average (the dac's fixed point)."""
    rng = np.random.default_rng(8)
    n, d = 6, 2
    graph = build_graph("cycle", n, seed=0)
    phi = [rng.normal(size=(d, d)) for _ in range(n)]
    net = InfoNetwork(graph, phi, estimator=estimator)
    c = [rng.normal(size=info_size(d)) for _ in range(n)]
    for step in range(3):
        c = [v + rng.normal(size=v.shape) for v in c]
        phi = [v + rng.normal(size=v.shape) for v in phi]
        for i in range(n):
            net.measured(i, c[i])
        np.testing.assert_allclose(sum(net.info(i) for i in range(n)), sum(c), atol=1e-12)
        net.rounds(step, 2, {i: phi[i] for i in range(n)})
        np.testing.assert_allclose(sum(net.info(i) for i in range(n)), sum(c), atol=1e-12)
        np.testing.assert_allclose(sum(net.G_hat(i) for i in range(n)) / n, sum(phi), atol=1e-12)
    net.rounds(3, 400, {i: phi[i] for i in range(n)})
    for i in range(n):
        np.testing.assert_allclose(net.info(i), np.mean(c, axis=0), atol=1e-12)
        np.testing.assert_allclose(net.G_hat(i), sum(phi), atol=1e-11)


def test_dac_information_block_is_injected_then_mixed():
    """x_info(0) = W^m c(0) from 0: one round on a path of 3 gives node 0 (2 c_0 + c_1) / 3."""
    graph = build_graph("path", 3, seed=0)
    net = InfoNetwork(graph, [np.zeros((2, 2))] * 3)
    c = [np.full(6, 3.0 * (i + 1)) for i in range(3)]
    for i in range(3):
        net.measured(i, c[i])
    net.rounds(0, 1, {i: np.zeros((2, 2)) for i in range(3)})
    w_ii, w = local_weights(0, {0: 1, 1: 2}, [1])
    assert w_ii == pytest.approx(2.0 / 3.0, abs=1e-15) and w == {1: 1.0 / 3.0}
    np.testing.assert_allclose(net.info(0), (2 * c[0] + c[1]) / 3, rtol=1e-15)
    np.testing.assert_allclose(net.info(1), np.full(6, 6.0), rtol=1e-15)
