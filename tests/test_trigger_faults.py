"""Event-triggered and compressed rounds under ``[faults]``: departures and lost messages (the
survivors' sum invariant, the engines bit for bit, the counts) and the refusals of what they do not survive."""

import networkx as nx
import numpy as np
import pytest

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.engines.reference_faults import run_recorded
from agents.engines.vectorized import run_vectorized
from consensus.estimators.base import MISSED, Hood, Setup
from consensus.estimators.dac import DAC
from consensus.estimators.flow import FLOW
from consensus.estimators.rounds import Rounds
from consensus.estimators.sparse import SparseEstimator
from consensus.estimators.sparse_loss import LossySparseEstimator
from consensus.network.compress import parse_compress
from consensus.network.graphs import edges_of
from consensus.problem.placement import local_term
from scenarios import load_scenario
from swarm_util import assert_refused, completed, turns

#: The shipped crash scenario (a ring of ten in 3D, 4 rounds a step, agent 4 leaves at step 150).
KILL = "faults-cycle10-kill"
#: The step of the crash in the engines' comparison below, and the length of its runs.
KILL_AT, KILL_STEPS = 60, 90
SETTINGS = {
    "trigger": ["network.trigger=0.01"],
    "compress": ["network.compress=\"quantize:8\""],
    "both": ["network.trigger=0.01", "network.compress=\"float16\"", "network.deadband=1e-3"],
}


def _sparse(inner, setting):
    if setting == "trigger":
        return SparseEstimator(inner, 0.05)
    if setting == "compress":
        return SparseEstimator(inner, 0.0, parse_compress("float16"))
    return SparseEstimator(inner, 0.05, parse_compress("topk:4"), shape=(0.0, 0.0, 1e-3))


def _rounds(estimator, *, leaves=None, loss=0.0, loss_until=None, steps=160, n=14, m=3, seed=4):
    """Rounds of ``estimator`` on a random 4-regular graph of ``n``, the local terms changing every
    step; ``leaves`` {step: sensor}, ``loss`` until step ``loss_until``, then none.

    Return every step's relative residual ``|sum_i x_i - sum_i phi_i| / sum_i |phi_i|`` over the
    sensors in the run, and the Rounds.
    """
    rng = np.random.default_rng(seed)
    graph = nx.random_regular_graph(4, n, seed=2)
    setup = Setup(n=n, dim=3, edges=edges_of(graph), weights="metropolis", rounds_per_step=m, robust=True)
    phi = rng.standard_normal((n, 9))
    net = Rounds(estimator, graph, setup, None, phi.tolist(), loss=loss, seed=seed)
    residuals = []
    for k in range(steps):
        if k == loss_until:
            net.loss = 0.0
        if k in (leaves or {}):
            net.depart(leaves[k])
        live = net.live()
        new = phi + 0.05 * 0.97 ** k * rng.standard_normal((n, 9))
        for i in live:
            net.nodes[i].inject(new[i].tolist(), phi[i].tolist())
        phi = new
        for r in range(m):
            net.round(k, r, live)
        total = np.sum([net.nodes[i].x for i in live], axis=0)
        residuals.append(np.abs(total - phi[live].sum(axis=0)).max() / np.abs(phi[live]).sum())
    return np.array(residuals), net


@pytest.mark.parametrize("setting, inner", turns(sorted(SETTINGS), [DAC, FLOW], ids=lambda e: e.name))
def test_departures_keep_the_sum_of_the_states_over_the_survivors(inner, setting):
    # Three sensors leave at steps 40, 70 and 100: after every step sum_i x_i = sum_i phi_i over
    # those still in the run.
    residuals, net = _rounds(_sparse(inner, setting), leaves={40: 3, 70: 8, 100: 11}, seed=11)
    live = net.live()
    assert len(live) == 14 - 3
    for i in live:  # nothing of a departed sensor is kept
        assert not set(net.nodes[i].flows) - set(live) and not set(net.nodes[i].copies) - set(live)
    assert residuals.max() < 1e-13, residuals.max()
    print(f"{inner.name} {setting}: the survivors' sum invariant held to {residuals.max():.1e} (relative)")


