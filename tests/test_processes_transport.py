"""The transport of one sensor over real Zenoh sessions: waits, wakes, drops, handshake."""

import threading
import time

import numpy as np
import pytest
import zenoh

from agents.transport import wire
from agents.transport.errors import Aborted, WaitTimeout
from agents.transport.link import SensorLink
from agents.transport.watchdog import MAX_TICK_S, MIN_TICK_S, TICKS_PER_TIMEOUT, Watchdog, tick_s
from agents.transport.zconfig import client_config, open_router
from swarm_util import load_allowance


@pytest.fixture
def router():
    session, endpoint = open_router()
    yield endpoint
    session.close()


@pytest.fixture
def clients(router):
    opened = []

    def make():
        s = zenoh.open(client_config(router))
        opened.append(s)
        return s

    yield make
    for s in opened:
        s.close()


def _settle():
    time.sleep(0.3)  # let declarations propagate through the router


def test_session_local_put_reaches_only_its_own_session(clients):
    a, b = clients(), clients()
    sub_a, sub_b = a.declare_subscriber("t/x"), b.declare_subscriber("t/x")
    _settle()
    a.put("t/x", b"local", allowed_destination=zenoh.Locality.SESSION_LOCAL)
    b.put("t/x", b"remote")
    _settle()
    got_a = [bytes(s.payload.to_bytes()) for s in iter(sub_a.try_recv, None)]
    got_b = [bytes(s.payload.to_bytes()) for s in iter(sub_b.try_recv, None)]
    assert got_a == [b"local", b"remote"]
    assert got_b == [b"remote"]


#: What a loaded machine (load 20+ on 2 cores) may add to a wake: the watchdog thread, the
#: zenoh thread that delivers the wake and this test's thread each wait their turn for a
#: core (swarm_util.load_allowance: 0.72 s), and the wait may straddle one more tick.
def _load_allowance(timeout_s):
    return load_allowance(3) + tick_s(timeout_s)


#: The timeouts of the timed watchdog tests: long enough that a wake one timeout late is
#: beyond 1.2 timeout_s + the load allowance (1.2 T + 0.72 + T / 10 < 2 T for T > 1.03 s).
TIMED_TIMEOUT_S = 1.25


def test_the_watchdog_tick_keeps_every_timeout_within_a_fifth():
    # A wake comes at most two ticks after the timeout (watchdog.tick_s): 1.2 x timeout_s.
    for timeout_s in (0.1, 0.4, 2.0, 3.0, 10.0, 30.0, 600.0):
        assert 0 < 2.0 * tick_s(timeout_s) <= 0.2 * timeout_s, timeout_s
    assert tick_s(1e-3) == MIN_TICK_S and tick_s(1e4) == MAX_TICK_S
    assert tick_s(2.0) == 2.0 / TICKS_PER_TIMEOUT


def _timed_wake(dog, sub, keys, key):
    """Start a wait on ``key``; return (seconds to the wake, the wake)."""
    t0 = time.monotonic()
    dog.waiting_key = key
    msg = wire.decode(sub.recv().payload.to_bytes(), keys.run)
    return time.monotonic() - t0, msg


@pytest.mark.slow  # two waits of TIMED_TIMEOUT_S: over two seconds
@pytest.mark.parametrize("startup_s", [0.0, 1.2 * TIMED_TIMEOUT_S])
def test_watchdog_ends_a_blocking_recv_within_timeout_and_a_fifth(clients, startup_s):
    # The clock starts with the wait: a start-up longer than timeout_s (100 agents on 2 cores)
    # must not time out the first wait at once, nor make it late.
    timeout_s = TIMED_TIMEOUT_S
    session = clients()
    keys = wire.Keys("wd1")
    sub = session.declare_subscriber(keys.state(1))
    dog = Watchdog(session, timeout_s, keys.run, 0)
    late = 1.2 * timeout_s + _load_allowance(timeout_s)
    try:
        time.sleep(startup_s)
        elapsed, msg = _timed_wake(dog, sub, keys, keys.state(1))
        assert msg.kind == wire.WAKE and dog.classify(msg) == "timeout"
        assert timeout_s <= elapsed <= late, elapsed
        # The same wait goes on: the next wake comes one timeout later, not at once.
        t0 = time.monotonic()
        msg = wire.decode(sub.recv().payload.to_bytes(), keys.run)
        assert dog.classify(msg) == "timeout"
        assert timeout_s - tick_s(timeout_s) <= time.monotonic() - t0 <= late
        dog.progress += 1
        assert dog.classify(msg) == "stale"
    finally:
        dog.close()


