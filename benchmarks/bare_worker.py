"""One agent of the bare Zenoh consensus loop: the lean yardstick of the processes engine.

Nothing but a publisher, one FIFO subscriber per neighbour and the weighted sum
x_i <- w_ii x_i + sum_j w_ij x_j (Metropolis weights, d x d float64 numbers), R synchronous
rounds, blocking ``recv()`` in the main thread. Started by ``bare_loop.py`` as a fresh
interpreter. After the hello handshake with its neighbours it prints ``ready`` and waits for
``go`` on stdin, so all agents start round 0 together; at the end it prints one JSON line.

Lean on purpose (the engine/bare ratio is then what the engine's own per-step work costs):
no numpy (x_i is a tuple of plain floats, given by the launcher), one ``struct`` call to
pack a round message and one to unpack it, no system call per message besides zenoh's own:
timeouts come from a watchdog thread that, when no round has completed for ``timeout_s``,
puts a WAKE on this agent's own subscriber keys (session-local), which the blocked ``recv()``
then returns.

Wire format: ``<iii`` (kind, sender, round), then for a round message the d * d numbers as
``<f8``, for a hello the ``<i4`` ids of the neighbours heard so far.
kind 0 = hello, 1 = round data, 2 = done, 3 = wake (session-local, from the watchdog).
"""

import time

T_INTERPRETER = time.time()

import argparse  # noqa: E402
import json  # noqa: E402
import select  # noqa: E402
import struct  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402

import zenoh  # noqa: E402

from procs import memory_of  # noqa: E402

T_IMPORTED = time.time()

HEADER = struct.Struct("<iii")
HELLO, DATA, DONE, WAKE = 0, 1, 2, 3
HELLO_PERIOD_S = 0.5  # resend even when nothing changed: early hellos may be lost
HELLO_THROTTLE_S = 0.05  # at most one changed hello per this interval
# Polling back-off while nothing arrives, and the pause between looks while waiting for go:
# long enough that hundreds of waiting agents do not crowd out the ones still starting.
NAP_MIN_S, NAP_MAX_S, GO_POLL_S = 0.0005, 0.1, 0.25


class WaitTimeout(Exception):
    """A wait for a neighbour's message took longer than its timeout."""


def make_config(args):
    """Return the zenoh Config of this agent for the router or the peer layout."""
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    # With shared memory on (zenoh's default) a router here accepted only ~350 sessions; the
    # messages are far below its threshold anyway.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if args.lease_ms:
        conf.insert_json5("transport/link/tx/lease", str(args.lease_ms))
    if args.layout == "router":
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
        # Keep trying for the whole start-up time: hundreds of clients connecting at once
        # can overrun the router's accept time-out, and the default gives up after one try.
        conf.insert_json5("connect/timeout_ms", str(int(args.startup_timeout * 1000)))
        conf.insert_json5("connect/retry", '{period_init_ms: 50, period_max_ms: 1000, period_increase_factor: 2}')
    else:
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/gossip/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{args.port}"]))
        conf.insert_json5("connect/endpoints", json.dumps(args.peer_endpoints))
        conf.insert_json5("connect/retry", '{period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2}')
    return conf


def initial_state(seed, i, d):
    """Return agent ``i``'s x_i(0): a seeded random symmetric d x d matrix (numpy array).

    Computed by the launcher (the worker itself never imports numpy).
    """
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
    a = rng.standard_normal((d, d))
    return a @ a.T


def metropolis(i, neighbours, degrees):
    """Return ``(w_ii, [w_ij for j in neighbours])``, neighbours in increasing order."""
    w = [1.0 / (1.0 + max(degrees[i], degrees[j])) for j in neighbours]
    w_ii = 1.0
    for w_ij in w:
        w_ii -= w_ij
    return w_ii, w


