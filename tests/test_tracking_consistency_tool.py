"""benchmarks/tracking_consistency.py: the NEES of a series and the Monte-Carlo band test, by hand."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from tracking_consistency import nees_series, share_in_band  # noqa: E402


def test_nees_of_a_series_is_e_P_inverse_e_step_by_step():
    x = np.array([[1.0, 2.0], [0.0, 0.0]])
    truth = np.zeros((2, 2))
    P = np.array([np.diag([1.0, 4.0]), [[2.0, 1.0], [1.0, 2.0]]])
    assert nees_series(x, P, truth).tolist() == pytest.approx([1.0 + 4.0 / 4.0, 0.0])


def test_the_band_is_chi2_of_N_d_over_N_and_the_shares_count_the_steps():
    d, N = 3, 6
    nees = np.full((N, 10), float(d))         # every average at d: inside
    nees[:, 7:] = 40.0                         # three steps far above
    mean, inside, above, (lo, hi) = share_in_band(nees, d)
    # chi2(18) quantiles 8.2307 and 31.5264 (tables), divided by N = 6
    assert (lo, hi) == pytest.approx((8.2307 / 6, 31.5264 / 6), abs=1e-4)
    assert (inside, above) == (0.7, 0.3) and mean == pytest.approx((7 * 3 + 3 * 40) / 10)


def test_a_consistent_filters_draws_are_in_the_band_about_95_percent_of_steps():
    d, N, K = 3, 6, 20000
    rng = np.random.default_rng(0)
    e = rng.standard_normal((N, K, d))          # errors of a filter whose P = I is right
    _, inside, above, _ = share_in_band(np.sum(e * e, axis=2), d)
    assert abs(inside - 0.95) < 0.01 and abs(above - 0.025) < 0.005
