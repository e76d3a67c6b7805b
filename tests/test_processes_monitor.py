"""What the monitor of a processes run measures, and where the swarm stops, against theory
and the reference: Theorem 2's bound for unequal noise, and the early-stop agreement with a
slow agent."""

import os
import signal
import threading
import time
import tomllib

import numpy as np
import pytest
import zenoh

from agents.engines.launcher import run_processes
from agents.engines.reference import run_reference
from agents.results.summary import build_summary
from agents.transport import wire
from agents.transport.zconfig import client_config, open_router
from conftest import agent_processes
from scenarios import dump_toml, load_scenario, validate
from swarm_util import completed, explain

EPS = np.finfo(float).eps


def _fisher(s, p, c):
    """G = sum_i c_i^2 g_i g_i^T, computed here with einsum (not the code's sum)."""
    r = s - p
    g = r / np.linalg.norm(r, axis=-1, keepdims=True)
    return np.einsum("...i,...ia,...ib->...ab", c ** 2, g, g)


@pytest.mark.slow
def test_the_monitor_measures_theorem_2s_bound_for_unequal_noise():
    # c^2 = (4, 1, 1) in 2D: c_1^2 = 4 > (4 + 1 + 1) / 2, c_2^2 = 1 <= (1 + 1) / 1, so k0 = 1 and
    # the bound is (eq. 6) c_1^4 + (c_2^2 + c_3^2)^2 / (d - k0) = 16 + 4 = 20; Theorem 1's
    # (sum c^2)^2 / d = 18 is not reachable, and an error measured against it would stay at 2.
    sc = load_scenario("irregular-ellipse-2d-n3", ["network.graph=cycle", "network.rounds_per_step=2",
                                                    "control.steps=700"])
    assert np.array_equal(sc.c ** 2, [4.0, 1.0, 1.0])
    got = completed(run_processes(sc, quiet=True))
    summary = build_summary(got)
    assert summary["k0"] == 1 and summary["lower_bound"] == 20.0
    for history in (got.swarm, got.baseline):
        G = _fisher(history.positions, sc.target, sc.c)
        expected = np.sum(G * G, axis=(1, 2)) - 20.0
        # The same quantity summed in another order: a few ulps of ||G||^2 (about 20-36).
        assert np.max(np.abs(history.optimality_error - expected)) <= 64 * EPS * 36, explain(got)
    assert got.swarm.optimality_error[0] > 1.0
    assert 0.0 <= got.swarm.optimality_error[-1] < 1e-8        # the swarm reaches Theorem 2's bound
    assert summary["final"]["optimality_error"] == got.swarm.optimality_error[-1]
    # ... as the theory says it does: the heavy sensor's bearing orthogonal to the other two.
    g = got.swarm.positions[-1] - sc.target
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    assert abs(g[0] @ g[1]) < 1e-4 and abs(g[0] @ g[2]) < 1e-4
    ref = run_reference(sc)
    assert np.array_equal(ref.swarm.optimality_error, got.swarm.optimality_error)


class _Telemetry:
    """The last step each agent of a run reported, read from the run's telemetry keys."""

    def __init__(self, session, run_id):
        self.last, self._run = {}, wire.run_hash(run_id)
        self._sub = session.declare_subscriber(f"swarm/{run_id}/agent/*/telemetry", self._on)

    def _on(self, sample):
        try:
            msg = wire.decode(sample.payload.to_bytes(), self._run)
        except wire.Dropped:
            return
        if msg.kind == wire.TELEMETRY:
            # consecutive steps step .. step + round - 1 (agents.monitor.collector)
            self.last[msg.sender] = max(self.last.get(msg.sender, -1), msg.step + msg.round - 1)

    def close(self):
        self._sub.undeclare()


def _skew(agent, stop, stopped_s=0.02, running_s=0.02):
    """Freeze and thaw agent ``agent`` of this session's run until ``stop``: a slow agent."""
    pid = None
    while pid is None and not stop.is_set():
        pid = agent_processes().get(agent)
        time.sleep(0.01)
    frozen = 0
    try:
        while pid is not None and not stop.is_set():
            os.kill(pid, signal.SIGSTOP)
            frozen += 1
            time.sleep(stopped_s)
            os.kill(pid, signal.SIGCONT)
            time.sleep(running_s)
    except ProcessLookupError:
        pass
    finally:
        if pid is not None:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
    return frozen


#: One round per step, so that the agents of the path 0 - 1 - ... - 5 can be up to 5 steps
#: apart (a sensor is at most one round ahead of each neighbour) when the STOP comes.
SKEWS = {
    # plain dac; agent 0, at one end of the path, is frozen 20 ms of every 40 ms
    "frozen-agent": (["control.tolerance=1e-7", "network.rounds_per_step=1"], True),
    # the fault-surviving loop (estimator flow): every round message late by up to 3 ms
    "delayed-messages": (["control.tolerance=1e-7", "network.rounds_per_step=1", "network.estimator=flow"], False),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(SKEWS))
def test_early_stop_with_a_slow_agent_cuts_where_the_reference_does(case):
    overrides, freeze = SKEWS[case]
    sc = load_scenario("swarm-ellipse-path-2d", overrides)
    if not freeze:
        sc = validate({**tomllib.loads(dump_toml(sc.resolved)), "faults": {"delay_s": 0.003}})
    ref = run_reference(sc)
    cut = ref.swarm.steps
    assert 0 < cut < sc["control"]["steps"]
    router, endpoint = open_router()
    session = zenoh.open(client_config(endpoint))
    telemetry = _Telemetry(session, "early-stop")
    stop, frozen = threading.Event(), []
    skew = threading.Thread(target=lambda: frozen.append(_skew(0, stop)), daemon=True)
    try:
        if freeze:
            skew.start()
        got = run_processes(sc, connect=endpoint, run_id="early-stop", quiet=True)
    finally:
        stop.set()
        if freeze:
            skew.join(10.0)
        telemetry.close()
        session.close()
        router.close()
    completed(got)
    if freeze:
        assert frozen and frozen[0] > 10, frozen                 # it was slow indeed
    # Every agent stopped after one and the same step, past the cut (they agree on it later) ...
    assert set(telemetry.last) == set(range(sc.n)), telemetry.last
    assert len(set(telemetry.last.values())) == 1, telemetry.last
    (last,) = set(telemetry.last.values())
    assert cut < last < sc["control"]["steps"], (cut, last)
    # ... and the result is cut exactly where the reference stops, bit for bit.
    assert got.swarm.steps == cut, explain(got)
    assert np.array_equal(ref.swarm.positions, got.swarm.positions)
    assert np.array_equal(ref.swarm.G_hat, got.swarm.G_hat)
