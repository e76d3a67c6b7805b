"""Forward Euler and RK4 on the gradient law show their orders of convergence (1 and 4)."""

import dataclasses
import functools

import numpy as np
import pytest

from consensus.problem.law import euler_step, rk4_step, run_all_to_all
from scenarios import load_scenario

T = 2.0
STEPS = (0.05, 0.025, 0.0125)


def _end(sc, h, integrator):
    law = dataclasses.replace(sc.law(), h=h)
    return run_all_to_all(law, sc.positions, int(round(T / h)), integrator=integrator).positions[-1]


@functools.cache
def _reference_end(name):
    """Return the end point at time T of a fine RK4 run (h = T / 1024).

    Its own error is (h / 0.0125)^4 < 6e-4 of the smallest step's below: it moves the
    measured ratios by less than 0.1 %, against the 5 % the tests allow.
    """
    return _end(load_scenario(name), T / 1024, "rk4")


@pytest.mark.parametrize("name", ["fig4b-ellipse-2d-n3", pytest.param("fig5a-altitude-3d-n3", marks=pytest.mark.slow)])
@pytest.mark.parametrize("integrator, ratio", [pytest.param("euler", 2.0, marks=pytest.mark.slow), ("rk4", 16.0)])
def test_halving_h_divides_the_global_error_by_2_to_the_order(name, integrator, ratio):
    sc = load_scenario(name)
    reference = _reference_end(name)
    errors = [np.linalg.norm(_end(sc, h, integrator) - reference) for h in STEPS]
    ratios = [errors[k] / errors[k + 1] for k in range(len(errors) - 1)]
    assert ratios[-1] == pytest.approx(ratio, rel=0.05), ratios
    assert ratios[0] == pytest.approx(ratio, rel=0.1), ratios


def test_one_step_of_each_integrator_by_hand():
    sc = load_scenario("fig4a-ellipse-2d-n2")
    law, s = sc.law(), sc.positions
    np.testing.assert_array_equal(euler_step(law, s), s - law.h * law.force(s))
    h = law.h
    k1 = -law.force(s)
    k2 = -law.force(s + h / 2 * k1)
    k3 = -law.force(s + h / 2 * k2)
    k4 = -law.force(s + h * k3)
    np.testing.assert_allclose(rk4_step(law, s), s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-15)


def test_tolerance_stops_at_the_first_converged_step():
    sc = load_scenario("fig4b-ellipse-2d-n3")
    full = run_all_to_all(sc.law(), sc.positions, 1500)
    tol = 1e-8
    short = run_all_to_all(sc.law(), sc.positions, 1500, tolerance=tol)
    k = int(np.argmax((full.optimality_error < tol) & (full.constraint_residual < tol)))
    assert 0 < short.steps == k < 1500
    np.testing.assert_array_equal(short.positions, full.positions[:k + 1])
