"""tracking.consensus = "squared_ranges" and "common_point": the squared-range moments against hand derivations
and a central filter."""

import numpy as np
import pytest

from consensus.network.graphs import build_graph
from consensus.problem.law import Law
from consensus.tracking.fusion import run_consensus_tracking
from consensus.tracking.motion import PaperPath
from consensus.tracking.ranging import noise_draws
from consensus.tracking.weighted import (common_point_fuse_i, moments_size, squared_contribution_i, squared_fuse_i,
                                        squared_information)
from consensus.vectorized import run_consensus_tracking as vectorized_run

SIGMA = 3.0
TETRA = np.array([1.0, 2.0, 3.0]) + 10.0 / np.sqrt(3.0) * np.array(
    [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])


def _sums(x, s, m):
    v = squared_contribution_i(x, np.eye(3), s, m, SIGMA, 1)
    return v[12:]


def test_one_range_about_its_own_prior_is_the_range_ekf_information():
    # x = s + r e, w = 1 / (4 sigma^2 r^2), a = 2 r m - r^2 - |s|^2: U = 4 w r^2 e e^T = e e^T / sigma^2, and
    # y = 2 w (x - s)(a + |x|^2) = 2 w r e (2 r m - r^2 + |x|^2 - |s|^2) = 2 w r e (2 r m + 2 r s.e)
    #   = e (m + s.e) / sigma^2 = U x + e (m - r) / sigma^2 (e.x = s.e + r): the range EKF's pair.
    s, e, r = np.array([3.0, -1.0, 2.0]), np.array([2.0, 3.0, 6.0]) / 7.0, 14.0
    x = s + r * e
    for delta in (0.0, 0.5, -2.0):
        U, y = squared_information(x, _sums(x, s, r + delta))
        np.testing.assert_allclose(U, np.outer(e, e) / SIGMA ** 2, rtol=0, atol=1e-14)
        np.testing.assert_allclose(y, U @ x + e * delta / SIGMA ** 2, rtol=0, atol=1e-12)
    assert moments_size(3) == 17 and len(squared_contribution_i(x, np.eye(3), s, r, SIGMA, 4)) == 12 + 17


