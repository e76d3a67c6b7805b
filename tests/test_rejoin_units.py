"""Re-admission of a sensor that left (estimator "flow"): the invariant sum x = sum phi over the
sensors in the run, by hand on a path of three and in the reference model of a rejoin."""

import numpy as np
import pytest

from consensus.faults.runs import run_with_faults
from consensus.estimators.base import Hood
from consensus.estimators.flow import FlowNode
from consensus.network.graphs import build_graph, local_weights
from consensus.problem.law import Law
from consensus.problem.placement import local_term
from consensus.problem.potentials import Altitude


def _round(state, nbrs):
    """One flow round of every sensor in ``nbrs`` (each one's node, in id order)."""
    hoods = {}
    for i in sorted(nbrs):
        w_ii, w = local_weights(i, {i: len(nbrs[i]), **{j: len(nbrs[j]) for j in nbrs[i]}}, nbrs[i])
        hoods[i] = Hood(i, w_ii, tuple(sorted(w)), tuple(w[j] for j in sorted(w)))
    out = {i: state[i].message(0, hoods[i]) for i in sorted(nbrs)}
    for i in sorted(nbrs):
        state[i].update(0, hoods[i], [out[j][i] for j in hoods[i].ids])


def _x(state, i):
    return float(state[i].x[0])


def test_a_path_of_three_by_hand_leave_and_rejoin():
    # Path 0 - 1 - 2, scalar terms phi = (1, 2, 4), Metropolis weights 1 / (1 + max degree) = 1/3.
    phi = {i: [v] for i, v in enumerate((1.0, 2.0, 4.0))}
    nbrs = {0: {1}, 1: {0, 2}, 2: {1}}
    state = {i: FlowNode(phi[i]) for i in nbrs}
    _round(state, nbrs)
    # A_01 = 1/3, A_10 = 2/3, A_12 = 2/3, A_21 = 4/3: x0 = 1 + 1/3, x1 = 2 - 1/3 + 2/3, x2 = 4 - 2/3.
    assert [_x(state, i) for i in range(3)] == pytest.approx([4 / 3, 7 / 3, 10 / 3], abs=1e-15)
    # Sensor 2 leaves: 1 forgets f_12 = -2/3, so x1 = 2 - 1/3 = 5/3 and x0 + x1 = 3 = phi0 + phi1.
    state[1].forget(2)
    state[1].refresh()
    del state[2]
    assert _x(state, 0) + _x(state, 1) == pytest.approx(3.0, abs=1e-15)
    # Sensor 2 rejoins: x2 = phi2 = 4, no flow on the edge (1, 2) at either end: the sum is 7.
    nbrs = {0: {1}, 1: {0, 2}, 2: {1}}
    state[1].admit(2)
    state[1].refresh()
    state[2] = FlowNode(phi[2])
    state[2].admit(1)
    assert (_x(state, 1), _x(state, 2)) == (5 / 3, 4.0)
    assert sum(_x(state, i) for i in range(3)) == pytest.approx(7.0, abs=1e-15)
    # The next round: w_12 = 1/3 again; A_12 = 5/9, A_21 = 4/3 on the new edge; A_01 = 1/3 + 4/9,
    # A_10 = 2/3 + 5/9 on the old one. x0 = 1 - (7/9 - 11/9) = 13/9, x1 = 2 - (11/9 - 7/9) - (5/9 - 12/9)
    # = 2 - 4/9 + 7/9 = 21/9, x2 = 4 - (4/3 - 5/9) = 29/9: the sum is 63/9 = 7.
    _round(state, nbrs)
    assert [_x(state, i) for i in range(3)] == pytest.approx([13 / 9, 21 / 9, 29 / 9], abs=1e-15)


def test_admit_forgets_any_old_table_entry_of_the_edge():
    node = FlowNode([0.0, 0.0])
    node.sent, node.flows = {1: [1.0, 1.0], 3: [2.0, 2.0]}, {1: [-1.0, -1.0], 3: [1.0, 1.0]}
    node.admit(3)
    assert list(node.sent) == [1] and list(node.flows) == [1]


def _ring(n, seed=1, h=0.05):
    rng = np.random.default_rng(seed)
    z = np.r_[np.zeros(2), rng.uniform(4.0, 10.0, n - 2)]
    s0 = np.c_[rng.uniform(-8.0, 8.0, (n, 2)), z]
    law = Law(p=np.zeros(3), c=1.0 / rng.uniform(0.8, 1.2, n),
              potential=Altitude(tuple(z)), k_I=10.0, k_E=1.0, h=h)
    return law, s0, build_graph("cycle", n, seed=0)


