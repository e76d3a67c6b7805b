"""The fault-robust "flow" estimator against "dac", theory and the invariant it keeps."""

import numpy as np
import pytest

from consensus.estimators.dac import run_distributed
from consensus.faults.runs import run_with_faults
from consensus.estimators.base import Hood
from consensus.estimators.flow import FlowNode
from consensus.faults.loss import loss_draw
from consensus.network.graphs import GraphError, build_graph
from consensus.problem.law import Law
from consensus.problem.placement import local_term
from consensus.problem.potentials import Altitude


def _ring(n, seed=1):
    rng = np.random.default_rng(seed)
    z = np.r_[np.zeros(2), rng.uniform(4.0, 10.0, n - 2)]
    s0 = np.c_[rng.uniform(-8.0, 8.0, (n, 2)), z]
    law = Law(p=np.zeros(3), c=1.0 / rng.uniform(0.8, 1.2, n),
              potential=Altitude(tuple(z)), k_I=10.0, k_E=1.0, h=0.05)
    return law, s0, build_graph("cycle", n, seed=0)


@pytest.mark.parametrize("m", [1, 3])
def test_flow_without_faults_is_dac(m):
    law, s0, g = _ring(8)
    dac = run_distributed(law, s0, g, 200, rounds_per_step=m)
    flow = run_with_faults(law, s0, g, 200, rounds_per_step=m, estimator="flow")
    # Round-off only: x_i = phi_i - sum_j f_ij cancels running sums of all the rounds so far,
    # so the difference may grow by an ulp a round: R eps relative (measured 1.3e-14 and
    # 3.3e-14 for G_hat, R eps = 4.4e-14 and 1.3e-13).
    tol = 200 * m * np.finfo(float).eps
    assert np.abs(flow.positions - dac.positions).max() <= tol * np.abs(dac.positions).max()
    assert np.abs(flow.G_hat - dac.G_hat).max() <= tol * np.abs(dac.G_hat).max()


def test_fault_simulator_dac_is_bit_identical_to_run_distributed():
    law, s0, g = _ring(8)
    dac = run_distributed(law, s0, g, 50, rounds_per_step=2)
    sim = run_with_faults(law, s0, g, 50, rounds_per_step=2, estimator="dac")
    assert np.array_equal(sim.positions, dac.positions)
    assert np.array_equal(sim.G_hat, dac.G_hat)


def test_flow_keeps_the_survivors_mass_after_a_departure():
    law, s0, g = _ring(10)
    h = run_with_faults(law, s0, g, 60, rounds_per_step=2, estimator="flow", departures={4: 20})
    for k in (20, 21, 40, 60):
        alive = h.alive[k]
        n_alive = alive.sum()
        total_x = h.G_hat[k][alive].sum(axis=0) / n_alive
        total_phi = sum(local_term(h.positions[k][i], law.p, law.c[i]) for i in np.flatnonzero(alive))
        assert np.abs(total_x - total_phi).max() < 1e-12 * np.abs(total_phi).max()
    assert not h.alive[-1][4] and h.alive[-1].sum() == 9


@pytest.mark.slow
def test_departure_biases_dac_but_not_flow():
    law, s0, g = _ring(10)
    kw = dict(rounds_per_step=5, departures={3: 100})
    flow = run_with_faults(law, s0, g, 2500, estimator="flow", **kw)
    dac = run_with_faults(law, s0, g, 2500, estimator="dac", **kw)
    assert flow.consensus_error[-1] < 1e-6
    assert flow.optimality_error[-1] < 1e-8
    assert dac.consensus_error[-1] > 1e-2      # the permanent bias of first-order dac


@pytest.mark.slow
def test_flow_converges_under_message_loss_where_dac_does_not():
    law, s0, g = _ring(8)
    kw = dict(rounds_per_step=5, loss=0.1, seed=3)
    flow = run_with_faults(law, s0, g, 2500, estimator="flow", **kw)
    dac = run_with_faults(law, s0, g, 2500, estimator="dac", **kw)
    assert flow.consensus_error[-1] < 1e-6
    assert dac.consensus_error[-1] > 1e-3


def test_disconnecting_departure_is_an_error():
    law, s0, _ = _ring(5)
    star = build_graph("star", 5, seed=0)
    with pytest.raises(GraphError, match="disconnected"):
        run_with_faults(law, s0, star, 10, departures={0: 3})


def test_flows_are_antisymmetric_after_an_exchange():
    rng = np.random.default_rng(0)
    x_i, x_j = rng.normal(size=(2, 9))
    phi = rng.normal(size=9)
    node_i, node_j = FlowNode(phi.tolist()), FlowNode(rng.normal(size=9).tolist())
    node_i.x, node_j.x = x_i.tolist(), x_j.tolist()
    hood_i, hood_j = Hood(0, 0.75, (1,), (0.25,)), Hood(1, 0.75, (0,), (0.25,))
    a_i, a_j = node_i.message(0, hood_i), node_j.message(0, hood_j)
    node_i.update(0, hood_i, [a_j[0]])
    node_j.update(0, hood_j, [a_i[1]])
    np.testing.assert_array_equal(node_i.flows[1], [-v for v in node_j.flows[0]])
    np.testing.assert_allclose(node_i.x, phi - 0.25 * (x_i - x_j), atol=1e-15)


def test_loss_draw_is_uniform_and_stateless():
    u = np.array([loss_draw(5, i, j, k, r) for i in range(10) for j in range(10)
                  for k in range(20) for r in range(5)])
    assert abs(u.mean() - 0.5) < 0.01
    assert abs((u < 0.1).mean() - 0.1) < 0.01
    assert loss_draw(5, 1, 2, 3, 4) == loss_draw(5, 1, 2, 3, 4)
    assert loss_draw(5, 1, 2, 3, 4) != loss_draw(5, 2, 1, 3, 4)