@pytest.mark.slow
def test_progress_restarts_the_watchdog_clock(clients):
    # Progress at half the timeout: the wake comes a whole timeout after the progress.
    timeout_s = TIMED_TIMEOUT_S
    session = clients()
    keys = wire.Keys("wd3")
    sub = session.declare_subscriber(keys.state(2))
    dog = Watchdog(session, timeout_s, keys.run, 0)
    try:
        t0 = time.monotonic()
        dog.waiting_key = keys.state(2)
        threading.Timer(0.5 * timeout_s, lambda: setattr(dog, "progress", dog.progress + 1)).start()
        msg = wire.decode(sub.recv().payload.to_bytes(), keys.run)
        elapsed = time.monotonic() - t0
        assert dog.classify(msg) == "timeout"
        assert 1.5 * timeout_s <= elapsed <= 1.5 * timeout_s + 2.0 * tick_s(timeout_s) + _load_allowance(timeout_s)
    finally:
        dog.close()


def test_watchdog_nudge_and_forged_wake(clients):
    session = clients()
    keys = wire.Keys("wd2")
    sub = session.declare_subscriber(keys.state(1))
    dog = Watchdog(session, 30.0, keys.run, 0)
    try:
        dog.waiting_key = keys.state(1)
        threading.Timer(0.2, dog.post).start()
        msg = wire.decode(sub.recv().payload.to_bytes(), keys.run)
        assert dog.classify(msg) == "nudge"
        forged = wire.decode(wire.encode(wire.WAKE, keys.run, 0, -1, -1, 0, [1.0, 1.0, 0.0]), keys.run)
        assert dog.classify(forged) is None
    finally:
        dog.close()


def test_a_nudge_posted_between_two_waits_reaches_the_next_wait(clients):
    # The main thread looked at its flags, a callback posts, then the wait begins: the
    # nudge must not be lost, or a departure noticed just then would wait for a timeout.
    timeout_s = 3.0
    session = clients()
    keys = wire.Keys("wd4")
    sub = session.declare_subscriber(keys.state(1))
    dog = Watchdog(session, timeout_s, keys.run, 0)
    try:
        dog.post()  # no wait is going on
        time.sleep(3 * tick_s(timeout_s))
        assert sub.try_recv() is None
        elapsed, msg = _timed_wake(dog, sub, keys, keys.state(1))
        assert dog.classify(msg) == "nudge"
        # It comes at the wait's first tick, long before the timeout.
        assert elapsed <= tick_s(timeout_s) + _load_allowance(timeout_s), elapsed
    finally:
        dog.close()


def _link(session, run_id, i, n, neighbours, timeout_s=5.0, d=2):
    return SensorLink(session, wire.Keys(run_id), i, n, neighbours, len(neighbours), (d, d), timeout_s)


def test_sensor_link_drops_and_counts_every_bad_message(clients):
    me, other = clients(), clients()
    link = _link(me, "drops", 0, 3, [1])
    keys = wire.Keys("drops")
    _settle()
    good, later = np.arange(4.0), np.arange(4.0) + 10

    def put(buf):
        other.put(keys.state(1), buf, congestion_control=zenoh.CongestionControl.BLOCK)

    state = lambda run, sender, step, rnd, x: wire.encode(wire.STATE, run, sender, step, rnd, 1, x)  # noqa: E731
    put(b"junk")                                                        # malformed
    put(state(wire.run_hash("another-run"), 1, 0, 0, good))             # foreign
    put(state(keys.run, 1, 0, 0, [1.0, np.nan, 0.0, 0.0]))              # non_finite
    put(state(keys.run, 1, 0, 0, [1.0, 2.0, 3.0]))                      # wrong_shape
    put(state(keys.run, 1, -3, 0, good))                                # stale
    put(state(keys.run, 99, 0, 0, good))                                # unknown_sender
    put(state(keys.run, 2, 0, 0, good))                                 # non_neighbour
    put(state(keys.run, 1, 0, 1, later))                                # early: kept
    put(state(keys.run, 1, 0, 2, [1e308, 1e308, -np.inf, 0.0]))         # non_finite, sum not finite
    put(state(keys.run, 1, 0, 2, [1e308, 1e308, 0.0, 0.0]))             # finite, only the sum overflows
    put(state(keys.run, 1, 0, 0, good))                                 # the one awaited
    try:
        assert link.receive(1, 0, 0) == tuple(good)
        assert link.receive(1, 0, 1) == tuple(later)
        assert link.receive(1, 0, 2) == (1e308, 1e308, 0.0, 0.0)
        expected = {"malformed": 1, "foreign": 1, "non_finite": 2, "wrong_shape": 1, "stale": 1,
                    "unknown_sender": 1, "non_neighbour": 1, "overflow": 0}
        assert {reason: link.drops[reason] for reason in expected} == expected
        assert sum(link.drops.values()) == 8
    finally:
        link.close()