def _mass_gap(law, h, k, n_alive=None):
    """Return max |sum x - sum phi| / max |sum phi| over the sensors in the run at recorded step k.

    ``x_i = G_hat_i / n_alive_i``; ``n_alive``: each sensor's count, if not all the same.
    """
    alive = h.alive[k]
    n_alive = np.full(len(alive), alive.sum()) if n_alive is None else np.asarray(n_alive)
    total_x = (h.G_hat[k][alive] / n_alive[alive][:, None, None]).sum(axis=0)
    total_phi = sum(local_term(h.positions[k][i], law.p, law.c[i]) for i in np.flatnonzero(alive))
    return np.abs(total_x - total_phi).max() / np.abs(total_phi).max()


def test_the_reference_rejoin_keeps_the_mass_of_the_sensors_in_the_run():
    law, s0, g = _ring(8)
    h = run_with_faults(law, s0, g, 80, rounds_per_step=2, estimator="flow", departures={3: 20}, rejoins={3: 40})
    assert h.alive[20, 3] and not h.alive[21:40, 3].any() and h.alive[40:, 3].all()
    assert np.array_equal(h.positions[40, 3], s0[3])              # a fresh process starts where the scenario put it
    assert np.array_equal(h.positions[21:40, 3], np.repeat(h.positions[20:21, 3], 19, axis=0))
    # The rejoiner's first estimate is n_alive phi at its initial position.
    assert np.array_equal(h.G_hat[40, 3], 8 * local_term(s0[3], law.p, law.c[3]))
    for k in (20, 21, 39, 41, 60, 80):
        assert _mass_gap(law, h, k) < 1e-12, k
    # Step 40's estimates of the others were made at the end of step 39, with 7 sensors in the run.
    assert _mass_gap(law, h, 40, n_alive=[7, 7, 7, 8, 7, 7, 7, 7]) < 1e-12


def test_rejoins_are_checked():
    law, s0, g = _ring(6)
    with pytest.raises(ValueError, match="does not leave before"):
        run_with_faults(law, s0, g, 10, estimator="flow", departures={2: 5}, rejoins={2: 5})
    with pytest.raises(ValueError, match="need estimator 'flow'"):
        run_with_faults(law, s0, g, 10, estimator="dac", departures={2: 5}, rejoins={2: 8})


def test_after_a_rejoin_all_n_reach_the_optimum():
    law, s0, g = _ring(6, h=0.2)
    h = run_with_faults(law, s0, g, 800, rounds_per_step=4, estimator="flow", departures={2: 50},
                        rejoins={2: 120})
    assert h.alive[-1].all()
    assert abs(h.optimality_error[-1]) < 1e-8 and h.consensus_error[-1] < 1e-6


def _crash(**extra):
    from scenarios import load_scenario

    crash = ", ".join(f"{k} = {v!r}".replace("'", '"') for k, v in {"agent": 4, "step": 150, **extra}.items())
    return load_scenario("faults-cycle10-kill", [f"faults.crashes=[{{{crash}}}]"])


def test_restart_after_s_is_read_and_checked():
    from scenarios.fields import ScenarioError

    assert _crash(restart_after_s=1.5)["faults"]["crashes"][0]["restart_after_s"] == 1.5
    assert "restart_after_s" not in _crash()["faults"]["crashes"][0]
    assert _crash(mode="exit", restart_after_s=2)["faults"]["crashes"][0]["restart_after_s"] == 2.0
    with pytest.raises(ScenarioError, match=r"^faults.crashes\[0\].restart_after_s: expected a number > 0"):
        _crash(restart_after_s=0)
    with pytest.raises(ScenarioError, match=r"^faults.crashes\[0\].restart_after_s: expected a number"):
        _crash(restart_after_s="soon")
    from scenarios import load_scenario

    with pytest.raises(ScenarioError, match=r"restart_after_s: a sensor rejoins only with network.estimator"):
        load_scenario("faults-cycle10-kill", ["network.estimator=dac",
                                              "faults.crashes=[{agent = 4, step = 150, restart_after_s = 1.0}]"])
    with pytest.raises(ScenarioError, match=r"faults.stalls\[0\]"):
        load_scenario("faults-cycle10-kill", ["faults.stalls=[{agent = 1, step = 5, restart_after_s = 1.0}]"])