def test_without_forgetting_the_departed_flows_the_sum_drifts():
    # The yardstick of the test above: the same run, but the neighbours keep the flows of the one
    # that left, breaks the invariant by the departed sensor's share.
    n, size = 8, 4
    graph = nx.cycle_graph(n)
    setup = Setup(n=n, dim=2, edges=edges_of(graph), weights="metropolis", rounds_per_step=2, robust=True)
    phi = np.random.default_rng(1).standard_normal((n, size))
    net = Rounds(SparseEstimator(FLOW, 0.01), graph, setup, None, phi.tolist())
    for k in range(30):
        net.round(k, 0, net.live())
    kept = {i: dict(net.nodes[i].flows) for i in (2, 4)}
    net.depart(3)
    for i in (2, 4):
        net.nodes[i].flows[3] = kept[i][3]
    net.round(30, 0, net.live())
    live = net.live()
    gap = np.abs(np.sum([net.nodes[i].x for i in live], axis=0) - phi[live].sum(axis=0)).max()
    assert gap > 1e-3


def _messages_of(alive, m):
    """Messages of a run where every sensor alive sends (or skips) every round: m * n_alive a step."""
    return np.concatenate([[0], np.cumsum(m * alive[1:].sum(axis=1))])


@pytest.mark.parametrize("setting, estimator", turns(sorted(SETTINGS), ["flow", "dac"]))
def test_a_crash_reference_and_vectorized_give_the_same_bits_and_counts(estimator, setting):
    # The shipped crash moved from step 150 to step 60 (KILL_AT): the same departure, in 90 steps.
    sc = load_scenario(KILL, [f"network.estimator={estimator}", f"control.steps={KILL_STEPS}", *SETTINGS[setting],
                              f"faults.crashes=[{{agent = 4, step = {KILL_AT}, mode = \"kill\"}}]"])
    ref, vec = run_reference(sc), run_vectorized(sc)
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    r, v = ref.swarm, vec.swarm
    assert np.array_equal(r.positions, v.positions) and np.array_equal(r.G_hat, v.G_hat)
    assert np.array_equal(r.alive, v.alive) and r.alive[-1].sum() == 9 and not r.alive[-1][4]
    assert np.array_equal(r.messages_sent, v.messages_sent) and np.array_equal(r.bytes_sent, v.bytes_sent)
    # Every sensor alive sends or skips every round: 10 x 4 a step, then 9 x 4 from step KILL_AT on.
    assert np.array_equal(r.messages_sent, _messages_of(r.alive, 4))
    if setting == "trigger":  # a message is 40 + 9 x 8 bytes, a skip 0: some skipped
        assert r.bytes_sent[-1] % 112 == 0 and r.bytes_sent[-1] < 112 * r.messages_sent[-1]
    # The survivors' sum: G_hat_i = n_alive x_i, so sum_i G_hat_i / n_alive = sum_i phi_i = G.
    law = sc.law()
    for k in (KILL_AT - 1, KILL_AT, KILL_AT + 1, KILL_STEPS):
        live = np.flatnonzero(r.alive[k])
        G = sum(local_term(r.positions[k, i], law.p, law.c[i]) for i in live)
        total = r.G_hat[k, live].sum(axis=0) / len(live)
        assert np.abs(total - G).max() < 1e-12 * np.abs(G).max(), (k, np.abs(total - G).max())
    assert r.consensus_error[KILL_AT + 1] > r.consensus_error[KILL_AT - 1]  # the departure was felt