@pytest.mark.slow
def test_sensor_link_times_out_on_a_silent_neighbour(clients):
    link = _link(clients(), "silent", 0, 2, [1], timeout_s=TIMED_TIMEOUT_S)
    try:
        t0 = time.monotonic()
        with pytest.raises(WaitTimeout, match="neighbour 1 for step 0 round 0"):
            link.receive(1, 0, 0)
        assert TIMED_TIMEOUT_S <= time.monotonic() - t0 <= 1.2 * TIMED_TIMEOUT_S + _load_allowance(TIMED_TIMEOUT_S)
    finally:
        link.close()


def test_abort_ends_a_wait_at_once(clients):
    me, monitor = clients(), clients()
    link = _link(me, "abort", 0, 2, [1], timeout_s=30.0)
    keys = wire.Keys("abort")
    _settle()
    _control_later(monitor, keys, wire.ABORT, 0.3)
    try:
        t0 = time.monotonic()
        with pytest.raises(Aborted):
            link.receive(1, 0, 0)
        # the ABORT at 0.3 s, through zenoh's thread to this one: far below the 30 s timeout
        assert time.monotonic() - t0 < 0.3 + _load_allowance(30.0)
    finally:
        link.close()


def test_handshake_proves_both_directions_and_carries_degrees(clients):
    a = _link(clients(), "hs", 0, 3, [1, 2])
    b = _link(clients(), "hs", 1, 3, [0])
    c = _link(clients(), "hs", 2, 3, [0])
    out = {}
    deadline = time.monotonic() + 20.0
    threads = [threading.Thread(target=lambda k=k, link=link: out.__setitem__(k, link.handshake(deadline)))
               for k, link in enumerate((a, b, c))]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(25.0)
        assert out == {0: {1: 1, 2: 1}, 1: {0: 2}, 2: {0: 2}}
        # after the handshake round 0 gets through in both directions
        a.send(0, 0, np.ones(4))
        b.send(0, 0, 2 * np.ones(4))
        assert b.receive(0, 0, 0) == (1.0,) * 4
        assert a.receive(1, 0, 0) == (2.0,) * 4
    finally:
        for link in (a, b, c):
            link.close()


def test_removed_neighbour_is_no_longer_awaited(clients):
    me, other = clients(), clients()
    link = _link(me, "shrink", 0, 3, [1, 2], timeout_s=0.5)
    keys = wire.Keys("shrink")
    _settle()
    other.put(keys.state(1), wire.encode(wire.STATE, keys.run, 1, 0, 0, 1, np.ones(4)))
    try:
        link.remove_neighbour(2)
        assert link.neighbours == [1]
        assert link.gather(0, 0) == [(1.0,) * 4]
        with pytest.raises(WaitTimeout):
            link.gather(0, 1)
    finally:
        link.close()


def _control_later(session, keys, kind, delay_s):
    """Publish the monitor's control message ``kind`` from ``session`` after ``delay_s``."""
    msg = wire.encode(kind, keys.run, wire.MONITOR, -1, -1, 0)
    threading.Timer(delay_s, lambda: session.put(keys.control, msg)).start()


def test_a_finished_sensor_lingers_until_the_monitors_end(clients):
    me, monitor = clients(), clients()
    link = _link(me, "linger", 0, 2, [1])
    keys = wire.Keys("linger")
    _settle()
    try:
        t0 = time.monotonic()
        assert link.linger(0.3) is False  # nothing came: it gives up after its timeout
        assert 0.3 <= time.monotonic() - t0 < 1.0
        _control_later(monitor, keys, wire.END, 0.2)
        t0 = time.monotonic()
        assert link.linger(20.0) is True
        assert time.monotonic() - t0 < 3.0
    finally:
        link.close()


def test_start_wakes_the_announce_wait_at_once(clients):
    me, monitor = clients(), clients()
    link = _link(me, "wake-start", 0, 2, [1])
    keys = wire.Keys("wake-start")
    _settle()
    _control_later(monitor, keys, wire.START, 0.3)
    try:
        link.announce(time.monotonic() + 20.0)
        assert link.started
    finally:
        link.close()
