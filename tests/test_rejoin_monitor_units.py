"""Rejoin without processes: a liveliness token that comes back (departures), and the
monitor's record of an agent that left and rejoined (collector, fault watch)."""

import time
import types

import numpy as np
import zenoh

from agents.monitor.collector import Collector
from agents.monitor.faultwatch import FaultWatch
from agents.plan import plan_run
from agents.transport import wire
from agents.transport.departures import GRACE_S, Departures
from swarm_util import make_scenario, random_positions


class _Session:
    """Just what Departures declares; the test calls its token callback itself."""

    def liveliness(self):
        return types.SimpleNamespace(declare_subscriber=lambda key, cb, history: types.SimpleNamespace())

    def declare_subscriber(self, key, cb):
        return types.SimpleNamespace()

    def declare_publisher(self, key, **kw):
        return types.SimpleNamespace()


def _token(keys, j, kind):
    return types.SimpleNamespace(key_expr=keys.alive(j), kind=kind)


def test_a_token_that_comes_back_is_alive_again_not_in_the_run_until_readmitted():
    keys, posts = wire.Keys("t1"), []
    deps = Departures(_Session(), keys, 0, 4, dict.fromkeys(wire.DROP_REASONS, 0), lambda: posts.append(1))
    put, delete = zenoh.SampleKind.PUT, zenoh.SampleKind.DELETE
    deps._on_token(_token(keys, 2, put))
    assert not deps.gone(2) and not deps.alive_again(2)
    deps._on_token(_token(keys, 2, delete))
    deps._gone[2] -= GRACE_S  # as if the grace had passed
    assert deps.gone(2) and deps.departed() == {2}
    assert deps.rejoin(2) is False                    # nobody to re-admit: no new process yet
    deps._on_token(_token(keys, 2, put))              # a new process declared alive/2
    assert deps.alive_again(2) and deps.gone(2) and deps.departed() == {2}   # a wait for the old one still ends
    deps._on_token(_token(keys, 2, delete))           # ... and it died before its re-admission
    assert not deps.alive_again(2) and deps.departed() == {2}
    deps._on_token(_token(keys, 2, put))              # a third process
    assert deps.rejoin(2) is True
    assert not deps.gone(2) and deps.departed() == set() and not deps.alive_again(2)
    deps._on_token(_token(keys, 2, delete))           # once re-admitted, a removal is a new departure
    deps._gone[2] -= GRACE_S
    assert deps.gone(2) and deps.departed() == {2}
    assert len(posts) == 3                            # every removal nudged the main thread


def _ring(n=5):
    return make_scenario("ring", random_positions(n, 2, seed=3), [0.0, 0.0], control={"steps": 20},
                         network={"graph": "cycle", "estimator": "flow", "timeout_s": 2.0})


def _report(collector, sc, i, first, count, value=0.0):
    width = sc.dim + sc.dim ** 2 + len(wire.DROP_REASONS) + len(wire.TRAFFIC)
    rows = np.full((count, width), value)
    rows[:, :sc.dim] = sc.positions[i] + value
    rows[:, sc.dim:sc.dim + sc.dim ** 2] = np.eye(sc.dim).ravel()
    return collector.add(wire.Message(wire.TELEMETRY, i, first, count, 1, -1, rows.ravel()))


def test_the_monitor_counts_a_rejoined_agent_again_from_its_rejoin_step():
    sc = _ring()
    plan = plan_run(sc)
    watch, collector = FaultWatch(sc, plan), Collector(sc, plan)
    for i in range(sc.n):
        assert _report(collector, sc, i, 0, 6 if i == 2 else 9, value=0.5) is None
    watch.token_lost(2)
    assert watch.depart([2], collector) is None
    assert collector.complete == 8 and collector.needed[6] == sc.n - 1   # depart() updated it
    watch.token_back(2)
    collector.rejoin(2, 12)
    watch.rejoined(2, 12, watch._token_back[2] + 0.5, 0.25)
    assert list(collector.needed[:6]) == [5] * 6 and list(collector.needed[6:12]) == [4] * 6
    assert list(collector.needed[12:]) == [5] * 9
    assert _report(collector, sc, 2, 8, 2) == "stale"   # the steps it was away stay empty
    for i in range(sc.n):
        if i != 2:
            assert _report(collector, sc, i, 9, 12) is None
    assert collector.update() == 11                      # step 12 waits for the rejoiner
    assert _report(collector, sc, 2, 12, 9) is None
    assert collector.update() == 20
    alive = collector.alive_mask(21)
    assert alive[:6, 2].all() and not alive[6:12, 2].any() and alive[12:, 2].all()
    history = collector.history()
    assert np.array_equal(history.positions[6:12, 2], np.repeat(history.positions[5:6, 2], 6, axis=0))
    block = watch.block([i for i in range(sc.n) if i not in watch.departed], {})
    (left,), (back,) = block["departed"], block["rejoined"]
    assert left["agent"] == 2 and left["last_step"] == 5 and back["step"] == 12
    assert abs(back["detection_s"] - 0.25) < 1e-6 and block["survivors"] == list(range(sc.n))
    assert watch.depart([2], collector) is None          # it may leave again: a second departure
    assert [e["last_step"] for e in watch.block([], {})["departed"]] == [5, 20]


class _Proc:
    def __init__(self, code=None):
        self.code = code

    def poll(self):
        return self.code