@pytest.mark.slow
@pytest.mark.parametrize("estimator, mode", [("flow", "exit"), ("dac", "kill")])
def test_a_crash_on_processes_gives_the_reference_bits_up_to_the_departure_then_the_survivors_sum(estimator, mode):
    sc = load_scenario(KILL, [f"network.estimator={estimator}", "control.steps=300", "network.trigger=0.01",
                              f"faults.crashes=[{{agent = 4, step = 100, mode = \"{mode}\"}}]"])
    proc = completed(run_processes(sc, quiet=True))
    (gone,) = proc.extra["faults"]["departed"]
    last = gone["last_step"]
    assert gone["agent"] == 4 and last >= 100
    assert proc.extra["messages"]["dropped_total"] == 0
    # The reference model of the departure the monitor recorded: the same bits up to it (after it,
    # each survivor counts the departure in n_alive at the step it learns of it: timing).
    ref = run_recorded(sc, {4: last}, {})
    p = proc.swarm
    assert np.array_equal(p.positions[:last + 1], ref.positions[:last + 1])
    assert np.array_equal(p.G_hat[:last + 1], ref.G_hat[:last + 1])
    assert np.array_equal(p.messages_sent[:last + 1], ref.messages_sent[:last + 1])
    assert np.array_equal(p.bytes_sent[:last + 1], ref.bytes_sent[:last + 1])
    law, live = sc.law(), np.flatnonzero(p.alive[-1])
    assert len(live) == 9 and 4 not in live
    G = sum(local_term(p.positions[-1, i], law.p, law.c[i]) for i in live)
    total = p.G_hat[-1, live].sum(axis=0) / len(live)
    assert np.abs(total - G).max() < 1e-12 * np.abs(G).max()
    assert p.optimality_error[-1] < 1e-3 and ref.optimality_error[-1] < 1e-3


@pytest.mark.parametrize("overrides, key", [
    (["faults.loss=0.1", "network.compress=\"float16\"", "network.estimator=\"dac\""], "network.compress"),
    (["faults.loss=0.1", "network.trigger=0.01", "network.estimator=\"dac\""], "network.trigger"),
    (["faults.loss=0.1", "network.trigger=0.01", "network.deadband=1e-3"], "network.deadband"),
    (["faults.crashes=[{agent = 4, step = 150, mode = \"kill\", restart_after_s = 1.0}]", "network.trigger=0.01"],
     "faults.crashes[0].restart_after_s"),
])
def test_what_the_sparse_rounds_do_not_survive_is_refused_naming_the_key(overrides, key, tmp_path, capsys):
    assert_refused(KILL, overrides, key, tmp_path / "out", capsys)


def test_tracking_stays_refused_naming_the_key(tmp_path, capsys):
    assert_refused("consensus-tracking-cycle8", ["network.trigger=0.01"], "network.trigger", tmp_path / "out",
                   capsys)


# -- lost messages: the running sums of consensus.estimators.sparse_loss ------------------------

LOSSY = {
    "trigger": lambda: LossySparseEstimator(FLOW, 0.01),
    "float16": lambda: LossySparseEstimator(FLOW, 0.0, codec=parse_compress("float16")),
    "trigger-topk": lambda: LossySparseEstimator(FLOW, 0.01, codec=parse_compress("topk:4")),
    "trigger-float32-no-feedback": lambda: LossySparseEstimator(FLOW, 0.01, (0.1, 0.01, 0.0),
                                                                parse_compress("float32"), feedback=False),
}


@pytest.mark.parametrize("form, leaves", turns(sorted(LOSSY), [None, {30: 3, 60: 8}],
                                                ids=lambda leaves: "loss" if leaves is None else "loss-and-departures"))
