"""The monitor's wait, after a DIVERGED report, for the steps before it (no processes)."""

import time
import types

import numpy as np
import pytest

from agents.monitor.collector import Collector
from agents.monitor.messages import RunFailed
from agents.plan import plan_run
from agents.transport import wire
from swarm_util import make_scenario, random_positions


def _report(collector, sc, i, first, count):
    width = sc.dim + sc.dim ** 2 + len(wire.DROP_REASONS) + len(wire.TRAFFIC)
    rows = np.zeros((count, width))
    rows[:, :sc.dim] = sc.positions[i]
    rows[:, sc.dim:sc.dim + sc.dim ** 2] = np.eye(sc.dim).ravel()
    return collector.add(wire.Message(wire.TELEMETRY, i, first, count, 2, -1, rows.ravel()))


def _monitor(monkeypatch, grace_s):
    import agents.monitor.messages as messages
    from agents.monitor.monitor import Monitor

    monkeypatch.setattr(messages, "DONE_GRACE_S", grace_s)
    sc = make_scenario("ring", random_positions(4, 2, seed=5), [0.0, 0.0], control={"steps": 20},
                       network={"graph": "cycle", "timeout_s": 30.0})
    mon = Monitor.__new__(Monitor)
    mon.scenario, mon.n, mon.collector = sc, sc.n, Collector(sc, plan_run(sc))
    mon.watchdog = types.SimpleNamespace(timeout_s=30.0)
    mon._diverging, mon._send = False, lambda kind, payload=(), step=-1: None
    mon.done, mon.left = set(), set(range(sc.n))   # every token has gone already
    for i in range(sc.n):
        assert _report(mon.collector, sc, i, 0, 3 if i else 8) is None   # agent 0 flushed up to step 7
    mon.collector.update()
    mon.collector.note_diverged(8, "the positions stopped being finite")
    return sc, mon


def test_telemetry_that_arrives_after_every_token_went_is_still_waited_for(monkeypatch):
    """The tokens' removals overtook the last telemetry of agents 1-3 (steps 3-7): the monitor
    waits for it before it judges the run, so the steps before the divergence are all there."""
    sc, mon = _monitor(monkeypatch, 5.0)
    polls = []

    def poll(period_s):
        polls.append(period_s)
        if len(polls) == 3:   # the flushed batches arrive on the third look
            for i in range(1, sc.n):
                assert _report(mon.collector, sc, i, 3, 5) is None
            mon.collector.update()

    mon._poll = poll
    with pytest.raises(RunFailed, match="diverged at step 8"):
        mon._on_diverged()
    assert mon.collector.complete == 7 and len(polls) == 3


def test_the_wait_after_every_agent_ended_is_bounded(monkeypatch):
    sc, mon = _monitor(monkeypatch, 0.2)
    mon._poll = lambda period_s: time.sleep(period_s)
    t0 = time.monotonic()
    with pytest.raises(RunFailed, match="diverged at step 8"):
        mon._on_diverged()
    assert 0.2 <= time.monotonic() - t0 < 10.0 and mon.collector.complete == 2