class Watchdog:
    """Wake the main thread out of a blocking ``recv()`` when no round completed for ``timeout_s``.

    The main thread only bumps :attr:`beat` once per round (and sets :attr:`armed`); this
    thread looks every quarter timeout and, on a stall, puts a WAKE on every key this agent
    subscribes to, delivered to this session only (never to another process).
    """

    def __init__(self, session, keys, timeout_s):
        self.beat, self.armed = 0, False
        self._session, self._keys, self.timeout_s = session, list(keys), timeout_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        seen, since = self.beat, time.monotonic()
        while not self._stop.wait(min(max(self.timeout_s / 4.0, 0.01), 1.0)):
            now = time.monotonic()
            if self.beat != seen or not self.armed:
                seen, since = self.beat, now
            elif now - since >= self.timeout_s:
                for key in self._keys:
                    self._session.put(key, HEADER.pack(WAKE, -1, -1),
                                      allowed_destination=zenoh.Locality.SESSION_LOCAL)
                since = now

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)


def handshake(i, pub, subs, timeout_s):
    """Exchange hellos until every neighbour is heard and has heard us; return early data.

    Returns a dict ``{j: raw}`` of round messages that arrived before we were done (a
    neighbour that finished first may already have sent round 0).
    """
    heard, acked, early = set(), set(), {}
    deadline = time.time() + timeout_s
    last_sent, changed, nap = 0.0, True, NAP_MIN_S
    while len(heard) < len(subs) or len(acked) < len(subs):
        now = time.time()
        if now > deadline:
            raise WaitTimeout(f"handshake: heard {sorted(heard)}, acked by {sorted(acked)}")
        if (changed and now - last_sent > HELLO_THROTTLE_S) or now - last_sent > HELLO_PERIOD_S:
            pub.put(_hello(i, heard))
            last_sent, changed = now, False
        got = False
        for j, sub in subs.items():
            if j in early:
                continue
            sample = sub.try_recv()
            if sample is None:
                continue
            got = True
            raw = sample.payload.to_bytes()
            kind = HEADER.unpack_from(raw)[0]
            if kind == HELLO:
                ids = struct.unpack_from(f"<{(len(raw) - HEADER.size) // 4}i", raw, HEADER.size)
                changed |= j not in heard
                heard.add(j)
                if i in ids:
                    acked.add(j)
            elif kind == DATA:
                heard.add(j)
                acked.add(j)
                early[j] = raw
        nap = NAP_MIN_S if got else min(2.0 * nap, NAP_MAX_S)
        if not got:
            time.sleep(nap)
    pub.put(_hello(i, heard))
    return early


def _hello(i, heard):
    return HEADER.pack(HELLO, i, -1) + struct.pack(f"<{len(heard)}i", *sorted(heard))


def _skip(raw, j, r):
    """A message that is not a round message: a late hello is skipped, a wake raises."""
    kind = HEADER.unpack_from(raw)[0]
    if kind == WAKE:
        raise WaitTimeout(f"no round {r} message from neighbour {j}")
    if kind != HELLO:
        raise RuntimeError(f"neighbour {j}: message kind {kind} while expecting round {r}")


def run_rounds(i, x, pub, subs, early, w_ii, w, rounds, dog):
    """Run the synchronous rounds and return the final x_i (a tuple of d * d floats).

    Per round: one ``pack``, one ``put``, and per neighbour one ``recv``, one ``to_bytes``,
    one ``unpack`` and one list comprehension (neighbours in increasing order, each term
    added as ``out + w_ij * x_j``, like ``consensus.estimators.dac.mix``).
    """
    data = struct.Struct(f"<iii{len(x)}d")
    pack, unpack, size, put = data.pack, data.unpack, data.size, pub.put
    links = [(j, subs[j].recv, w_ij) for j, w_ij in zip(sorted(subs), w)]
    for r in range(rounds):
        put(pack(DATA, i, r, *x))
        out = [w_ii * a for a in x]
        for j, recv, w_ij in links:
            raw = early.pop(j) if early and j in early else recv().payload.to_bytes()
            while len(raw) != size or raw[0] != DATA:
                _skip(raw, j, r)
                raw = recv().payload.to_bytes()
            f = unpack(raw)
            if f[2] != r:
                raise RuntimeError(f"agent {f[1]}: round {f[2]} while expecting {r}")
            out = [o + w_ij * b for o, b in zip(out, f[3:])]
        x = out
        dog.beat = r
    return tuple(x)


