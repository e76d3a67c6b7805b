"""The compiled dac and flow steps (Numba) against the numpy passes and the reference: the same bits."""

import dataclasses
import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from consensus.estimators.dac import run_distributed as reference_dac
from consensus.faults.runs import run_with_faults as reference_faults
from consensus.network.graphs import build_graph
from consensus.problem.law import Law
from consensus.problem.placement import PlacementError
from consensus.problem.potentials import Altitude, Ellipse, NoPotential
from consensus.vectorized import run_distributed, run_with_faults
from consensus.vectorized.compiled import fused
from consensus.vectorized.arith import LawArrays
from consensus.vectorized.dac import DacPlan, dac_start, dac_step
from consensus.vectorized.compiled.fused_flow import flow_kernel_for
from consensus.vectorized.network import consensus_matrix, edges_of

#: Numba is imported by the first compiled run, not at collection (a fifth of a second).
pytestmark = pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="numba is not installed")

#: The path and the grid (more sparse graphs of even degrees, like the cycle) run in the whole suite.
GRAPHS = [("cycle", {}), pytest.param("path", {}, marks=pytest.mark.slow),
          pytest.param("grid", {}, marks=pytest.mark.slow), ("random_geometric", {"radius": 0.6}), ("complete", {})]


def _law(n, d, potential, seed, *, unit_c=False, k_I=1.0, h=0.05):
    """Return a law and a start around a target off the origin."""
    rng = np.random.default_rng(np.random.SeedSequence(77, spawn_key=(seed,)))
    s0 = rng.uniform(-5.0, 5.0, (n, d))
    pot = {"none": NoPotential(), "ellipse": Ellipse((0.3, -0.2), (4.0, 3.0)),
           "altitude": Altitude(tuple(rng.uniform(0.0, 3.0, n)))}[potential]
    c = np.ones(n) if unit_c else rng.uniform(0.5, 1.5, n)
    return Law(p=rng.uniform(-0.5, 0.5, d), c=c, potential=pot, k_I=k_I, k_E=2.0, h=h), s0


@pytest.fixture
def always_compiled(monkeypatch):
    """Use the compiled pass at every size (it is used from ``fused.MIN_SENSORS`` sensors on)."""
    monkeypatch.setattr(fused, "MIN_SENSORS", 0)
    monkeypatch.delenv("SWARM_FUSED", raising=False)


def _run(plan, s0, steps):
    state, states, errors = dac_start(plan, s0), [], []
    for _ in range(steps):
        state, error = dac_step(plan, state)
        states.append(state)
        errors.append(error)
    return states, errors


@pytest.mark.parametrize("kind, params", GRAPHS)
@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("d, potential", [(2, "none"), (2, "ellipse"), (3, "none"), (3, "altitude")])
def test_the_compiled_dac_run_is_the_reference_bits(always_compiled, kind, params, m, d, potential):
    n = 16
    law, s0 = _law(n, d, potential, seed=m + 10 * d)
    graph = build_graph(kind, n, seed=2, **params)
    assert fused.kernel_for(LawArrays.of(law), n) is not None        # the run below is the compiled one
    theirs = reference_dac(law, s0, graph, 30, rounds_per_step=m)
    ours = run_distributed(law, s0, graph, 30, rounds_per_step=m)
    assert np.array_equal(ours.positions, theirs.positions)
    assert np.array_equal(ours.G_hat, theirs.G_hat)


@pytest.mark.parametrize("d, potential, unit_c, k_I", [(2, "ellipse", False, 3.0), (2, "none", True, 1.0),
                                                       (3, "altitude", True, 0.5), (3, "none", False, 1.0)])