def test_the_sums_give_every_range_linearised_about_any_point():
    # sum_j G_j G_j^T / R_j and sum_j G_j (a_j + |x|^2) / R_j, G_j = 2 (x - s_j), R_j = 4 sigma^2 r_j^2,
    # a_j = 2 r_j m_j - r_j^2 - |s_j|^2 (r_j the range of sensor j's own prior), about a point x no sensor
    # linearised at: the linearised squared range |x - s_j|^2 - |s_j|^2 = a_j.
    rng = np.random.default_rng(7)
    priors, m = rng.normal(0.0, 2.0, (4, 3)), rng.uniform(8.0, 14.0, 4)
    total = sum(_sums(priors[j], TETRA[j], m[j]) for j in range(4))
    x = np.array([0.5, -1.0, 2.0])
    U_direct, y_direct = np.zeros((3, 3)), np.zeros(3)
    for j in range(4):
        r = np.linalg.norm(priors[j] - TETRA[j])
        G, R = 2 * (x - TETRA[j]), 4 * SIGMA ** 2 * r ** 2
        U_direct += np.outer(G, G) / R
        y_direct += G * (2 * r * m[j] - r ** 2 - TETRA[j] @ TETRA[j] + x @ x) / R
    U, y = squared_information(x, total)
    np.testing.assert_allclose(U, U_direct, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(y, y_direct, rtol=1e-12, atol=1e-12)


def _central_squared_range_filter(s, motion, z, x, P, dt, q):
    out = []
    for k in range(len(z)):
        if k:
            P = P + q * dt * np.eye(3)
        m = np.linalg.norm(motion.position(k * dt) - s, axis=1) + SIGMA * z[k]
        G, r = 2 * (x - s), np.linalg.norm(x - s, axis=1)
        R = 4 * SIGMA ** 2 * r ** 2
        omega = np.linalg.inv(P)
        post = omega + (G.T / R) @ G
        b = omega @ x + G.T @ ((2 * r * m - r ** 2 - np.sum(s * s, axis=1) + x @ x) / R)
        P = np.linalg.inv(post)
        x = P @ b
        out.append((x, P))
    return out


@pytest.mark.parametrize("kind", ["squared_ranges", "common_point"])
def test_complete_graph_gives_every_sensor_the_central_squared_range_filter(kind):
    n, K = 4, 30
    law = Law(p=np.array([1.0, 2.0, 0.0]), c=np.full(n, 1 / SIGMA))
    z = noise_draws(3, n, K)
    motion, x0, P0 = PaperPath((1.0, 2.0, 3.0)), np.array([3.0, 0.0, 4.0]), 9.0 * np.eye(3)
    rec = run_consensus_tracking(law, TETRA, build_graph("complete", n, seed=0), motion, z, np.full(n, SIGMA), x0, P0,
                                 dt=0.1, q=2.0, moving=False, consensus=kind)
    central = _central_squared_range_filter(TETRA, motion, z, x0, P0, 0.1, 2.0)
    assert rec.failure == ""
    for i in range(n):
        np.testing.assert_allclose(rec.sensor_estimate[:, i], [c[0] for c in central], rtol=0, atol=1e-9)
        np.testing.assert_allclose(rec.sensor_P[:, i], [c[1] for c in central], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kind", ["squared_ranges", "common_point"])
@pytest.mark.parametrize("estimator", ["dac", "flow"])
def test_vectorized_is_the_reference_bit_for_bit(estimator, kind):
    from agents.engines.reference_tracking import run_tracking_reference
    from scenarios import load_scenario

    sc = load_scenario("consensus-tracking-cycle8", ["tracking.duration=1.5", f"tracking.consensus={kind}",
                                                     "network.rounds_per_step=3", f"network.estimator={estimator}"])
    from consensus.vectorized import run_tracking as vectorized_central

    ref = run_tracking_reference(sc).records["moving"]
    vec = run_tracking_reference(sc, run=vectorized_central, consensus_run=vectorized_run).records["moving"]
    assert ref.failure == "" and len(ref.t) == 15
    assert np.array_equal(ref.sensor_estimate, vec.sensor_estimate) and np.array_equal(ref.sensor_P, vec.sensor_P)
    assert np.array_equal(ref.positions, vec.positions)


def test_common_point_linearises_about_the_weighted_average_of_the_priors():
    # two sensors, n = 2, exact averages: the block is the mean of their vectors [Omega_j / n | Omega_j x_j / n | ..],
    # so n Omega_bar = (Omega_0 + Omega_1) / 2 and n q_bar = (Omega_0 x_0 + Omega_1 x_1) / 2;
    # x_bar = (Omega_0 + Omega_1)^-1 (Omega_0 x_0 + Omega_1 x_1), and the
    # posterior is that prior information plus the sums' pair about x_bar (by hand from the moments).
    x = [np.array([1.0, 2.0, 0.0]), np.array([3.0, -1.0, 1.0])]
    P = [np.diag([4.0, 2.0, 1.0]), np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 3.0]])]
    s, m = TETRA[:2], np.array([11.0, 9.0])
    info = 0.5 * sum(squared_contribution_i(x[j], P[j], s[j], m[j], SIGMA, 2) for j in range(2))
    omega = [np.linalg.inv(Pj) for Pj in P]
    x_bar = np.linalg.solve(omega[0] + omega[1], omega[0] @ x[0] + omega[1] @ x[1])
    U, y = np.zeros((3, 3)), np.zeros(3)
    for j in range(2):
        r = np.linalg.norm(x[j] - s[j])
        G, R = 2 * (x_bar - s[j]), 4 * SIGMA ** 2 * r ** 2
        U += np.outer(G, G) / R
        y += G * (2 * r * m[j] - r ** 2 - s[j] @ s[j] + x_bar @ x_bar) / R
    post = 0.5 * (omega[0] + omega[1]) + U
    for i in range(2):   # the same for both: nothing of the sensor's own prior but the block
        xi, Pi = common_point_fuse_i(x[i], P[i], info, 2)
        np.testing.assert_allclose(Pi, np.linalg.inv(post), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(xi, np.linalg.solve(post, 0.5 * (omega[0] @ x[0] + omega[1] @ x[1]) + y), rtol=1e-12)
    # where the priors agree the common point is the sensor's own prior: "squared_ranges"' update
    same = 0.5 * sum(squared_contribution_i(x[0], P[0], s[j], m[j], SIGMA, 2) for j in range(2))
    a, b = common_point_fuse_i(x[0], P[0], same, 2), squared_fuse_i(x[0], P[0], same, 2)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-12)
