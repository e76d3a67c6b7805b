"""Per-sensor RMSE, NEES and disagreement of a consensus-tracking record, by hand."""

from types import SimpleNamespace

import numpy as np
import pytest

from consensus.tracking.metrics import (
    consensus_metrics,
    disagreement,
    disagreement_series,
    per_sensor_mean_nees,
    per_sensor_rmse,
)


def _record(alive=None):
    """Two time steps, three sensors in 2D; the truth at the origin."""
    x = np.array([[[3.0, 4.0], [0.0, 0.0], [0.0, -1.0]],
                  [[1.0, 0.0], [0.0, 2.0], [-1.0, -2.0]]])
    P = np.tile(np.diag([1.0, 4.0]), (2, 3, 1, 1))
    alive = np.ones((2, 3), dtype=bool) if alive is None else np.asarray(alive)
    est = np.array([x[k, alive[k]].mean(axis=0) for k in range(2)])
    return SimpleNamespace(t=np.array([0.0, 0.1]), truth=np.zeros((2, 2)), sensor_estimate=x, sensor_P=P,
                           alive=alive, estimate=est, P=P[:, 0], optimality_error=np.zeros(2))


def test_per_sensor_rmse_and_nees_by_hand():
    rec = _record()
    # sensor 0: errors 5 and 1 -> sqrt(13); sensor 1: 0, 2 -> sqrt(2); sensor 2: 1, sqrt(5) -> sqrt(3)
    assert per_sensor_rmse(rec) == pytest.approx([np.sqrt(13.0), np.sqrt(2.0), np.sqrt(3.0)], rel=1e-15)
    # NEES with P = diag(1, 4): (9 + 4) and 1 -> 7; 0 and 1 -> 0.5; 0.25 and (1 + 1) -> 1.125
    assert per_sensor_mean_nees(rec) == pytest.approx([7.0, 0.5, 1.125], rel=1e-15)


def test_disagreement_is_the_time_mean_of_the_largest_distance_to_the_mean():
    rec = _record()
    # k = 0: mean (1, 1): distances sqrt(13), sqrt(2), sqrt(5); k = 1: mean (0, 0): 1, 2, sqrt(5)
    np.testing.assert_allclose(disagreement_series(rec), [np.sqrt(13.0), np.sqrt(5.0)], rtol=1e-15)
    assert disagreement(rec) == pytest.approx((np.sqrt(13.0) + np.sqrt(5.0)) / 2, rel=1e-15)


def test_sensors_that_left_count_only_while_they_took_part():
    rec = _record(alive=[[True, True, True], [True, True, False]])
    assert per_sensor_rmse(rec)[2] == pytest.approx(1.0)
    # k = 1 over sensors 0 and 1: mean (0.5, 1), distances sqrt(1.25) each
    assert disagreement_series(rec)[1] == pytest.approx(np.sqrt(1.25), rel=1e-15)
    never = _record(alive=[[True, True, False], [True, True, False]])
    assert per_sensor_rmse(never)[2] is None and per_sensor_mean_nees(never)[2] is None


def test_consensus_metrics_adds_the_per_sensor_numbers_to_the_mean_estimates():
    rec = _record()
    m = consensus_metrics(rec)
    # the mean estimate: (1, 1) then (0, 0)
    assert m["rmse"] == pytest.approx(1.0) and m["final_error"] == 0.0
    assert m["per_sensor_rmse"] == per_sensor_rmse(rec) and m["disagreement"] == disagreement(rec)
    with pytest.raises(ValueError, match="sensor_estimate"):
        per_sensor_rmse(SimpleNamespace(sensor_estimate=np.zeros((2, 3)), truth=np.zeros((2, 3)),
                                        alive=np.ones((2, 3), bool)))