def test_every_array_of_a_compiled_step_is_the_numpy_passes_bits(d, potential, unit_c, k_I):
    n = 600
    law, s0 = _law(n, d, potential, seed=3, unit_c=unit_c, k_I=k_I, h=1.0 / n)
    W = consensus_matrix(edges_of(build_graph("random_geometric", n, seed=4, radius=0.1)), "metropolis")
    compiled = DacPlan(LawArrays.of(law), W, 2, compiled=True)
    plain = DacPlan(LawArrays.of(law), W, 2, compiled=False)
    assert compiled.kernel is not None and plain.kernel is None
    ours, our_errors = _run(compiled, s0, 12)
    theirs, their_errors = _run(plain, s0, 12)
    for a, b in zip(ours, theirs):
        for name in ("s", "x", "phi", "g", "rn"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert a.V_E == b.V_E
        # G = sum_i phi_i and the consensus error's sums of squares are added in another
        # order (a BLAS product against a loop); each ordering of a sum of n terms errs by at
        # most n eps sum_i |phi_i,ab| <= n eps trace(G) (|phi_i,ab| <= c_i^2)
        np.testing.assert_allclose(a.G, b.G, rtol=0, atol=2 * n * np.finfo(float).eps * np.trace(b.G))
    np.testing.assert_allclose(our_errors, their_errors, rtol=1e-12, atol=0)


def test_a_sensor_driven_onto_the_target_fails_as_in_the_numpy_passes():
    # one sensor on the target's line with a huge step: the move throws it exactly onto p
    law = Law(p=np.zeros(2), c=np.ones(3), potential=NoPotential(), h=0.05)
    s0 = np.array([[1.0, 0.0], [0.0, 2.0], [-1.5, -1.5]])
    W = consensus_matrix(edges_of(build_graph("cycle", 3, seed=0)), "metropolis")
    messages = []
    for compiled in (True, False):
        plan = DacPlan(LawArrays.of(law), W, 1, compiled=compiled)
        state = dac_start(plan, s0)
        state.s[0, 0] = 1e-12                 # the next move starts on the target's doorstep
        state.g[:, 0], state.rn[0] = (1.0, 0.0), 1e-12
        with pytest.raises(PlacementError) as caught:
            dac_step(plan, state)
        messages.append(str(caught.value))
    assert messages[0] == messages[1] and "at the target" in messages[0]


def test_the_pass_is_used_from_MIN_SENSORS_on_and_can_be_turned_off(monkeypatch):
    monkeypatch.delenv("SWARM_FUSED", raising=False)
    law, _ = _law(fused.MIN_SENSORS, 3, "none", seed=5)
    arrays = LawArrays.of(law)
    assert fused.kernel_for(arrays, fused.MIN_SENSORS) is not None
    assert fused.kernel_for(arrays, fused.MIN_SENSORS - 1) is None
    monkeypatch.setenv("SWARM_FUSED", "0")
    assert fused.kernel_for(arrays, fused.MIN_SENSORS) is None


def test_a_law_without_a_pass_runs_the_numpy_passes():
    law, _ = _law(8, 3, "none", seed=6)
    four_d = Law(p=np.zeros(4), c=np.ones(8), potential=NoPotential(), h=0.05)
    assert fused.bind(LawArrays.of(four_d), 8) is None
    arrays = LawArrays.of(law)
    assert fused.bind(dataclasses.replace(arrays, potential=object()), 8) is None


def test_without_numba_the_numpy_passes_run():
    code = ("import sys; sys.modules['numba'] = None\n"
            "import numpy as np\n"
            "from consensus.vectorized.compiled import fused\n"
            "from consensus.vectorized.arith import LawArrays\n"
            "from consensus.problem.law import Law\n"
            "from consensus.problem.potentials import NoPotential\n"
            "law = Law(p=np.zeros(3), c=np.ones(1000), potential=NoPotential(), h=0.01)\n"
            "print(fused.kernel_for(LawArrays.of(law), 1000))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "None"


# estimator "flow" (consensus.vectorized.compiled.fused_flow)

def _same_fault_runs(ours, theirs):
    assert np.array_equal(ours.positions, theirs.positions)
    assert np.array_equal(ours.G_hat, theirs.G_hat)
    assert np.array_equal(ours.alive, theirs.alive)


@pytest.mark.parametrize("kind, params", GRAPHS)
@pytest.mark.parametrize("m", [1, 3])
@pytest.mark.parametrize("d, potential", [(2, "ellipse"), (3, "none"), (3, "altitude")])
def test_the_compiled_flow_run_is_the_reference_bits(always_compiled, kind, params, m, d, potential):
    n = 14
    law, s0 = _law(n, d, potential, seed=m + 20 * d, k_I=2.0)
    graph = build_graph(kind, n, seed=3, **params)
    assert flow_kernel_for(LawArrays.of(law), n) is not None         # the run below is the compiled one
    theirs = reference_faults(law, s0, graph, 25, rounds_per_step=m, estimator="flow")
    ours = run_with_faults(law, s0, graph, 25, rounds_per_step=m, estimator="flow")
    _same_fault_runs(ours, theirs)
    assert np.array_equal(ours.objective, theirs.objective)


def test_compiled_flow_is_the_numpy_passes_bits_on_600_sensors(monkeypatch):
    monkeypatch.delenv("SWARM_FUSED", raising=False)
    n = 600
    law, s0 = _law(n, 3, "altitude", seed=8, h=1.0 / n)
    graph = build_graph("random_geometric", n, seed=4, radius=0.1)
    assert n >= fused.MIN_SENSORS and flow_kernel_for(LawArrays.of(law), n) is not None
    ours = run_with_faults(law, s0, graph, 15, rounds_per_step=2, estimator="flow")
    monkeypatch.setenv("SWARM_FUSED", "0")
    theirs = run_with_faults(law, s0, graph, 15, rounds_per_step=2, estimator="flow")
    _same_fault_runs(ours, theirs)
    for name in ("objective", "optimality_error", "constraint_residual", "consensus_error"):
        assert np.array_equal(getattr(ours, name), getattr(theirs, name)), name


def test_a_departure_hands_the_flow_run_to_the_numpy_passes_with_the_same_bits(always_compiled):
    law, s0 = _law(12, 3, "none", seed=9)
    graph = build_graph("grid", 12, seed=0)
    assert flow_kernel_for(LawArrays.of(law), 12) is not None         # compiled up to step 11
    theirs = reference_faults(law, s0, graph, 30, rounds_per_step=2, estimator="flow", departures={4: 11})
    ours = run_with_faults(law, s0, graph, 30, rounds_per_step=2, estimator="flow", departures={4: 11})
    _same_fault_runs(ours, theirs)


def test_lost_messages_keep_the_numpy_passes(always_compiled):
    law, s0 = _law(10, 2, "ellipse", seed=10)
    graph = build_graph("cycle", 10, seed=0)
    theirs = reference_faults(law, s0, graph, 20, estimator="flow", loss=0.2, seed=3)
    ours = run_with_faults(law, s0, graph, 20, estimator="flow", loss=0.2, seed=3)
    _same_fault_runs(ours, theirs)
    assert ours.lost == theirs.lost > 0
    assert flow_kernel_for(LawArrays.of(law), 10) is not None     # the loop exists, loss keeps it out


def test_a_flow_sensor_driven_onto_the_target_fails_as_in_the_numpy_passes(monkeypatch):
    # sensor 0 sits above the target at altitude 1 with altitude 0 asked: its bearing is an
    # eigenvector of its G_hat, so V_I pushes it nowhere, and h k_E 2 = 1 moves it onto p
    law = Law(p=np.zeros(3), c=np.ones(3), potential=Altitude((0.0, 2.0, -1.0)), k_E=1.0, h=0.5)
    s0 = np.array([[0.0, 0.0, 1.0], [3.0, 0.0, 2.0], [-1.0, 2.0, -1.0]])
    graph = build_graph("cycle", 3, seed=0)
    messages = []
    for minimum in (0, 10 ** 9):
        monkeypatch.setattr(fused, "MIN_SENSORS", minimum)
        with pytest.raises(PlacementError) as caught:
            run_with_faults(law, s0, graph, 3, estimator="flow")
        messages.append(str(caught.value))
    assert messages[0] == messages[1] == "a sensor is at the target (range 0); its bearing is undefined"
