"""Vectorized Algorithm 1 against consensus.tracking.central.run_tracking; the information-form EKF update."""

import numpy as np
import pytest

from consensus.tracking.ekf import ekf_update
from consensus.tracking.central import AllToAll, Dac, Still, noise_draws, run_tracking as reference_tracking
from consensus.tracking.central import tracking_history
from consensus.vectorized import run_tracking
from consensus.vectorized.tracking import ekf_update_information
from scenarios import load_scenario
from scenarios.tracking_schema import tracking_spec

REL = 1e-9


def _runs(name, overrides, mover, every=1, update="ekf"):
    sc = load_scenario(name, overrides)
    spec = tracking_spec(sc)
    law = sc.law(p=spec.initial_estimate)
    z = noise_draws(sc.seed, sc.n, spec.steps)
    sigmas = np.array(sc["sensors"]["sigmas"], dtype=float)
    args = (law, sc.positions, spec.motion, z, sigmas, spec.initial_estimate, spec.initial_covariance)
    kw = dict(dt=spec.dt, q=spec.process_noise, gradient_steps=spec.gradient_steps, mover=mover, update=update)
    return law, reference_tracking(*args, **kw), run_tracking(*args, every=every, **kw)


def _close(ours, theirs):
    theirs = np.asarray(theirs)
    assert ours.shape == theirs.shape
    assert np.max(np.abs(ours - theirs)) <= REL * max(1.0, np.max(np.abs(theirs)))


def _assert_same(law, ours, theirs):
    assert ours.failure == theirs.failure
    for name in ("t", "truth", "estimate", "P", "measured_from", "positions", "steering"):
        _close(getattr(ours, name), getattr(theirs, name))
    np.testing.assert_allclose(ours.optimality_error, theirs.optimality_error, rtol=0, atol=1e-9)
    mine, ref = tracking_history(law, ours), tracking_history(law, theirs)
    for name in ("objective", "optimality_error", "constraint_residual"):
        np.testing.assert_allclose(getattr(mine, name), getattr(ref, name), rtol=REL, atol=1e-9)
    assert (ours.G_hat is None) == (theirs.G_hat is None)
    if ours.G_hat is not None:
        _close(ours.G_hat, theirs.G_hat)


@pytest.mark.parametrize("mover", [AllToAll(), Still()])
@pytest.mark.parametrize("update", ["ekf", "cubature"])
def test_paper_tracking_is_the_reference_run(mover, update):
    law, theirs, ours = _runs("paper-tracking", [], mover, update=update)
    assert len(theirs.t) == 400 and not theirs.failure
    _assert_same(law, ours, theirs)
    if update == "cubature":  # another filter: not the EKF's estimates
        _, ekf, _ = _runs("paper-tracking", [], mover)
        assert np.max(np.abs(ekf.estimate - theirs.estimate)) > 1e-3


def test_a_dac_tracking_run_is_the_reference_run():
    over = ["network.graph=cycle", "network.rounds_per_step=3", "tracking.duration=10.0",
            "tracking.gradient_steps_per_update=2"]
    sc = load_scenario("paper-tracking", over)
    mover = Dac(sc.graph(), 3, "metropolis")
    law, theirs, ours = _runs("paper-tracking", over, mover)
    assert theirs.G_hat.shape == (201, 3, 3, 3)
    _assert_same(law, ours, theirs)


def test_every_thins_the_placements_but_not_the_time_series():
    over = ["tracking.duration=5.0", "tracking.gradient_steps_per_update=3"]
    law, theirs, ours = _runs("paper-tracking", over, AllToAll(), every=7)
    steps = list(range(0, 150, 7)) + [150]
    assert ours.stored_steps.tolist() == steps and len(ours.steering) == 151
    _close(ours.positions, theirs.positions[steps])
    assert ours.stored_times.tolist() == [0, 7, 14, 21, 28, 35, 42, 49]
    _close(ours.measured_from, theirs.measured_from[ours.stored_times])
    history = tracking_history(law, ours)
    assert history.steps == 150 and history.stored().tolist() == steps
    np.testing.assert_allclose(history.optimality_error, tracking_history(law, theirs).optimality_error,
                               rtol=REL, atol=1e-9)


def test_the_information_form_update_is_filterpys_update():
    rng = np.random.default_rng(8)
    for d, n in ((2, 3), (3, 3), (3, 25)):
        s = rng.uniform(-10.0, 10.0, (n, d))
        x = rng.uniform(-1.0, 1.0, d)
        A = rng.normal(size=(d, d))
        P = A @ A.T + 0.5 * np.eye(d)
        sigmas = rng.uniform(0.5, 3.0, n)
        m = np.linalg.norm(s - rng.uniform(-1.0, 1.0, d), axis=1) + sigmas * rng.normal(size=n)
        x_ref, P_ref = ekf_update(x, P, s, m, sigmas)
        x_new, P_new = ekf_update_information(x, P, s, m, sigmas)
        np.testing.assert_allclose(x_new, x_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(P_new, P_ref, rtol=1e-11, atol=1e-13)


def test_the_information_form_refuses_shapes_that_do_not_fit():
    with pytest.raises(ValueError, match="shapes"):
        ekf_update_information(np.zeros(2), np.eye(3), np.ones((4, 2)), np.ones(4), np.ones(4))
