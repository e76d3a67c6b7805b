"""One agent of the bare Zenoh consensus loop: the yardstick of the processes engine.

Nothing but a publisher, one FIFO subscriber per neighbour and the weighted sum
x_i <- w_ii x_i + sum_j w_ij x_j (Metropolis weights, a d x d float64 payload as little-endian
bytes), R synchronous rounds, blocking ``recv()`` in the main thread. Started by
``bare_loop.py`` as a fresh interpreter. After the hello handshake with its neighbours it
prints ``ready`` and waits for ``go`` on stdin, so all agents start round 0 together; at the
end it prints one JSON line.

Wire format: a 12-byte header ``<iii`` (kind, sender, round) and then the payload.
kind 0 = hello (payload: int32 ids of the neighbours heard so far), 1 = round data
(payload: x_i as ``<f8``), 2 = done.
"""

import time

T_INTERPRETER = time.time()

import argparse  # noqa: E402
import json  # noqa: E402
import select  # noqa: E402
import signal  # noqa: E402
import struct  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from procs import memory_of  # noqa: E402

T_IMPORTED = time.time()

HEADER = struct.Struct("<iii")
HELLO, DATA, DONE = 0, 1, 2
HELLO_PERIOD_S = 0.5  # resend even when nothing changed: early hellos may be lost
HELLO_THROTTLE_S = 0.05  # at most one changed hello per this interval
NAP_MIN_S, NAP_MAX_S = 0.0005, 0.02  # polling back-off while nothing arrives


class WaitTimeout(Exception):
    """A wait for a neighbour's message took longer than its timeout."""


def _on_alarm(signum, frame):
    raise WaitTimeout("timed out")


def make_config(args):
    """Return the zenoh Config of this agent for the router or the peer layout."""
    conf = zenoh.Config()
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.lease_ms:
        conf.insert_json5("transport/link/tx/lease", str(args.lease_ms))
    if args.layout == "router":
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    else:
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/gossip/enabled", "false")
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{args.port}"]))
        conf.insert_json5("connect/endpoints", json.dumps(args.peer_endpoints))
        conf.insert_json5("connect/retry", '{period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2}')
    return conf


def initial_state(seed, i, d):
    """Return agent ``i``'s x_i(0): a seeded random symmetric d x d matrix."""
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


def handshake(i, pub, subs, timeout_s):
    """Exchange hellos until every neighbour is heard and has heard us; return early data.

    Returns a dict ``{j: sample}`` of round messages that arrived before we were done (a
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
                ids = np.frombuffer(raw, dtype="<i4", offset=HEADER.size)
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
    return HEADER.pack(HELLO, i, -1) + np.array(sorted(heard), dtype="<i4").tobytes()


def next_data(sub, round_no, timeout_s):
    """Return the payload bytes of the next round message on ``sub`` (hellos are skipped)."""
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        while True:
            raw = sub.recv().payload.to_bytes()
            kind, sender, r = HEADER.unpack_from(raw)
            if kind == DATA:
                if r != round_no:
                    raise RuntimeError(f"agent {sender}: round {r} while expecting {round_no}")
                return raw
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)


def run_rounds(i, x, pub, subs, early, w_ii, w, rounds, timeout_s):
    """Run the synchronous rounds and return the final x_i."""
    neighbours = sorted(subs)
    header = HEADER.pack
    for r in range(rounds):
        pub.put(header(DATA, i, r) + np.ascontiguousarray(x, dtype="<f8").tobytes())
        out = w_ii * x
        for j, w_ij in zip(neighbours, w):
            raw = early.pop(j) if j in early else next_data(subs[j], r, timeout_s)
            x_j = np.frombuffer(raw, dtype="<f8", offset=HEADER.size).reshape(x.shape)
            out = out + w_ij * x_j
        x = out
    return x


def wait_for_go(subs, early, timeout_s):
    """Say ready on stdout and wait for the launcher's go on stdin (the start barrier).

    Meanwhile the neighbours' late hellos are drained, so no subscriber channel fills up
    (a full FIFO channel would stall this session's network thread).
    """
    print("ready", flush=True)
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        readable, _, _ = select.select([sys.stdin], [], [], 0.01)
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


def finish(i, pub, subs, timeout_s):
    """Say done and wait for the neighbours' done (so our last round reached them)."""
    pub.put(HEADER.pack(DONE, i, -1))
    missing = []
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        for j, sub in sorted(subs.items()):
            while HEADER.unpack_from(sub.recv().payload.to_bytes())[0] != DONE:
                pass
    except WaitTimeout:
        missing.append(j)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    time.sleep(0.05)
    return missing


def main(argv=None):
    """Run one bare agent and print its report; return the exit code."""
    args = parse_args(argv)
    signal.signal(signal.SIGALRM, _on_alarm)
    spec = json.loads(args.spec)
    neighbours, degrees = sorted(spec["neighbours"]), {int(k): v for k, v in spec["degrees"].items()}
    w_ii, w = metropolis(args.id, neighbours, degrees)
    x = initial_state(args.seed, args.id, args.dim)
    base = f"bench/{args.run_id}"
    with zenoh.open(make_config(args)) as session:
        t_session = time.time()
        pub = session.declare_publisher(f"{base}/{args.id}", congestion_control=zenoh.CongestionControl.BLOCK)
        subs = {j: session.declare_subscriber(f"{base}/{j}") for j in neighbours}
        early = handshake(args.id, pub, subs, args.startup_timeout)
        t_ready = time.time()
        wait_for_go(subs, early, args.startup_timeout)
        t_go, cpu0 = time.time(), time.process_time()
        x = run_rounds(args.id, x, pub, subs, early, w_ii, w, args.rounds, args.timeout)
        t_end, cpu1 = time.time(), time.process_time()
        memory = memory_of()
        missing = finish(args.id, pub, subs, args.timeout)
    report = {
        "id": args.id, "rounds": args.rounds, "t_spawn": args.t_spawn,
        "t_interpreter": T_INTERPRETER, "t_imported": T_IMPORTED, "t_session": t_session,
        "t_ready": t_ready, "t_go": t_go, "t_end": t_end, "startup_s": t_ready - args.t_spawn,
        "rounds_per_s": args.rounds / max(t_end - t_go, 1e-9), "cpu_s": cpu1 - cpu0,
        "done_missing": missing, **memory,
    }
    if args.report_state:
        report["x"] = x.tolist()
    print(json.dumps(report), flush=True)
    return 0


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--id", type=int, required=True)
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--spec", required=True, help='JSON {"neighbours": [...], "degrees": {id: deg}}')
    parser.add_argument("--layout", choices=("router", "peer"), default="router")
    parser.add_argument("--connect", help="router endpoint (router layout)")
    parser.add_argument("--port", type=int, help="own listen port (peer layout)")
    parser.add_argument("--peer-endpoints", type=json.loads, default=[], help="JSON list (peer layout)")
    parser.add_argument("--rounds", type=int, required=True)
    parser.add_argument("--dim", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--t-spawn", type=float, required=True, help="wall clock when launched")
    parser.add_argument("--timeout", type=float, default=10.0, help="longest wait for one message")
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
