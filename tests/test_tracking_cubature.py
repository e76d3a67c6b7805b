"""tracking.update = "cubature": the cubature Kalman filter's update of the central filter.

The cubature rule's moments of a range by hand, the update against the EKF's where the prior is
tight (the two then agree), the schema's key, the vectorized engine against the reference, and
the consistency it buys on a bad start where the EKF is overconfident.
"""

import numpy as np
import pytest

from consensus.tracking.cubature import UPDATES, cubature_moments, cubature_update
from consensus.tracking.ekf import ekf_update
from scenarios import ScenarioError, load_scenario
from scenarios.tracking_schema import tracking_spec


def test_the_cubature_moments_of_one_range_by_hand():
    # D = 2, P = I: the points (3 +- sqrt 2, 4) and (3, 4 +- sqrt 2), each of weight 1/4.
    r = np.sqrt(2.0)
    pts = [(3 + r, 4.0), (3.0, 4 + r), (3 - r, 4.0), (3.0, 4 - r)]
    h = [np.hypot(a, b) for a, b in pts]
    mean, Pxz, Pzz = cubature_moments(np.array([3.0, 4.0]), np.eye(2), np.zeros((1, 2)))
    assert mean[0] == pytest.approx(sum(h) / 4, rel=1e-14)
    dz = [v - sum(h) / 4 for v in h]
    np.testing.assert_allclose(Pxz[:, 0], [(r * dz[0] - r * dz[2]) / 4, (r * dz[1] - r * dz[3]) / 4], rtol=1e-12)
    assert Pzz[0, 0] == pytest.approx(sum(v * v for v in dz) / 4, rel=1e-12)


def test_the_update_by_hand_for_one_range():
    # K = Pxz / (Pzz + sigma^2), x+ = x + K (m - mean), P+ = P - K (Pzz + sigma^2) K^T.
    x, P, s = np.array([3.0, 4.0]), np.eye(2), np.zeros((1, 2))
    mean, Pxz, Pzz = cubature_moments(x, P, s)
    S = Pzz[0, 0] + 4.0
    x1, P1 = cubature_update(x, P, s, [6.0], [2.0])
    np.testing.assert_allclose(x1, x + Pxz[:, 0] / S * (6.0 - mean[0]), rtol=1e-12)
    np.testing.assert_allclose(P1, np.eye(2) - np.outer(Pxz[:, 0], Pxz[:, 0]) / S, rtol=1e-12, atol=1e-15)


def test_with_a_tight_prior_it_is_the_ekfs_update():
    # The ranges are then linear over the prior's spread: the cubature and the EKF updates agree.
    rng = np.random.default_rng(5)
    s, x = rng.uniform(-20, 20, (5, 3)), np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3)])
    A = rng.standard_normal((6, 6))
    P, m, sigmas = 1e-6 * (A @ A.T + np.eye(6)), rng.uniform(10, 30, 5), rng.uniform(1, 3, 5)
    mine, ekf = cubature_update(x, P, s, m, sigmas), ekf_update(x, P, s, m, sigmas)
    np.testing.assert_allclose(mine[0], ekf[0], rtol=1e-6)
    np.testing.assert_allclose(mine[1], ekf[1], rtol=1e-5, atol=1e-14)


def test_the_key_takes_the_updates_and_refuses_anything_else_in_one_line():
    assert UPDATES == ("ekf", "cubature")
    default = load_scenario("paper-tracking")
    assert "update" not in default["tracking"] and tracking_spec(default).update == "ekf"
    sc = load_scenario("paper-tracking", ["tracking.update=cubature"])
    assert sc["tracking"]["update"] == "cubature" and tracking_spec(sc).update == "cubature"
    with pytest.raises(ScenarioError, match=r"^tracking.update: expected one of 'ekf', 'cubature', got 'ukf'$"):
        load_scenario("paper-tracking", ["tracking.update=ukf"])


def _share_above(update, seeds):
    """The 18-run Monte-Carlo test of the bad start 0 deg, r = 12 m (central filter, velocity state)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from consensus_tracking_study import SKIP, nees_series
    from tracking_consistency import share_in_band

    from agents.engines.reference_tracking import run_tracking_reference
    from consensus.vectorized import run_consensus_tracking, run_tracking
    from swarm_util import bad_start

    nees, rmse = [], []
    for seed in range(seeds):
        sc = load_scenario("consensus-tracking-cycle8", [
            *bad_start(0, 12.0, 0.15, seed), "tracking.fusion=central", "tracking.process_model=constant_velocity",
            "tracking.process_noise=lag_matched", f"tracking.update={update}"])
        rec = run_tracking_reference(sc, run=run_tracking, consensus_run=run_consensus_tracking).records["moving"]
        assert rec.failure == ""
        nees.append(nees_series(rec.estimate, rec.P, rec.truth)[SKIP:])
        rmse.append(float(np.sqrt(np.mean(np.sum((rec.estimate - rec.truth) ** 2, axis=1)))))
    _, inside, above, _ = share_in_band(np.array(nees), 3)
    return inside, above, float(np.mean(rmse))


@pytest.mark.slow
def test_on_a_bad_start_the_cubature_update_is_consistent_where_the_ekf_is_overconfident():
    # Sensors clustered 25 m from the target at 10 m altitude, the height barely observed: the EKF,
    # linearised about an estimate that is off, gains information it does not have. Seeds 0-17, the
    # 18-run average NEES at each step after the first 10 against chi2(54) / 18 (band 1.98-4.23).
    # Measured: the EKF 85.9 % of the steps in the band and 13.2 % above, the cubature update 94.9 % and
    # 4.4 % (mean RMSE 1.823 and 1.809 m; docs/tracking.md).
    ekf, cubature = _share_above("ekf", 18), _share_above("cubature", 18)
    assert ekf[1] > 0.10 and cubature[1] < 0.06
    assert cubature[0] >= 0.94 and cubature[2] <= ekf[2]


def test_the_summary_says_which_update_ran():
    from agents.engines.reference_tracking import run_tracking_reference
    from consensus.vectorized import run_consensus_tracking, run_tracking

    for sets, update in (([], None), (["tracking.update=cubature"], "cubature")):
        sc = load_scenario("paper-tracking", [*sets, "tracking.duration=2.0"])
        block = run_tracking_reference(sc, run=run_tracking, consensus_run=run_consensus_tracking).extra["tracking"]
        assert block.get("update") == update and block["fusion"] == "central"