def test_after_losses_stop_the_running_sums_agree_to_the_bit_and_the_sum_holds_again(leaves, form):
    residuals, net = _rounds(LOSSY[form](), leaves=leaves, loss=0.2, loss_until=100)
    assert net.lost > 1000
    assert residuals[:100].max() > 1e-6             # a lost message does break the sum for a while
    assert residuals[100:].max() < 1e-13, residuals[100:].max()   # from the first step without loss on
    for i in net.live():                             # both ends of every edge hold the same B_j
        node = net.nodes[i]
        assert not node.doubt and set(node.sums) == net.nbrs[i]
        for j in node.sums:
            assert node.sums[j] == net.nodes[j].total and node.copies[j] == net.nodes[j].public
    print(f"{form}, loss {leaves}: residual up to {residuals[:100].max():.1e} under 20 % loss, "
          f"{residuals[100:].max():.1e} after it stopped ({net.lost} messages lost)")


@pytest.mark.parametrize("codec", [None, pytest.param("float16", marks=pytest.mark.slow)])
def test_the_increments_of_the_plain_sparse_form_stay_wrong_after_losses_stop(codec):
    # Why the form under loss exists: with the increments of consensus.estimators.sparse a lost
    # message leaves the two ends' flows (and, compressed, their copies) different for good.
    codec = None if codec is None else parse_compress(codec)
    residuals, _ = _rounds(SparseEstimator(FLOW, 0.01, codec), loss=0.2, loss_until=100)
    assert residuals[100:].min() > 1e-6


def test_a_lossy_message_carries_the_copy_the_sum_and_the_flag():
    # Sensor 1 of a path of three, one number; its state held still between rounds (x = its copy)
    # where the test wants a round in which it has not moved.
    node = LossySparseEstimator(FLOW, 0.1).node(Setup(n=3, dim=1, edges=((0, 1), (1, 2)), weights="metropolis",
                                                      rounds_per_step=1, robust=True), None, 1, [2.0])
    hood = Hood.of(1, 1.0 / 3.0, {0: 1.0 / 3.0, 2: 1.0 / 3.0})
    assert node.w == {0: 1.0 / 3.0, 2: 1.0 / 3.0}                      # Metropolis of the start degrees
    assert node.message(0, hood) == [2.0, 2.0, 0.0]                    # moved from the zero copy
    node.update(0, hood, [MISSED, [1.0, 1.0, 0.0]])                    # 0's message lost, 2's came
    assert node.doubt == {0} and node.sums == {0: [0.0], 2: [1.0]}
    assert node.x == [2.0 - (2.0 - 0.0) / 3.0 - (2.0 - 1.0) / 3.0]     # f_ij = w_ij (B_i - Bhat_j)
    node.x = list(node.public)
    assert node.message(1, hood) == [2.0, 4.0, 1.0]                    # not moved, but in doubt: sent, flagged
    node.update(1, hood, [None, [1.0, 2.0, 1.0]])                      # 0 skipped; 2 asks for a resend
    assert node.doubt == {0} and node.sums[0] == [0.0] and node.asked
    node.x = list(node.public)
    assert node.message(2, hood) == [2.0, 6.0, 1.0]                    # asked (and still in doubt)
    node.update(2, hood, [[3.0, 5.0, 0.0], None])                      # 0's sum comes: no doubt left
    assert node.doubt == set() and node.sums == {0: [5.0], 2: [3.0]} and node.copies[0] == [3.0]
    node.x = list(node.public)
    assert node.message(3, hood) is None and node.total == [8.0]       # nothing moved, nobody asks: a skip


def _settled(errors, tol=1e-6):
    """Return the step from which the optimality error stays below ``tol`` (None: it does not end there)."""
    above = np.flatnonzero(np.abs(errors) >= tol)
    start = int(above[-1]) + 1 if len(above) else 0
    return start if start < len(errors) else None


@pytest.mark.parametrize("setting", [["network.trigger=1e-4"], ["network.trigger=1e-4", "network.compress=\"float16\""]],
                         ids=["trigger", "trigger-float16"])
@pytest.mark.parametrize("crashes", ["[]", pytest.param("[{agent = 4, step = 150, mode = \"kill\"}]",
                                                      marks=pytest.mark.slow)], ids=["loss", "loss-kill"])