def wait_for_go(subs, early, timeout_s):
    """Say ready on stdout and wait for the launcher's go on stdin (the start barrier).

    Meanwhile the neighbours' late hellos are drained, so no subscriber channel fills up
    (a full FIFO channel would stall this session's network thread).
    """
    print("ready", flush=True)
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        readable, _, _ = select.select([sys.stdin], [], [], GO_POLL_S)
        if readable:
            if sys.stdin.readline().strip() != "go":
                raise WaitTimeout("the launcher closed stdin without go")
            return
        for j, sub in subs.items():
            while j not in early:
                sample = sub.try_recv()
                if sample is None:
                    break
                raw = sample.payload.to_bytes()
                if HEADER.unpack_from(raw)[0] == DATA:
                    early[j] = raw
    raise WaitTimeout("no go from the launcher")


def finish(i, pub, subs, dog):
    """Say done and wait for each neighbour's done (so our last round reached it).

    Returns the neighbours whose done did not come before the watchdog's wake.
    """
    pub.put(HEADER.pack(DONE, i, -1))
    missing = []
    for j, sub in sorted(subs.items()):
        while True:
            kind = HEADER.unpack_from(sub.recv().payload.to_bytes())[0]
            if kind == DONE:
                break
            if kind == WAKE:
                missing.append(j)
                break
        dog.beat += 1
    time.sleep(0.05)
    return missing


def main(argv=None):
    """Run one bare agent and print its report; return the exit code."""
    args = parse_args(argv)
    spec = json.loads(args.spec)
    neighbours, degrees = sorted(spec["neighbours"]), {int(k): v for k, v in spec["degrees"].items()}
    w_ii, w = metropolis(args.id, neighbours, degrees)
    x = tuple(float(v) for v in spec["x0"])
    base = f"bench/{args.run_id}"
    with zenoh.open(make_config(args)) as session:
        t_session = time.time()
        pub = session.declare_publisher(f"{base}/{args.id}", congestion_control=zenoh.CongestionControl.BLOCK)
        subs = {j: session.declare_subscriber(f"{base}/{j}") for j in neighbours}
        early = handshake(args.id, pub, subs, args.startup_timeout)
        t_ready = time.time()
        wait_for_go(subs, early, args.startup_timeout)
        dog = Watchdog(session, [f"{base}/{j}" for j in neighbours], args.timeout)
        dog.armed = True
        t_go, cpu0 = time.time(), time.process_time()
        x = run_rounds(args.id, x, pub, subs, early, w_ii, w, args.rounds, dog)
        t_end, cpu1 = time.time(), time.process_time()
        memory = memory_of()
        missing = finish(args.id, pub, subs, dog)
        dog.close()
    report = {
        "id": args.id, "rounds": args.rounds, "t_spawn": args.t_spawn,
        "t_interpreter": T_INTERPRETER, "t_imported": T_IMPORTED, "t_session": t_session,
        "t_ready": t_ready, "t_go": t_go, "t_end": t_end, "startup_s": t_ready - args.t_spawn,
        "rounds_per_s": args.rounds / max(t_end - t_go, 1e-9), "cpu_s": cpu1 - cpu0,
        "done_missing": missing, **memory,
    }
    if args.report_state:
        d = args.dim
        report["x"] = [list(x[row * d:(row + 1) * d]) for row in range(d)]
    print(json.dumps(report), flush=True)
    return 0


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--id", type=int, required=True)
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--spec", required=True,
                        help='JSON {"neighbours": [...], "degrees": {id: deg}, "x0": [d * d floats]}')
    parser.add_argument("--layout", choices=("router", "peer"), default="router")
    parser.add_argument("--connect", help="router endpoint (router layout)")
    parser.add_argument("--port", type=int, help="own listen port (peer layout)")
    parser.add_argument("--peer-endpoints", type=json.loads, default=[], help="JSON list (peer layout)")
    parser.add_argument("--rounds", type=int, required=True)
    parser.add_argument("--dim", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--t-spawn", type=float, required=True, help="wall clock when launched")
    parser.add_argument("--timeout", type=float, default=10.0, help="longest wait for one round")
    parser.add_argument("--startup-timeout", type=float, default=60.0)
    parser.add_argument("--lease-ms", type=int, help="zenoh link lease (default: zenoh's)")
    parser.add_argument("--report-state", action="store_true", help="include the final x_i")
    return parser.parse_args(argv)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (WaitTimeout, RuntimeError) as exc:
        print(f"bare_worker: {exc}", file=sys.stderr)
        sys.exit(1)