def test_the_supervisor_restarts_a_dead_agent_after_restart_after_s_once_and_never_a_finished_one():
    from agents.engines.supervisor import Supervisor

    sc = _ring()
    children = types.SimpleNamespace(procs={"agent 1": _Proc(), "agent 3": _Proc()})
    started = []
    sup = Supervisor(None, wire.Keys("t2"), plan_run(sc), children, None, {1: 0.2, 3: 0.2},
                     lambda i, name: started.append((i, name)) or _Proc())
    sup._restart_agents()
    assert started == []                                    # both still run
    children.procs["agent 1"].code, children.procs["agent 3"].code = -9, 0   # killed; finished the run
    sup._restart_agents()
    assert started == []                                    # not before restart_after_s
    time.sleep(0.25)
    sup._restart_agents()
    sup._restart_agents()
    assert started == [(1, "agent 1 restarted")] and set(sup.restarted) == {1}


def test_departures_follow_the_neighbours_tokens_until_the_start_then_every_agents_once():
    keys, declared = wire.Keys("t2"), []

    class Recording(_Session):
        def liveliness(self):
            return types.SimpleNamespace(declare_subscriber=lambda key, cb, history=False:
                                         declared.append((key, cb, history)) or types.SimpleNamespace())

    deps = Departures(Recording(), keys, 3, 8, dict.fromkeys(wire.DROP_REASONS, 0), lambda: None, watch=[2, 4])
    assert [(k, h) for k, _, h in declared] == [(keys.alive(2), True), (keys.alive(4), True)]
    deps.watch_all()
    deps.watch_all()                                  # once only
    assert [(k, h) for k, _, h in declared[2:]] == [(keys.all_alive, False)]
    every = declared[2][1]
    put, delete = zenoh.SampleKind.PUT, zenoh.SampleKind.DELETE
    every(_token(keys, 6, delete))                    # a non-neighbour leaves: seen from the start on
    assert deps.gone(6)
    declared[0][1](_token(keys, 2, delete))           # neighbour 2 leaves, on its own subscriber
    declared[0][1](_token(keys, 2, put))              # ... and a new process is alive again
    every(_token(keys, 2, delete))                    # the old token's removal on the other one: not counted twice
    assert deps.gone(2) and deps.alive_again(2)


def test_nudges_during_the_done_grace_do_not_start_a_grace_of_their_own(monkeypatch):
    """A token that goes after step 0 waits DONE_GRACE_S for its DONE, then departs, however often
    a nudge (the launcher's GONE notice every 0.25 s, another token) wakes the monitor meanwhile.

    Every poll of the wait here handles a nudge, as the wake of a notice does: a nudge that
    began a grace of its own inside the wait would nest without end (RecursionError here;
    in a run, the monitor waited until its no-telemetry timeout failed the run).
    """
    import agents.monitor.monitor as monitor_module
    from agents.monitor.monitor import Monitor

    monkeypatch.setattr(monitor_module, "DONE_GRACE_S", 0.05)
    sc = _ring()
    plan = plan_run(sc)
    mon = Monitor.__new__(Monitor)
    mon.faults, mon.collector = FaultWatch(sc, plan), Collector(sc, plan)
    for i in range(sc.n):
        assert _report(mon.collector, sc, i, 0, 1) is None
    assert mon.collector.update() == 0 and mon.collector.complete == 0     # step 0 done: the run started
    mon.launcher_pid, mon.interrupted, mon.fusion, mon._rejoin_news = None, False, None, {}
    mon._silence_started, mon._in_grace, mon.started = False, False, True
    mon.done, mon.left = set(), {3}
    mon.faults.token_lost(3)
    polls = []

    def poll(period_s):
        polls.append(period_s)
        time.sleep(period_s)
        mon._check_flags()              # the nudge of a notice, handled inside the wait

    mon._poll = poll
    t0 = time.monotonic()
    mon._check_flags()
    assert list(mon.faults.departed) == [3] and mon.faults.departed[3]["last_step"] == 0
    assert len(polls) >= 2 and time.monotonic() - t0 < 30.0   # one grace, not one per nudge


def test_an_agent_that_leaves_before_step_0_is_named_to_every_agent():
    """After START and before step 0 is complete the monitor departs an agent whose token went
    and publishes GONE naming it; an agent's link counts it out of the run on that notice
    (a non-neighbour follows the tokens only from START on: it may have missed the removal)."""
    from agents.monitor.monitor import Monitor
    from agents.transport.robust_link import RobustLink

    sc = _ring()
    plan = plan_run(sc)
    mon = Monitor.__new__(Monitor)
    mon.faults, mon.collector = FaultWatch(sc, plan), Collector(sc, plan)
    mon.launcher_pid, mon.interrupted, mon.fusion, mon._rejoin_news = None, False, None, {}
    mon._silence_started, mon._in_grace, mon.started = False, False, True
    mon.done, mon.left = set(), {3}
    sent = []
    mon._send = lambda kind, payload=(), step=-1: sent.append((kind, list(payload)))
    mon._check_flags()
    assert list(mon.faults.departed) == [3] and mon.faults.departed[3]["never_started"]
    assert sent == [(wire.GONE, [3.0])]
    mon._check_flags()
    assert sent == [(wire.GONE, [3.0])]                  # once: 3 is departed now

    keys = wire.Keys("t2")
    link = RobustLink.__new__(RobustLink)
    link.i, link.n, link.drops, link.gone_notices = 0, sc.n, dict.fromkeys(wire.DROP_REASONS, 0), set()
    link.departures = Departures(_Session(), keys, 0, sc.n, link.drops, lambda: None, watch=[1, 4])
    link._control_message(wire.Message(wire.GONE, wire.LAUNCHER, -1, -1, 0, -1, np.array([2.0])))
    assert link.departures.departed() == set() and link.gone_notices == {2}   # the launcher's: start-up only
    link._control_message(wire.Message(wire.GONE, wire.MONITOR, -1, -1, 0, -1, np.array([3.0, 0.0, 9.0])))
    assert link.departures.departed() == {3}             # not itself, not an id outside the run
