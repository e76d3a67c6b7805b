"""benchmarks/tracking_linearisation.py: the update about a given point, by hand and against the EKF's."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from tracking_linearisation import update_at  # noqa: E402

from consensus.tracking.ekf import ekf_update  # noqa: E402


def test_one_range_about_the_true_point_by_hand():
    # One sensor at the origin, the target at (3, 4): H = [0.6, 0.8], h = 5. Prior x = (3, 4) + (1, 0),
    # P = I, sigma = 1, m = 5: S = H H' + 1 = 2, K = H' / 2, innovation = 5 - 5 - H (1, 0) = -0.6.
    x, P = update_at(np.array([4.0, 4.0]), np.eye(2), np.zeros((1, 2)), [5.0], [1.0], np.array([3.0, 4.0]))
    np.testing.assert_allclose(x, [4.0 - 0.18, 4.0 - 0.24], rtol=1e-12)
    H = np.array([[0.6, 0.8]])
    np.testing.assert_allclose(P, np.eye(2) - H.T @ H / 2, rtol=1e-12)


def test_about_the_prior_it_is_the_ekfs_update():
    rng = np.random.default_rng(3)
    s, x = rng.uniform(-20, 20, (5, 3)), np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    A = rng.standard_normal((6, 6))
    P, m, sigmas = A @ A.T + np.eye(6), rng.uniform(10, 30, 5), rng.uniform(1, 3, 5)
    mine, theirs = update_at(x, P, s, m, sigmas, x[:3]), ekf_update(x, P, s, m, sigmas)
    np.testing.assert_allclose(mine[0], theirs[0], rtol=1e-9)
    np.testing.assert_allclose(mine[1], theirs[1], rtol=1e-9, atol=1e-12)


def test_with_a_tiny_prior_cubature_and_inflated_updates_are_the_ekfs():
    from tracking_linearisation import cubature_update, inflated_update

    rng = np.random.default_rng(5)
    s, x = rng.uniform(-20, 20, (5, 3)), np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    A = rng.standard_normal((6, 6))
    P, m, sigmas = 1e-6 * (A @ A.T + np.eye(6)), rng.uniform(10, 30, 5), rng.uniform(1, 3, 5)
    ekf = ekf_update(x, P, s, m, sigmas)
    for mine in (cubature_update(x, P, s, m, sigmas), inflated_update(x, P, s, m, sigmas),
                 inflated_update(x, P, s, m, sigmas, pairs=False)):
        np.testing.assert_allclose(mine[0], ekf[0], rtol=1e-6)
        np.testing.assert_allclose(mine[1], ekf[1], rtol=1e-5, atol=1e-14)