def test_under_loss_reference_and_vectorized_give_the_same_bits_and_counts_and_reach_the_optimum(crashes, setting):
    # Without a crash both runs settle near step 120: 200 steps leave the check its room; the
    # crash at step 150 needs the 400.
    base = [f"faults.crashes={crashes}", f"control.steps={200 if crashes == '[]' else 400}", *setting]
    sc = load_scenario(KILL, [*base, "faults.loss=0.1"])
    ref, vec = run_reference(sc), run_vectorized(sc)
    assert ref.status == vec.status == "completed", (ref.reason, vec.reason)
    r, v = ref.swarm, vec.swarm
    assert np.array_equal(r.positions, v.positions) and np.array_equal(r.G_hat, v.G_hat)
    assert np.array_equal(r.messages_sent, v.messages_sent) and np.array_equal(r.bytes_sent, v.bytes_sent)
    # A lost message was sent: counted as every other, 10 (9) sensors x 4 rounds a step.
    assert r.lost == v.lost and 0.08 < r.lost / (2 * r.messages_sent[-1]) < 0.12
    assert np.array_equal(r.messages_sent, _messages_of(r.alive, 4))
    # [xhat, B, flag] is 40 + 8 x 19 bytes, a skip 0; a float16 change 40 + 18.
    assert r.bytes_sent[-1] < 192 * r.messages_sent[-1]
    if len(setting) == 1:
        assert r.bytes_sent[-1] % 192 == 0
    else:  # every step: some absolute messages (192 bytes) and some float16 changes (58 bytes)
        for D in np.diff(r.bytes_sent):
            assert any((D - 192 * a) % 58 == 0 for a in range(D // 192 + 1)), D
    # The optimum of the survivors to 1e-6 (after the crash too) in about as many steps as without loss.
    clean = run_reference(load_scenario(KILL, [*base]))
    lossy, plain = _settled(r.optimality_error), _settled(clean.swarm.optimality_error)
    assert lossy is not None and plain is not None and lossy <= 1.1 * plain + 10, (lossy, plain)
    print(f"{crashes}: optimality below 1e-6 from step {lossy} with 10 % loss ({r.lost} lost), {plain} without; "
          f"bytes {r.bytes_sent[-1]} vs {clean.swarm.bytes_sent[-1]}")


@pytest.mark.slow
@pytest.mark.parametrize("crashes, compress", [
    ("[]", "none"), ("[{agent = 4, step = 100, mode = \"exit\"}]", "none"), ("[]", "quantize:8"),
    ("[{agent = 4, step = 100, mode = \"kill\"}]", "float16"),
], ids=["loss", "loss-exit", "loss-quantize8", "loss-kill-float16"])
def test_under_loss_processes_give_the_reference_bits_and_counts(crashes, compress):
    sc = load_scenario(KILL, [f"faults.crashes={crashes}", "control.steps=250", "network.trigger=1e-4",
                              "faults.loss=0.1", f"network.compress=\"{compress}\""])
    proc = completed(run_processes(sc, quiet=True))
    p, dropped = proc.swarm, proc.extra["messages"]["dropped"]
    assert sum(dropped.values()) == dropped["lost"] > 0               # nothing malformed or of the wrong length
    gone = proc.extra["faults"]["departed"]
    last = gone[0]["last_step"] if gone else 250
    assert [(d["agent"], d["last_step"]) for d in gone] == ([(4, 100)] if "4" in crashes else [])
    ref = run_recorded(sc, {4: last}, {}) if gone else run_reference(sc).swarm
    assert np.array_equal(p.positions[:last + 1], ref.positions[:last + 1])
    assert np.array_equal(p.G_hat[:last + 1], ref.G_hat[:last + 1])
    assert np.array_equal(p.messages_sent[:last + 1], ref.messages_sent[:last + 1])
    assert np.array_equal(p.bytes_sent[:last + 1], ref.bytes_sent[:last + 1])
    if not gone:
        assert dropped["lost"] == ref.lost
    assert p.optimality_error[-1] < 1e-5
